"""Reference rows built on the HoAs-PALN game (docs/spec.md §7): global Nash and 5-D matching.

* ``global-nash`` (paper Table 3, last row): HoAs-PALN with every online agent as
  everyone's neighbour (``Knowledge.GLOBAL``: every frame reaches everyone). The
  action sets stay the points within the agent's own radius, as in HoAs-PALN, so
  that the only difference is the neighbourhood of the game (the reward and the
  stability test see everyone).
* ``hoas-5d`` (paper Table 5): no dimension reduction. A UAV's action set holds
  its feasible task points *and* charge points; every agent's reward is the 5-D
  reward ``tasks matched + charge_weight * sum(dPow / Fullpower)`` over itself and
  its neighbours, and the stability check ranges over both sides.

Both reuse :class:`~swarm.algorithms.hoas.HoasPaln` (phases, sampling, commit
rule); global Nash keeps its game, 5-D matching replaces it with :class:`JointGame`,
which aggregates the neighbours' choices once per round (O(neighbours + |P_i|)).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Annotated, ClassVar

from pydantic import Field

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Knowledge, Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import EpochView, Kind, SelfState
from swarm.algorithms.common import (
    ActionSet,
    action_set,
    charge_feasible,
    dist,
    neighbour_table,
    task_feasible,
)
from swarm.algorithms.hoas import HoasPaln, HoasParams, Proposal, softmax

TOL = 1e-12  # the same improvement threshold as hoas._Game.stable


@dataclass(frozen=True)
class Others:
    """The neighbours' choices, aggregated once per round."""

    uav_tasks: frozenset[int]  # task points some neighbouring UAV chose
    worker_tasks: frozenset[int]  # task points some neighbouring worker chose
    vehicle_charges: frozenset[int]  # charge points some neighbouring vehicle chose
    deficit_at: Mapping[int, float]  # charge point -> scaled deficit of neighbouring UAVs there
    tasks: int  # task points matched among the neighbours alone
    charged: float  # scaled deficit at vehicle-covered points among the neighbours alone


def aggregate(table: Mapping[int, Beacon], choices: Mapping[int, Proposal],
              normalize: bool) -> Others:
    """Aggregate the neighbours' proposals (charge deficits in km, or / Fullpower)."""
    ut: set[int] = set()
    wt: set[int] = set()
    vc: set[int] = set()
    dat: dict[int, float] = {}
    for j, p in choices.items():
        b = table[j]
        if p.point < 0:
            continue
        if p.side == ActionKind.TASK:
            (ut if b.kind == Kind.UAV else wt).add(p.point)
        elif p.side == ActionKind.CHARGE:
            if b.kind == Kind.VEHICLE:
                vc.add(p.point)
            elif b.kind == Kind.UAV:
                d = b.full_power - b.power
                dat[p.point] = dat.get(p.point, 0.0) + (d / b.full_power if normalize else d)
    return Others(frozenset(ut), frozenset(wt), frozenset(vc), dat, len(ut & wt),
                  sum(v for c, v in dat.items() if c in vc))


def task_gain(kind: Kind, point: int, o: Others) -> int:
    """Extra task matches my choosing task ``point`` adds to the neighbours' count."""
    if point < 0:
        return 0
    if kind == Kind.UAV:
        return int(point in o.worker_tasks and point not in o.uav_tasks)
    return int(point in o.uav_tasks and point not in o.worker_tasks)


def charge_gain(kind: Kind, point: int, my_deficit: float, o: Others) -> float:
    """Extra (scaled) energy my choosing charge ``point`` adds to the neighbours' sum."""
    if point < 0:
        return 0.0
    if kind == Kind.UAV:
        return my_deficit if point in o.vehicle_charges else 0.0
    return 0.0 if point in o.vehicle_charges else o.deficit_at.get(point, 0.0)


def local_view(view: EpochView) -> EpochView:
    """The view restricted to the points within the agent's own radius."""
    me = view.me
    return replace(view,
                   tasks=tuple(t for t in view.tasks if dist(me.x, me.y, t.x, t.y) <= me.radius),
                   charges=tuple(c for c in view.charges
                                 if dist(me.x, me.y, c.x, c.y) <= me.radius))


@register
class GlobalNash(HoasPaln):
    """HoAs-PALN where everyone is everyone's neighbour (global game, local action sets)."""

    name: ClassVar[str] = "global-nash"
    knowledge: ClassVar[Knowledge] = Knowledge.GLOBAL

    def on_epoch_start(self, view: EpochView) -> Step:
        self.memory.extend(view)  # every charge point is known (global sensing)
        return super().on_epoch_start(local_view(view))


