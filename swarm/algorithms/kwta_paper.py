"""K-WTA as the paper's Section 5.3 (2) states it, with nothing added.

"The UAV is divided into task UAVs and charging UAVs based on dimensionality
reduction partitioning. [...] the task UAVs and workers assess the task points
within their communication ranges (e.g. based on distance), retain the top K1
and K2 highest-scoring tasks, and then identify the intersection of these sets
to determine the triadic match for collaborative execution. If no intersection
exists, tasks are sequentially attempted in descending order of score.
Matching for charging follows a similar procedure."

Here: after the beacons every free agent broadcasts its top ``k1`` (UAVs) or
``k2`` (workers, vehicles) points of its action set, nearest first
(:class:`swarm.algorithms.kwta.TopK`). Its candidate list is

1. the points of its own top-K that are in the top-K of at least one neighbour
   of the partner kind on the same side (the intersection), in its **own** score
   order (no joint ranking of the match), then
2. the rest of its own top-K in score order (the stated fallback).

Nothing beyond the top-K is tried (the strong ``kwta`` row falls back to the
whole action set). Winner takes all between agents of the same kind: the best
score, i.e. the nearest claimant (ties by lower id), keeps a point and the others
move down their lists (claim rounds, :mod:`swarm.algorithms.claims`). An agent
whose list is exhausted stays. Deterministic. Open choices: docs/baselines.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import ClassVar

from swarm.agent.algorithm import Params, Received
from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import Kind
from swarm.algorithms.claims import Claim, ClaimAlgorithm
from swarm.algorithms.kwta import KwtaParams, TopK


@register
class KwtaPaper(ClaimAlgorithm):
    """Own top-K ∩ partners' top-K in own score order, then the rest of the top-K."""

    name: ClassVar[str] = "kwta-paper"
    params_type: ClassVar[type[Params]] = KwtaParams
    messages: ClassVar[tuple[type, ...]] = (Beacon, TopK, Claim)
    preamble: ClassVar[int] = 1

    def top_k(self) -> tuple[int, ...]:
        """My K best points, nearest first (ties by id)."""
        assert isinstance(self.params, KwtaParams)
        k = self.params.k1 if self.view.me.kind == Kind.UAV else self.params.k2
        ranked = sorted(zip(self.aset.distances, self.aset.points, strict=True))
        return tuple(p for _, p in ranked[:k])

    def _preamble_message(self) -> TopK:
        return TopK(int(self.aset.side), self.top_k())

    def _read_preamble(self, inbox: Sequence[Received]) -> None:
        pk = self.partner_kind()
        theirs: set[int] = set()
        for r in inbox:
            b = self.table.get(r.sender)
            if b is not None and b.kind == pk and isinstance(r.msg, TopK) \
                    and r.msg.side == self.aset.side:
                theirs.update(r.msg.points)
        mine = self.top_k()
        self.intersection = tuple(p for p in mine if p in theirs)
        self.candidates = [*self.intersection, *(p for p in mine if p not in theirs)]

    def _first_claim(self) -> int:
        return self.candidates[0] if self.candidates else -1

    def _next_claim(self, claims: Mapping[int, Claim]) -> int:
        taken = self._taken(claims)
        if self.current >= 0 and self.current not in taken:
            return self.current
        return next((p for p in self.candidates if p not in taken), -1)
