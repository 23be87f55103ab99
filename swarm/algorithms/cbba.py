"""CBBA (Choi, Brunet, How 2009) with bundles of length one, i.e. CBAA, as per-agent logic.

Each agent commits one target per epoch, so its bundle holds at most one
point and CBBA reduces to the consensus-based *auction* algorithm (CBAA); the
diminishing-marginal-gain condition that CBBA's convergence proof needs holds
trivially, since a bid never depends on the rest of a bundle.

The triadic matching becomes four independent auctions, one per *role*:
task-mode UAVs and workers each bid on task points, charge-mode UAVs and
vehicles each bid on charge points (the paper's dimension reduction picks a
UAV's side). An item is a (role, point) pair, so a task point can have one
winning UAV *and* one winning worker. A bid rewards a point where a partner of
the other role (from the beacons) can arrive soon::

    score = value * exp(-max(t_self, t_partner) / horizon)      partner in range
    score = value * no_partner_factor * exp(-t_self / horizon)  none in range

with value = task weight (task side), ``(Fullpower - uPow) / Fullpower`` of the
UAV to be charged (charge side; a vehicle takes its best UAV neighbour).

One phase is one CBAA iteration:

1. consensus: merge the neighbours' winning bids per item by max-consensus
   (higher bid, then lower winner id); an agent whose item now has another
   winner has been outbid and drops it;
2. auction: an agent holding nothing bids on its best item that it can still
   win (its score beats the item's current winning bid) and records the bid
   with its timestamp (the phase);
3. broadcast the entries that changed (the whole table every ``full_every``
   phases, which repairs lost frames), the latest phase of any bid it knows
   of and the agent ids it learned (:class:`~swarm.algorithms.consensus.Flood`).

Scores are fixed for the epoch, so winning bids only increase and the auction
converges: conflict-free (one winner per item in a connected component)
within ``N * D`` iterations. An agent commits its item (or stays) once no bid
has been placed anywhere in its component for ``2 D + 2`` phases, with ``D``
its flooded diameter bound, which proves the tables agree everywhere; the
typed ``max_rounds`` bounds the epoch (recorded in ``hit_bound``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, ClassVar, NamedTuple

from pydantic import Field

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import EpochView, Kind
from swarm.algorithms.common import ActionSetParams, BeaconFirst, action_set, dist, neighbour_table
from swarm.algorithms.consensus import Flood


class Bids(NamedTuple):
    """Winning bids that changed at the sender, as parallel columns, and its flood fields."""

    roles: tuple[int, ...]
    points: tuple[int, ...]
    bids: tuple[float, ...]
    winners: tuple[int, ...]
    stamps: tuple[int, ...]
    active: int
    ids: tuple[int, ...]


class Entry(NamedTuple):
    """The winning bid an agent knows for one item, and the phase it was placed in."""

    bid: float
    winner: int
    stamp: int

    def beats(self, other: Entry | None) -> bool:
        return other is None or (self.bid, -self.winner) > (other.bid, -other.winner)


def role_of(kind: Kind, side: ActionKind) -> int:
    """The auction an agent takes part in: its kind and its side."""
    return int(kind) * 3 + int(side)


class CbbaParams(ActionSetParams):
    max_rounds: Annotated[int, Field(ge=1, le=10_000)] = Field(
        200, description="consensus iterations (phases) per epoch before an agent commits")
    horizon_min: Annotated[float, Field(gt=0)] = Field(
        20.0, description="minutes over which a bid decays with the pair's arrival time")
    no_partner_factor: Annotated[float, Field(ge=0, le=1)] = Field(
        0.2, description="share of a point's value bid when no partner of the other role is in range")
    full_every: Annotated[int, Field(ge=1)] = Field(
        10, description="every this many phases an agent sends its whole table, not only changes")


_PARTNER = {(Kind.UAV, ActionKind.TASK): Kind.WORKER, (Kind.WORKER, ActionKind.TASK): Kind.UAV,
            (Kind.UAV, ActionKind.CHARGE): Kind.VEHICLE, (Kind.VEHICLE, ActionKind.CHARGE): Kind.UAV}


def scores(view: EpochView, table: dict[int, Beacon], side: ActionKind,
           points: Sequence[int], p: CbbaParams) -> dict[int, float]:
    """The bid of this agent on each point of its action set (all > 0)."""
    me = view.me
    pos = {q.id: q for q in (view.tasks if side == ActionKind.TASK else view.charges)}
    partner = _PARTNER.get((me.kind, side))
    mates = [b for b in table.values() if b.kind == partner]
    out: dict[int, float] = {}
    for pid in points:
        q = pos[pid]
        t_self = dist(me.x, me.y, q.x, q.y) / me.speed
        lone = p.no_partner_factor * math.exp(-t_self / p.horizon_min)
        if side == ActionKind.TASK:
            value = q.weight
            t_mate = min((dist(b.x, b.y, q.x, q.y) / b.speed for b in mates), default=math.inf)
            s = value * (math.exp(-max(t_self, t_mate) / p.horizon_min) if mates else lone)
        elif me.kind == Kind.UAV:
            value = (me.full_power - me.power) / me.full_power + 1e-3
            t_mate = min((dist(b.x, b.y, q.x, q.y) / b.speed for b in mates), default=math.inf)
            s = value * (math.exp(-max(t_self, t_mate) / p.horizon_min) if mates else lone)
        else:  # a vehicle serves its most depleted UAV neighbour that can get there soon
            s = max(((b.full_power - b.power) / b.full_power + 1e-3)
                    * math.exp(-max(t_self, dist(b.x, b.y, q.x, q.y) / b.speed) / p.horizon_min)
                    for b in mates) if mates else 1e-3 * lone
        out[pid] = max(s, 1e-12)
    return out


@register
class Cbba(BeaconFirst):
    """CBBA/CBAA: per-role auctions with max-consensus on winning bids; one point per agent."""

    name: ClassVar[str] = "cbba"
    params_type: ClassVar[type[Params]] = CbbaParams
    messages: ClassVar[tuple[type, ...]] = (Beacon, Bids)

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        super().__init__(agent_id, params, seed)
        assert isinstance(params, CbbaParams)
        self.p: CbbaParams = params

    def reset(self, view: EpochView) -> None:
        self.assigned: int | None = None  # the point this agent currently wins
        self.bids: dict[tuple[int, int], Entry] = {}

    def step(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        changed: set[tuple[int, int]] = set()
        if self._phase == 1:
            self.table = neighbour_table(view.me.id, inbox)
            self.expect = frozenset(self.table)
            self.aset, _ = action_set(view, self.table, self.p.assumed_charge_rate,
                                      self.p.nominal_uav_speed)
            self.role = role_of(view.me.kind, self.aset.side)
            self.score = scores(view, self.table, self.aset.side, self.aset.points, self.p)
            self.flood = Flood(self.agent_id, self.table, self._phase)
        else:
            msgs = [r.msg for r in inbox if r.sender in self.table and isinstance(r.msg, Bids)]
            self.flood.merge((m.active, m.ids) for m in msgs)
            changed = self._consensus(msgs)
        self.rounds = self._phase
        commit = None
        if self.committed is None:
            changed |= self._auction()
            commit = self.settle(self._phase > 1 and self.flood.quiet(self._phase, multiple=2),
                                 self.p.max_rounds, self._action)
            self.committed = commit
        if self._phase % self.p.full_every == 0:
            changed = set(self.bids)  # repairs what lost frames left out; costs bytes only
        return Step(send=self._message(changed), commit=commit, expect=self.expect)

    def _consensus(self, msgs: Sequence[Bids]) -> set[tuple[int, int]]:
        changed: set[tuple[int, int]] = set()
        for m in msgs:
            for role, pt, bid, win, stamp in zip(m.roles, m.points, m.bids, m.winners, m.stamps,
                                                 strict=True):
                e, key = Entry(bid, win, stamp), (role, pt)
                if e.beats(self.bids.get(key)):
                    self.bids[key] = e
                    changed.add(key)
        if self.assigned is not None and self.bids[(self.role, self.assigned)].winner != self.agent_id:
            self.assigned = None  # outbid: bid again on what is left
        return changed

    def _auction(self) -> set[tuple[int, int]]:
        if self.assigned is not None or not self.aset.points:
            return set()
        best: tuple[float, float, int] | None = None
        for pid, d in zip(self.aset.points, self.aset.distances, strict=True):
            mine = Entry(self.score[pid], self.agent_id, self._phase)
            if mine.beats(self.bids.get((self.role, pid))):
                key = (-mine.bid, d, pid)
                if best is None or key < best:
                    best = key
        if best is None:
            return set()
        pid = best[2]
        self.assigned = pid
        self.bids[(self.role, pid)] = Entry(self.score[pid], self.agent_id, self._phase)
        self.flood.mark(self._phase)
        return {(self.role, pid)}

    def _message(self, changed: set[tuple[int, int]]) -> Bids:
        keys = sorted(changed)
        es = [self.bids[k] for k in keys]
        return Bids(tuple(k[0] for k in keys), tuple(k[1] for k in keys),
                    tuple(e.bid for e in es), tuple(e.winner for e in es),
                    tuple(e.stamp for e in es), self.flood.last_active, self.flood.delta)

    def at_round_cap(self) -> Action:
        """The cap commits the point this agent currently wins."""
        return self._action()

    def _action(self) -> Action:
        if self.assigned is None or self.aset.side == ActionKind.STAY:
            return Action.stay()
        return Action(self.aset.side, self.assigned)

