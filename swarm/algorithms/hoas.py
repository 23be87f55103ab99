"""HoAs-PALN and HoAs-RALN as per-agent logic (docs/spec.md §4, paper Section 4, Algorithm 1).

One epoch, as message phases:

* phase 0  beacon: every online agent broadcasts its state;
* phase 1  (beacons in) build the neighbour table, choose the side (UAVs by
  R_task vs R_charge), build P_i, sample a tentative action, broadcast it;
* phase 2r (proposals in) compute the local reward and S_i, broadcast S_i;
* phase 2r+1 (stabilities in) commit and freeze if S_i = 1 and every neighbour
  reported 1; otherwise resample; at ``max_rounds`` commit the action of the
  round with the highest local reward; broadcast the (next) proposal.

Who resamples (``order``): ``simultaneous`` (the default) -- every agent that is not
done, i.e. S_i = 0 or some neighbour reported 0, resamples at once; ``sequential`` --
Algorithm 1's loop over agents ("for each agent i: repeat ... until"), in which one
agent at a time resamples against fixed neighbours, in distributed form: in a round
only an agent with S_i = 0 whose id is lower than that of every neighbour that
reported S_j = 0 resamples, so that two neighbours never move at once (the lowest
unstable id of the swarm always moves: every round makes progress).

Frozen agents keep answering with their action and S = 1 until the epoch ends: from
the first S = 1 after the commit that pair of messages stands (``Step.standing``), so
the host stops calling them and the radio repeats the pair.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Annotated, ClassVar, Literal, NamedTuple

from pydantic import Field

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import EpochView, Kind
from swarm.algorithms.common import (
    ActionSet,
    ActionSetParams,
    BeaconFirst,
    action_set,
    neighbour_table,
)
from swarm.rng import uniform


class Proposal(NamedTuple):
    """A tentative (or frozen) action: side (ActionKind) and point id (-1: stay)."""

    side: int
    point: int


class Stability(NamedTuple):
    """S_i of the sender for the current round."""

    stable: bool


def softmax(distances: Sequence[float], tau: float) -> list[float]:
    """Eq. 20-21 with score_n = -Dis(i, n) / tau (shifted for numerical safety)."""
    if not distances:
        return []
    d0 = min(distances)
    w = [math.exp(-(d - d0) / tau) for d in distances]
    s = sum(w)
    return [x / s for x in w]


def sample_index(probs: Sequence[float], u: float) -> int:
    """Inverse-CDF sample of ``probs`` with the uniform draw ``u`` in [0, 1)."""
    acc = 0.0
    for k, p in enumerate(probs):
        acc += p
        if u < acc:
            return k
    return len(probs) - 1


def task_reward(my_kind: Kind, my_point: int,
                others: Iterable[tuple[Kind, int]]) -> int:
    """Eq. 22-23: task points chosen by at least one UAV and one worker among self and others.

    ``others`` are the task-side neighbours' (kind, point) choices.
    """
    uav_pts: set[int] = set()
    worker_pts: set[int] = set()
    for kind, p in [*others, (my_kind, my_point)]:
        if p < 0:
            continue
        (uav_pts if kind == Kind.UAV else worker_pts).add(p)
    return len(uav_pts & worker_pts)


def charge_reward(my_kind: Kind, my_point: int, my_deficit: float,
                  others: Iterable[tuple[Kind, int, float]]) -> float:
    """Eq. 24-25: energy added to UAVs (self and others) at charge points a vehicle also chose.

    ``others`` are the charge-side neighbours' (kind, point, Fullpower - uPow).
    """
    everyone = [*others, (my_kind, my_point, my_deficit)]
    vehicle_pts = {p for k, p, _ in everyone if k == Kind.VEHICLE and p >= 0}
    return sum(d for k, p, d in everyone if k == Kind.UAV and p in vehicle_pts)


class HoasParams(ActionSetParams):
    max_rounds: Annotated[int, Field(ge=1, le=10_000)] = 50
    tau: Annotated[float, Field(gt=0)] = 1.0


class PalnParams(HoasParams):
    order: Literal["simultaneous", "sequential"] = Field(
        "simultaneous", description="who resamples in a round: every agent not done at once "
                                    "(simultaneous), or only an unstable agent whose id is "
                                    "lowest among its unstable neighbours (sequential: "
                                    "Algorithm 1's loop over agents, distributed)")


class _Game:
    """The local game one agent sees: its side, its action set and its neighbours' choices.

    ``task_reward`` / ``charge_reward`` define the rewards; this evaluates them for every
    alternative in P_i at once from per-point counts of the neighbours' choices (equal by
    construction, pinned by a test), since S_i needs the reward of each alternative.
    """

    def __init__(self, view: EpochView, table: Mapping[int, Beacon], aset: ActionSet) -> None:
        self.me = view.me
        self.table = table
        self.aset = aset
        self.deficit = self.me.full_power - self.me.power

    def rewards(self, points: Sequence[int], choices: Mapping[int, Proposal]) -> list[float]:
        """The local reward of each of ``points`` as this agent's action, others fixed."""
        side = self.aset.side
        if side == ActionKind.TASK:
            uav: dict[int, int] = {}
            wrk: dict[int, int] = {}
            for j, p in choices.items():
                if p.side == ActionKind.TASK and p.point >= 0:
                    d = uav if self.table[j].kind == Kind.UAV else wrk
                    d[p.point] = d.get(p.point, 0) + 1
            base = sum(1 for x in uav if x in wrk)
            mine, other = (uav, wrk) if self.me.kind == Kind.UAV else (wrk, uav)
            return [float(base + (1 if a >= 0 and a not in mine and a in other else 0))
                    for a in points]
        if side == ActionKind.CHARGE:
            veh: set[int] = set()
            need: dict[int, float] = {}
            for j, p in choices.items():
                if p.side != ActionKind.CHARGE or p.point < 0:
                    continue
                b = self.table[j]
                if b.kind == Kind.VEHICLE:
                    veh.add(p.point)
                elif b.kind == Kind.UAV:
                    need[p.point] = need.get(p.point, 0.0) + b.full_power - b.power
            energy = float(sum(v for x, v in need.items() if x in veh))
            if self.me.kind == Kind.UAV:
                return [energy + (self.deficit if a in veh else 0.0) for a in points]
            return [energy + (need.get(a, 0.0) if a >= 0 and a not in veh else 0.0) for a in points]
        return [0.0] * len(points)

    def reward(self, point: int, choices: Mapping[int, Proposal]) -> float:
        return self.rewards([point], choices)[0]

    def stable(self, point: int, choices: Mapping[int, Proposal]) -> tuple[bool, float]:
        """(S_i, reward of ``point``): S_i = 1 iff no other action in P_i raises the reward."""
        values = self.rewards([point, *self.aset.points], choices)
        mine = values[0]
        return all(v <= mine + 1e-12 for v in values[1:]), mine


