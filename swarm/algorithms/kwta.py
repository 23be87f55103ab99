"""K-WTA, K-winners-take-all (paper Section 5.3 (2)), with a real exchange of top-K lists.

UAVs take a side by dimension reduction. Every agent scores the points of its
action set by distance (nearer is better) and broadcasts its top ``k1`` (UAVs)
or ``k2`` (workers, vehicles) as a :class:`TopK` message. An agent's candidate
list is then

1. the points of its own top-K that are also in the top-K of at least one
   neighbour of the partner kind on the same side (the intersection that makes a
   triadic match), best match first: by the sum of its own rank and the best
   rank a partner gives the point, ties in the UAV's order (so that a UAV and a
   worker that share several points pick the same one); then
2. the rest of its top-K, in score order ("if no intersection exists, tasks are
   sequentially attempted in descending order of score"); then
3. the rest of its action set, in score order (so that a K smaller than the
   competition does not leave an agent idle next to a free point).

Competition for a point between agents of the same kind is winner-takes-all:
the best score (the nearest claimant, ties by id) keeps it and the others move
down their lists (claim rounds, :mod:`swarm.algorithms.claims`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Annotated, ClassVar, NamedTuple

from pydantic import Field

from swarm.agent.algorithm import Params, Received
from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import Kind
from swarm.algorithms.claims import Claim, ClaimAlgorithm, ClaimParams


class TopK(NamedTuple):
    """The sender's side (ActionKind) and its top-K points, best first."""

    side: int
    points: tuple[int, ...]


class KwtaParams(ClaimParams):
    k1: Annotated[int, Field(ge=1, le=1000)] = Field(
        8, description="K1: how many best points a UAV keeps")
    k2: Annotated[int, Field(ge=1, le=1000)] = Field(
        8, description="K2: how many best points a worker or vehicle keeps")


@register
class Kwta(ClaimAlgorithm):
    """Top-K lists, their intersection, then winner-takes-all by score."""

    name: ClassVar[str] = "kwta"
    params_type: ClassVar[type[Params]] = KwtaParams
    messages: ClassVar[tuple[type, ...]] = (Beacon, TopK, Claim)
    preamble: ClassVar[int] = 1

    def _ranked(self) -> list[int]:
        return [p for _, p in sorted(zip(self.aset.distances, self.aset.points, strict=True))]

    def top_k(self) -> tuple[int, ...]:
        assert isinstance(self.params, KwtaParams)
        k = self.params.k1 if self.view.me.kind == Kind.UAV else self.params.k2
        return tuple(self._ranked()[:k])

    def _preamble_message(self) -> TopK:
        return TopK(int(self.aset.side), self.top_k())

    def _read_preamble(self, inbox: Sequence[Received]) -> None:
        pk = self.partner_kind()
        theirs: dict[int, int] = {}  # point -> best rank any partner-kind neighbour gives it
        for r in inbox:
            b = self.table.get(r.sender)
            if b is not None and b.kind == pk and isinstance(r.msg, TopK) \
                    and r.msg.side == self.aset.side:
                for rank, p in enumerate(r.msg.points):
                    theirs[p] = min(theirs.get(p, rank), rank)
        mine = self.top_k()
        my_rank = {p: k for k, p in enumerate(mine)}
        uav_is_me = self.view.me.kind == Kind.UAV

        def joint(p: int) -> tuple[int, int, int]:
            # the match's score: both ranks; ties in the UAVs' order, so both sides agree
            return (my_rank[p] + theirs[p], my_rank[p] if uav_is_me else theirs[p], p)

        inter = sorted((p for p in mine if p in theirs), key=joint)
        rest = [p for p in mine if p not in theirs]
        self.intersection = tuple(inter)
        self.candidates = [*inter, *rest, *(p for p in self._ranked() if p not in my_rank)]

    def _first_claim(self) -> int:
        return self.candidates[0] if self.candidates else -1

    def _next_claim(self, claims: Mapping[int, Claim]) -> int:
        taken = self._taken(claims)
        if self.current >= 0 and self.current not in taken:
            return self.current
        return next((p for p in self.candidates if p not in taken), -1)
