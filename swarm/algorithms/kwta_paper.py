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

from collections.abc import Sequence
from typing import ClassVar

from swarm.agent.algorithm import Received
from swarm.agent.registry import register
from swarm.algorithms.kwta import Kwta, TopK


@register
class KwtaPaper(Kwta):
    """Own top-K ∩ partners' top-K in own score order, then the rest of the top-K (the
    top-K lists and their messages are k-WTA's; the choice among them is the paper's)."""

    name: ClassVar[str] = "kwta-paper"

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