@register
class HoasPaln(BeaconFirst):
    """HoAs-PALN: softmax proposals and a local Nash commit rule."""

    name: ClassVar[str] = "hoas-paln"
    params_type: ClassVar[type[Params]] = PalnParams
    messages: ClassVar[tuple[type, ...]] = (Beacon, Proposal, Stability)
    uniform_choice: ClassVar[bool] = False

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        super().__init__(agent_id, params, seed)
        assert isinstance(params, HoasParams)
        self.p: HoasParams = params
        # subclasses with their own parameters (no ``order``) keep the simultaneous rule
        self.sequential = getattr(params, "order", "simultaneous") == "sequential"

    def reset(self, view: EpochView) -> None:
        self._choices: dict[int, Proposal] = {}
        self._best: tuple[float, int] = (-math.inf, -1)  # (reward, point)
        self._stable = False
        self._said_current = True  # the last proposal sent was the current one

    def step(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        if self._phase == 1:
            return self._start_game(view, inbox)
        if self._phase % 2 == 0:
            return self._evaluate(inbox)
        return self._decide(inbox)

    def _start_game(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        self.table = neighbour_table(view.me.id, inbox)
        self.expect = frozenset(self.table)
        aset, self.mode = action_set(view, self.table, self.p.assumed_charge_rate,
                                     self.p.nominal_uav_speed)
        self.game = _Game(view, self.table, aset)
        n = len(aset)
        self.probs = [1.0 / n] * n if self.uniform_choice and n else softmax(aset.distances, self.p.tau)
        self.rounds = 1
        self.current = self._sample()
        return Step(send=self._proposal(), expect=self.expect)

    def _sample(self) -> int:
        aset = self.game.aset
        if not aset.points:
            return -1
        view = self._view
        assert view is not None
        u = uniform(self.seed, "softmax", self.agent_id, view.epoch, self.rounds)
        return aset.points[sample_index(self.probs, u)]

    def _proposal(self) -> Proposal:
        return Proposal(int(self.game.aset.side), self.current)

    def _evaluate(self, inbox: Sequence[Received]) -> Step:
        choices = {r.sender: r.msg for r in inbox
                   if r.sender in self.table and isinstance(r.msg, Proposal)}
        self._choices = choices
        if self.committed is not None:
            # frozen: from here on it alternates S = 1 and its frozen proposal (sent in
            # the previous phase) whatever it hears, so both stand for the epoch (once the
            # frozen proposal has gone out: a deadline can freeze it on another)
            self._stable = True
            return Step(send=Stability(True), expect=self.expect,
                        standing=2 if self._said_current else 0)
        self._stable, reward = self.game.stable(self.current, choices)
        if reward > self._best[0]:
            self._best = (reward, self.current)
        return Step(send=Stability(self._stable), expect=self.expect)

    def _decide(self, inbox: Sequence[Received]) -> Step:
        commit = None
        if self.committed is None:
            neighbours_stable = all(r.msg.stable for r in inbox
                                    if r.sender in self.table and isinstance(r.msg, Stability))
            if self._stable and neighbours_stable:
                commit = self._action(self.current)
            elif self.rounds >= self.p.max_rounds:
                self.current = self._best[1]
                commit = self._action(self.current)
            else:
                self.rounds += 1
                if not self.sequential or (not self._stable and all(
                        self.agent_id < r.sender for r in inbox
                        if r.sender in self.table and isinstance(r.msg, Stability)
                        and not r.msg.stable)):
                    self.current = self._sample()
            self.committed = commit
        self._said_current = True
        return Step(send=self._proposal(), commit=commit, expect=self.expect)

    def at_round_cap(self) -> Action:
        """The round cap's rule: the action of the round with the highest local reward
        (the current proposal if no round has been evaluated yet)."""
        if self._best[0] > -math.inf and self._best[1] != self.current:
            self.current = self._best[1]
            self._said_current = False
        return self._action(self.current)

    def _action(self, point: int) -> Action:
        side = self.game.aset.side
        if point < 0 or side == ActionKind.STAY:
            return Action.stay()
        return Action(side, point)


@register
class HoasRaln(HoasPaln):
    """HoAs-RALN: the same game with uniformly random proposals (paper Section 5.3 (5))."""

    name: ClassVar[str] = "hoas-raln"
    uniform_choice: ClassVar[bool] = True