# ---------------------------------------------------------------- 5-D matching
@dataclass(frozen=True)
class JointAction:
    side: ActionKind
    point: int
    dist: float


def joint_actions(view: EpochView, table: Mapping[int, Beacon], p: HoasParams) -> list[JointAction]:
    """P_i without dimension reduction: a UAV gets its feasible tasks and its feasible charges."""
    me, now = view.me, view.t_min
    if me.kind == Kind.UAV:
        out = [JointAction(ActionKind.TASK, t.id, dist(me.x, me.y, t.x, t.y)) for t in view.tasks
               if task_feasible(me, t, view.known_charges, now)]
        out += [JointAction(ActionKind.CHARGE, c.id, dist(me.x, me.y, c.x, c.y))
                for c in view.charges if charge_feasible(me, c, now)]
        return out
    aset, _ = action_set(view, dict(table), p.assumed_charge_rate, p.nominal_uav_speed)
    return [JointAction(aset.side, pt, d) for pt, d in zip(aset.points, aset.distances, strict=True)]


class JointGame:
    """The 5-D game: an action is an index into the joint list (-1: stay).

    Reward of every agent: ``T + w * C`` over itself and its neighbours, with ``T``
    the task points chosen by a UAV and a worker (Eq. 22-23) and ``C`` the sum of
    ``(Fullpower - uPow) / Fullpower`` of UAVs at charge points a vehicle chose
    (Eq. 24-25 in units of full batteries). S_i = 1 iff no index (task or charge)
    raises it.
    """

    def __init__(self, me: SelfState, table: Mapping[int, Beacon], actions: Sequence[JointAction],
                 charge_weight: float) -> None:
        self.me = me
        self.table = table
        self.actions = tuple(actions)
        self.w = charge_weight
        self.aset = ActionSet(ActionKind.STAY, tuple(range(len(actions))),
                              tuple(a.dist for a in actions))
        self.my_deficit = (me.full_power - me.power) / me.full_power if me.kind == Kind.UAV else 0.0

    def _value(self, code: int, o: Others) -> float:
        t, c = float(o.tasks), o.charged
        if code >= 0:
            a = self.actions[code]
            if a.side == ActionKind.TASK:
                t += task_gain(self.me.kind, a.point, o)
            else:
                c += charge_gain(self.me.kind, a.point, self.my_deficit, o)
        return t + self.w * c

    def reward(self, code: int, choices: Mapping[int, Proposal]) -> float:
        return self._value(code, aggregate(self.table, choices, normalize=True))

    def stable(self, code: int, choices: Mapping[int, Proposal]) -> tuple[bool, float]:
        o = aggregate(self.table, choices, normalize=True)
        mine = self._value(code, o)
        ok = all(self._value(alt, o) <= mine + TOL for alt in self.aset.points if alt != code)
        return ok, mine


class Hoas5dParams(HoasParams):
    charge_weight: Annotated[float, Field(ge=0)] = Field(
        1.0, description="task-equivalents of one full battery's worth of charge in the 5-D reward")


@register
class Hoas5d(HoasPaln):
    """HoAs-PALN without dimension reduction: UAVs play task and charge points jointly."""

    name: ClassVar[str] = "hoas-5d"
    params_type: ClassVar[type[Params]] = Hoas5dParams

    def _start_game(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        self.table = neighbour_table(view.me.id, inbox)
        self.expect = frozenset(self.table)
        self.mode = None
        assert isinstance(self.p, Hoas5dParams)
        self.joint = JointGame(view.me, self.table, joint_actions(view, self.table, self.p),
                               self.p.charge_weight)
        self.game = self.joint  # type: ignore[assignment]
        n = len(self.joint.aset)
        dists = self.joint.aset.distances
        self.probs = [1.0 / n] * n if self.uniform_choice and n else softmax(dists, self.p.tau)
        self.rounds = 1
        self.current = self._sample()
        return Step(send=self._proposal(), expect=self.expect)

    def _proposal(self) -> Proposal:
        if self.current < 0:
            return Proposal(int(ActionKind.STAY), -1)
        a = self.joint.actions[self.current]
        return Proposal(int(a.side), a.point)

    def _action(self, point: int) -> Action:
        if point < 0:
            return Action.stay()
        a = self.joint.actions[point]
        return Action(a.side, a.point)
