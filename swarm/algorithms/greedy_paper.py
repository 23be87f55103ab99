"""GREEDY as the paper's Section 5.3 (1) states it, with nothing added.

"Each agent independently selects the action that yields the highest immediate
benefit: the UAV chooses the nearest task point or charge point after
dimensionality reduction partitioning, the worker selects the closest task
point, and the vehicle selects the closest charge point. In cases where
multiple agents of the same type compete for the same task, the match with the
minimum distance is retained."

So every agent claims the nearest point of its action set (the UAV's side by
dimension reduction, :func:`swarm.algorithms.common.action_set`), and the
conflict rule between agents of the same kind on the same side is the nearest
claimant keeps the point (ties by lower id, :func:`claims.taken_points`). An
agent beaten on its point moves to its nearest point that is not taken; one
that is not beaten keeps its claim. There is **no partner ranking** (a point is
ranked by distance alone, whether or not a partner of the other kind is near)
and **no follow rule** (workers and vehicles do not follow UAV claims). The
strong row of the same name without the suffix (``greedy``) adds both.

Everything is deterministic (no random draw). Choices the text leaves open are
recorded in docs/baselines.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.algorithms.claims import Claim, ClaimAlgorithm


@register
class GreedyPaper(ClaimAlgorithm):
    """Nearest point of the action set; the nearest same-kind claimant keeps a point."""

    name: ClassVar[str] = "greedy-paper"
    messages: ClassVar[tuple[type, ...]] = (Beacon, Claim)

    def _nearest(self, exclude: set[int]) -> int:
        cands = [(d, p) for p, d in zip(self.aset.points, self.aset.distances, strict=True)
                 if p not in exclude]
        return min(cands)[1] if cands else -1

    def _first_claim(self) -> int:
        return self._nearest(set())

    def _next_claim(self, claims: Mapping[int, Claim]) -> int:
        taken = self._taken(claims)
        if self.current >= 0 and self.current not in taken:
            return self.current
        return self._nearest(taken)
