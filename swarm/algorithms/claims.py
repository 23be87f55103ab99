"""Claim rounds: the conflict machinery shared by GREEDY and K-WTA (paper Section 5.3).

Both baselines let each agent pick a point by its own score and resolve
competition between agents *of the same kind* for the same point by distance:
the claimant nearest to the point keeps it (ties by lower id), the others move
on to their next candidate. Here that is a fixed number of message rounds:

* every free agent broadcasts a :class:`Claim` (its side, point and its
  distance to the point) each round;
* on receipt, a point is *taken* for an agent iff a neighbour of the same kind
  on the same side claims it from a smaller (distance, id); an agent whose
  point is taken moves to its next candidate that is not taken;
* after ``max_rounds`` rounds every free agent commits its last claim. All
  agents commit in the same phase, so the epoch ends there (bounded phases).

What a candidate list is, and whether an agent that was not beaten may still
switch, is the subclass's business (:meth:`ClaimAlgorithm._next_claim`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Annotated, ClassVar, NamedTuple

from pydantic import Field

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.views import EpochView, Kind
from swarm.algorithms.common import (
    ActionSetParams,
    BeaconFirst,
    action_set,
    dist,
    neighbour_table,
)


class Claim(NamedTuple):
    """The sender's current claim: side (ActionKind), point id (-1: none), distance to it, km."""

    side: int
    point: int
    dist: float


class ClaimParams(ActionSetParams):
    max_rounds: Annotated[int, Field(ge=1, le=1000)] = Field(
        6, description="claim/yield rounds per epoch; every free agent commits after the last")


def taken_points(me_id: int, me_kind: Kind, side: ActionKind, my_dist: Mapping[int, float],
                 table: Mapping[int, Beacon], claims: Mapping[int, Claim]) -> set[int]:
    """Points of my action set that a same-kind neighbour on my side claims from nearer.

    The nearest-distance rule of GREEDY / winners-take-all of K-WTA: for a point
    ``p`` claimed by neighbour ``j`` from ``d_j``, I lose ``p`` iff
    ``(d_j, j) < (Dis(me, p), me)``.
    """
    out: set[int] = set()
    for j, c in claims.items():
        b = table.get(j)
        if b is None or b.kind != me_kind or c.side != side or c.point < 0:
            continue
        mine = my_dist.get(c.point)
        if mine is not None and (c.dist, j) < (mine, me_id):
            out.add(c.point)
    return out


class ClaimAlgorithm(BeaconFirst):
    """Beacon, then ``max_rounds`` claim rounds (optionally after one preamble phase)."""

    params_type: ClassVar[type[Params]] = ClaimParams
    #: 1 if one phase between the beacon phase and the first claim exchanges other messages
    #: (K-WTA's top-K lists), else 0
    preamble: ClassVar[int] = 0

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        super().__init__(agent_id, params, seed)
        assert isinstance(params, ClaimParams)
        self.cp: ClaimParams = params

    # -- phases --------------------------------------------------------------
    def reset(self, view: EpochView) -> None:
        self.current = -1

    def step(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        if self._phase == 1:
            self.table = neighbour_table(view.me.id, inbox)
            self.expect = frozenset(self.table)
            self.aset, self.mode = action_set(view, self.table, self.cp.assumed_charge_rate,
                                              self.cp.nominal_uav_speed)
            self.my_dist = dict(zip(self.aset.points, self.aset.distances, strict=True))
            # task and charge ids overlap (unique within their kind): index my side's only
            mine = view.tasks if self.aset.side == ActionKind.TASK else view.charges
            self.points = {p.id: p for p in mine if p.id in self.my_dist}
            if self.preamble:
                return Step(send=self._preamble_message(), expect=self.expect)
        if self.committed is not None:  # everyone commits in the same phase; defensive only
            return Step(send=self._claim(), expect=self.expect, standing=1)
        if self._phase == 1 + self.preamble:
            if self.preamble:
                self._read_preamble(inbox)
            self.rounds = 1
            self.current = self._first_claim()
        else:
            claims = {r.sender: r.msg for r in inbox
                      if r.sender in self.table and isinstance(r.msg, Claim)}
            self.rounds += 1
            self.current = self._next_claim(claims)
        commit = None
        if self.rounds >= self.cp.max_rounds:
            commit = self.committed = self._action(self.current)
        # a committed agent repeats its last claim whatever it hears: it stands
        return Step(send=self._claim(), commit=commit, expect=self.expect,
                    standing=int(commit is not None))

    def at_round_cap(self) -> Action:
        """After the last round every free agent commits its last claim."""
        return self._action(self.current)

    # -- hooks ---------------------------------------------------------------
    def _preamble_message(self) -> object:
        raise NotImplementedError

    def _read_preamble(self, inbox: Sequence[Received]) -> None:
        raise NotImplementedError

    def _first_claim(self) -> int:
        """The point claimed in round 1 (-1: none)."""
        raise NotImplementedError

    def _next_claim(self, claims: Mapping[int, Claim]) -> int:
        """The point claimed after seeing the neighbours' claims of the previous round."""
        raise NotImplementedError

    # -- helpers -------------------------------------------------------------
    @property
    def view(self) -> EpochView:
        assert self._view is not None
        return self._view

    def _taken(self, claims: Mapping[int, Claim]) -> set[int]:
        return taken_points(self.agent_id, self.view.me.kind, self.aset.side, self.my_dist,
                            self.table, claims)

    def _claim(self) -> Claim:
        d = self.my_dist.get(self.current, math.inf) if self.current >= 0 else 0.0
        return Claim(int(self.aset.side), self.current, d)

    def _action(self, point: int) -> Action:
        if point < 0 or self.aset.side == ActionKind.STAY:
            return Action.stay()
        return Action(self.aset.side, point)

    def partner_kind(self) -> Kind:
        """The kind that completes my side's match: UAV for ground agents, else worker/vehicle."""
        if self.view.me.kind != Kind.UAV:
            return Kind.UAV
        return Kind.WORKER if self.aset.side == ActionKind.TASK else Kind.VEHICLE

    def partner_can_reach(self, b: Beacon, point: int) -> bool:
        """Whether neighbour ``b`` (of the partner kind) could be at ``point`` this epoch.

        Judged from its beacon: the point is within its sensing range (its radius
        is not beaconed; every agent's radius is taken equal to mine), it gets
        there before its downtime, and a UAV has at least the point's distance
        plus the task's cost in range.
        """
        p = self.points[point]
        d = dist(b.x, b.y, p.x, p.y)
        if d > self.view.me.radius + 1e-9:
            return False
        if self.view.t_min + d / b.speed >= b.downtime:
            return False
        return not (b.kind == Kind.UAV and d + p.cost > b.power + 1e-9)
