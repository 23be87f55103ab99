"""GREEDY (paper Section 5.3 (1)), as strong as its description allows (docs/spec.md §7).

Each agent takes the point of highest immediate benefit: a UAV the nearest
point of the side chosen by dimension reduction (R_task vs R_charge), a worker
the nearest task point, a vehicle the nearest charge point. When several agents
of the same kind compete for a point the nearest keeps it (claim rounds,
:mod:`swarm.algorithms.claims`); a loser moves to its next-nearest point that is
not taken. A point is only worth something if a partner of the other kind
comes too, so "immediate benefit" ranks points first by partner presence, then
by distance:

* a UAV ranks the points of its action set by (no partner claims it, no partner
  could reach it, distance); it keeps its claim unless it is beaten on it;
* a worker or vehicle ranks them by (no UAV claims it, no UAV could reach it,
  distance), and keeps its claim only while it is not beaten *and* a UAV claims
  the same point: the ground side follows the UAVs, which are the scarce side,
  so the two kinds never chase each other back and forth.

Everything is deterministic (no random draw). Choices are in docs/baselines.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import Kind
from swarm.algorithms.claims import Claim, ClaimAlgorithm


@register
class Greedy(ClaimAlgorithm):
    """Nearest point first; same-kind conflicts go to the nearest claimant."""

    name: ClassVar[str] = "greedy"
    messages: ClassVar[tuple[type, ...]] = (Beacon, Claim)

    def _partner_claims(self, claims: Mapping[int, Claim]) -> set[int]:
        pk = self.partner_kind()
        return {c.point for j, c in claims.items()
                if c.side == self.aset.side and c.point >= 0 and self.table[j].kind == pk}

    def _reachable(self) -> set[int]:
        """Points of my action set that some neighbour of the partner kind could reach."""
        pk = self.partner_kind()
        partners = [b for b in self.table.values() if b.kind == pk]
        return {p for p in self.aset.points if any(self.partner_can_reach(b, p) for b in partners)}

    def _best(self, exclude: set[int], claimed: set[int]) -> int:
        reach = self._reachable()
        cands = [(p not in claimed, p not in reach, d, p)
                 for p, d in zip(self.aset.points, self.aset.distances, strict=True)
                 if p not in exclude]
        return min(cands)[3] if cands else -1

    def _first_claim(self) -> int:
        return self._best(set(), set())

    def _next_claim(self, claims: Mapping[int, Claim]) -> int:
        taken = self._taken(claims)
        claimed = self._partner_claims(claims)
        cur = self.current
        if cur >= 0 and cur not in taken and (self.view.me.kind == Kind.UAV or cur in claimed):
            return cur
        best = self._best(taken, claimed)
        if best < 0 and cur >= 0 and cur not in taken:
            return cur
        return best
