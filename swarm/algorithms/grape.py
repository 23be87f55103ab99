"""GRAPE (Jang, Shin, Tsourdos, Yoon 2018): an anonymous hedonic game, as per-agent logic.

Agents form coalitions at points: the agents that choose task point ``p`` are
its coalition (task-mode UAVs and workers), likewise for charge points
(charge-mode UAVs and vehicles); staying is the void coalition (utility 0).
The UAV's side comes from the paper's dimension reduction.

Utility. Each coalition ``C`` at a point has a value ``f(C)``, and an
agent's utility is its marginal contribution to it (the void coalition: 0)::

    u_i(C) = f(C) - f(C - i)

    task point p:    f(C) = w_p * (e(max(t_U, t_W)) * [C has a UAV and a worker]
                                   + beta * (e(t_U) [C has a UAV] + e(t_W) [C has a worker]))
    charge point:    f(C) = [C has a vehicle] * sum_{UAV u in C} delta_u * e(max(t_u, t_V))
                            + beta * (e(t_U) [C has a UAV] + e(t_V) [C has a vehicle])

with ``t_U``, ``t_W``, ``t_V`` the earliest arrival (minutes) of the
coalition's UAVs / workers / vehicles, ``e(t) = exp(-t / horizon)``, and
``delta_u = (Fullpower - uPow) / Fullpower``. So a UAV earns a task's value
only if a worker is there (0 without a partner of the other role), and only
what it adds: a second UAV that arrives later than the first adds nothing.
``beta`` rewards being first at an unclaimed point, which spreads agents out
for the next epoch. A utility depends on the coalition only through its
members' arrival times (and, on the charge side, the UAVs' energy deficits),
not on who they are: the game is anonymous in GRAPE's sense. Marginal
contributions make it an exact potential game with potential
``sum_p f(C_p)``, so every accepted improving move raises the potential and
the sequence of moves ends, in a Nash stable partition (GRAPE proves the same
under SPAO preferences; here the potential gives it directly).

Per phase (one GRAPE iteration), every agent

1. merges: adopts, among its own and its neighbours' local partitions, the
   one with the highest (evolution number, random stamp) (the distributed
   mutex: concurrent moves with the same evolution number lose to the higher
   stamp and are discarded);
2. decides: if another coalition is strictly better for it given that
   partition, it moves there, increments the evolution number and draws a new
   stamp (keyed randomness);
3. broadcasts its partition (in full only when it changed or a neighbour
   lags behind; otherwise the header), the initial choices it learned
   (``base``: every agent's first choice, flooded, so that moves only record
   changes; all of them again if a neighbour is still missing some after the
   flood settled, which only a lost frame causes) and its flood fields.

An agent commits its coalition once no move has happened anywhere in its
component for ``2 D + 2`` phases (flooded activity, ``D`` its diameter
bound): by then every agent has evaluated the final partition and found no
improving move, so the partition is Nash stable. ``max_rounds`` bounds the
epoch (recorded in ``hit_bound``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Annotated, ClassVar, NamedTuple

from pydantic import Field

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import EpochView, Kind
from swarm.algorithms.common import ActionSetParams, BeaconFirst, action_set, neighbour_table
from swarm.algorithms.consensus import Flood
from swarm.rng import uniform

_EPS = 1e-9
_NEVER = 1 << 30



class GrapeState(NamedTuple):
    """An agent's local partition (moves since the initial choices) and what it floods.

    ``moves``/``base`` are flat (agent, role, point) triples with the agent's
    arrival time at its point in ``move_etas``/``base_etas``; ``values`` are the
    base agents' energy deficits (Fullpower - uPow) / Fullpower (0 for non-UAVs);
    ``known`` is how many initial choices the sender knows (a neighbour behind gets them all).
    """

    evolution: int
    stamp: float
    full: bool
    moves: tuple[int, ...]
    move_etas: tuple[float, ...]
    base: tuple[int, ...]
    base_etas: tuple[float, ...]
    values: tuple[float, ...]
    known: int
    active: int
    ids: tuple[int, ...]


#: (role, point, arrival time in minutes) of one agent in a partition
Choice = tuple[int, int, float]
VOID: Choice = (-1, -1, 0.0)


def role_of(kind: Kind, side: ActionKind) -> int:
    return int(kind) * 3 + int(side)


def side_of(role: int) -> ActionKind:
    return ActionKind(role % 3)


def kind_of(role: int) -> Kind:
    return Kind(role // 3)


class GrapeParams(ActionSetParams):
    max_rounds: Annotated[int, Field(ge=1, le=10_000)] = Field(
        400, description="GRAPE iterations (phases) per epoch before an agent commits")
    beta: Annotated[float, Field(ge=0)] = Field(
        0.25, description="value share of being the first agent of a role at a point")
    horizon_min: Annotated[float, Field(gt=0)] = Field(
        20.0, description="minutes over which a coalition's value decays with its arrival times")


@register
class Grape(BeaconFirst):
    """GRAPE: one accepted best-response move per mutex round, until no agent wants to move."""

    name: ClassVar[str] = "grape"
    params_type: ClassVar[type[Params]] = GrapeParams
    messages: ClassVar[tuple[type, ...]] = (Beacon, GrapeState)

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        super().__init__(agent_id, params, seed)
        assert isinstance(params, GrapeParams)
        self.p: GrapeParams = params

    # -- epoch ------------------------------------------------------------------
    def reset(self, view: EpochView) -> None:
        self.moves = 0
        self.base: dict[int, Choice] = {}  # agent -> its initial choice
        self.values: dict[int, float] = {}  # agent -> UAV energy deficit share
        self.lineage: dict[int, Choice] = {}  # agent -> its choice after accepted moves
        self.evolution, self.stamp = 0, 0.0
        self._settled_at = _NEVER

    def step(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        if self._phase == 1:
            return self._start(view, inbox)
        msgs = [(r.sender, r.msg) for r in inbox
                if r.sender in self.table and isinstance(r.msg, GrapeState)]
        self.flood.merge((m.active, m.ids) for _, m in msgs)
        new_base = self._merge_base([m for _, m in msgs])
        changed = self._mutex(msgs)
        self._dirty |= changed or bool(new_base)
        self.rounds = self._phase
        commit = None
        if self.committed is None:
            changed |= self._decide()
            commit = self.settle(self.flood.quiet(self._phase, multiple=2), self.p.max_rounds,
                                 self._action)
            self.committed = commit
        lagging = any((m.evolution, m.stamp) < (self.evolution, self.stamp) for _, m in msgs)
        if not self.flood.settled:
            self._settled_at = _NEVER
        elif self._settled_at == _NEVER:
            self._settled_at = self._phase
        elif self._phase >= self._settled_at + 2 and any(m.known < len(self.base) for _, m in msgs):
            # flooding is over (a neighbour settles at most one phase after this agent, and
            # initial choices trail the ids by one hop) and a neighbour still misses initial
            # choices: a frame was lost. Lossless this never fires.
            new_base = list(self.base)
        return Step(send=self._message(changed or lagging, new_base), commit=commit,
                    expect=self.expect)

    def _start(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        me = view.me
        self.table = neighbour_table(me.id, inbox)
        self.expect = frozenset(self.table)
        self.aset, _ = action_set(view, self.table, self.p.assumed_charge_rate,
                                  self.p.nominal_uav_speed)
        self.role = role_of(me.kind, self.aset.side)
        pts = {q.id: q for q in (*view.tasks, *view.charges)}
        self.weight = {pid: pts[pid].weight if self.aset.side == ActionKind.TASK else 1.0
                       for pid in self.aset.points}
        self.eta = {pt: d / me.speed for pt, d in zip(self.aset.points, self.aset.distances,
                                                      strict=True)}
        self.flood = Flood(self.agent_id, self.table, self._phase)
        self.values[me.id] = (me.full_power - me.power) / me.full_power if me.kind == Kind.UAV else 0.0
        self.base[me.id] = VOID
        self._dirty = True
        first = self._best(self._utilities())[1]  # best response with nobody else known
        self.base[me.id] = self._choice_at(first)
        self._dirty = True
        self.evolution, self.stamp = 0, self._draw()
        return Step(send=self._message(True, [me.id]), expect=self.expect)

    def _choice_at(self, pt: int) -> Choice:
        return VOID if pt < 0 else (self.role, pt, self.eta[pt])

    # -- the mutex and the partition ---------------------------------------------
    def _merge_base(self, msgs: Sequence[GrapeState]) -> list[int]:
        new: list[int] = []
        for m in msgs:
            for k in range(0, len(m.base), 3):
                a = m.base[k]
                if a not in self.base:
                    self.base[a] = (m.base[k + 1], m.base[k + 2], m.base_etas[k // 3])
                    self.values[a] = m.values[k // 3]
                    new.append(a)
        return new

    def _mutex(self, msgs: Sequence[tuple[int, GrapeState]]) -> bool:
        """Adopt the neighbour partition with the highest (evolution, stamp) if it beats ours."""
        best = None
        for _, m in msgs:
            if m.full and (m.evolution, m.stamp) > (self.evolution, self.stamp) and (
                    best is None or (m.evolution, m.stamp) > (best.evolution, best.stamp)):
                best = m
        if best is None:
            return False
        self.evolution, self.stamp = best.evolution, best.stamp
        mv = best.moves
        self.lineage = {mv[k]: (mv[k + 1], mv[k + 2], best.move_etas[k // 3])
                        for k in range(0, len(mv), 3)}
        return True

    def choice(self, agent: int) -> Choice:
        """(role, point, arrival time) of ``agent`` in this agent's partition (VOID: unknown)."""
        return self.lineage.get(agent) or self.base.get(agent) or VOID

    def partition(self) -> dict[int, Choice]:
        """Every known agent's choice in this agent's local partition."""
        return {a: self.choice(a) for a in sorted(set(self.base) | set(self.lineage))}

    # -- utilities ----------------------------------------------------------------
    def utilities(self, assignment: Mapping[int, Choice]) -> dict[int, float]:
        """u_i of every point of P_i and of staying (-1), the others' choices from ``assignment``."""
        side, my_kind = self.aset.side, kind_of(self.role)
        members: dict[int, list[tuple[Kind, float, float]]] = {}
        for a, (role, pt, eta) in assignment.items():
            if a != self.agent_id and pt >= 0 and role >= 0 and side_of(role) == side:
                members.setdefault(pt, []).append((kind_of(role), eta, self.values.get(a, 0.0)))
        value = self._task_value if side == ActionKind.TASK else self._charge_value
        out = {-1: 0.0}
        me = (my_kind, 0.0, self.values.get(self.agent_id, 0.0))
        for pt in self.aset.points:
            others = members.get(pt, [])
            me_here = (my_kind, self.eta[pt], me[2])
            out[pt] = value(pt, [*others, me_here]) - value(pt, others)
        return out

    def _e(self, t: float) -> float:
        return math.exp(-t / self.p.horizon_min)

    def _task_value(self, pt: int, members: Sequence[tuple[Kind, float, float]]) -> float:
        tu = min((t for k, t, _ in members if k == Kind.UAV), default=math.inf)
        tw = min((t for k, t, _ in members if k == Kind.WORKER), default=math.inf)
        pair = self._e(max(tu, tw)) if tu < math.inf and tw < math.inf else 0.0
        lone = (self._e(tu) if tu < math.inf else 0.0) + (self._e(tw) if tw < math.inf else 0.0)
        return self.weight.get(pt, 1.0) * (pair + self.p.beta * lone)

    def _charge_value(self, pt: int, members: Sequence[tuple[Kind, float, float]]) -> float:
        tu = min((t for k, t, _ in members if k == Kind.UAV), default=math.inf)
        tv = min((t for k, t, _ in members if k == Kind.VEHICLE), default=math.inf)
        energy = sum(d * self._e(max(t, tv)) for k, t, d in members
                     if k == Kind.UAV) if tv < math.inf else 0.0
        lone = (self._e(tu) if tu < math.inf else 0.0) + (self._e(tv) if tv < math.inf else 0.0)
        return energy + self.p.beta * lone

    def _utilities(self) -> dict[int, float]:
        if self._dirty:
            self._cache = self.utilities(self.partition())
            self._dirty = False
        return self._cache

    def _best(self, util: Mapping[int, float]) -> tuple[float, int]:
        """(utility, point) of the best choice: highest utility, then nearest, then lower id."""
        pt = max(util, key=lambda q: (util[q], -self.eta.get(q, 0.0), -q))
        return util[pt], pt

    def wants_to_move(self, assignment: Mapping[int, Choice] | None = None) -> bool:
        """True iff another coalition is strictly better than this agent's current one."""
        part = self.partition() if assignment is None else assignment
        util = self.utilities(part)
        here = part.get(self.agent_id, VOID)[1]
        return self._best(util)[0] > util.get(here, 0.0) + _EPS

    def _decide(self) -> bool:
        if not self.aset.points:
            return False
        util = self._utilities()
        here = self.choice(self.agent_id)[1]
        best_u, best_pt = self._best(util)
        if best_u <= util.get(here, 0.0) + _EPS:
            return False
        self.lineage[self.agent_id] = self._choice_at(best_pt)
        self.evolution += 1
        self.stamp = self._draw()
        self.moves += 1
        self._dirty = True
        self.flood.mark(self._phase)
        return True

    def _draw(self) -> float:
        view = self._view
        assert view is not None
        return uniform(self.seed, "grape-stamp", self.agent_id, view.epoch, self._phase)

    def _message(self, full: bool, new_base: Sequence[int]) -> GrapeState:
        moves: tuple[int, ...] = ()
        move_etas: tuple[float, ...] = ()
        if full:
            order = sorted(self.lineage)
            moves = tuple(x for a in order for x in (a, *self.lineage[a][:2]))
            move_etas = tuple(self.lineage[a][2] for a in order)
        nb = sorted(new_base)
        return GrapeState(self.evolution, self.stamp, full, moves, move_etas,
                          tuple(x for a in nb for x in (a, *self.base[a][:2])),
                          tuple(self.base[a][2] for a in nb), tuple(self.values[a] for a in nb),
                          len(self.base), self.flood.last_active, self.flood.delta)

    def at_round_cap(self) -> Action:
        """The cap commits this agent's current coalition."""
        return self._action()

    def _action(self) -> Action:
        pt = self.choice(self.agent_id)[1]
        if pt < 0 or self.aset.side == ActionKind.STAY:
            return Action.stay()
        return Action(self.aset.side, pt)

