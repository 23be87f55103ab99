"""HoAs-MGM: HoAs-PALN repaired with MGM-style gain exchange (docs/guarantees.md).

HoAs-PALN resamples *every* agent whose neighbourhood is not stable, so
neighbours keep undoing each other's moves and many epochs end at
``max_rounds`` without a local Nash state. HoAs-MGM keeps the paper's pieces
(neighbour table, dimension reduction, action set, softmax start, the rewards
``task_reward`` / ``charge_reward`` and the test S_i) and changes only how an
unstable neighbourhood moves on, following MGM (Maheswaran, Pearce, Tambe
2004, "Maximum Gain Message"):

* phase 0  beacon (as HoAs-PALN);
* phase 1  neighbour table, side, P_i, a softmax sample; broadcast it;
* phase 2r (proposals in) compute the best-response gain
  ``g_i = max_{a in P_i} Reward_i(a) - Reward_i(current)`` with the neighbours'
  actions fixed; broadcast it;
* phase 2r+1 (gains in) the agent whose gain is positive and the largest in
  its neighbourhood (ties: lower id) moves to its best response; nobody else
  moves; broadcast the (new) proposal.

Because two neighbours never move in the same round, every move raises the
mover's reward with everything it sees fixed; an agent's gain is 0 exactly
when S_i = 1. (Unlike MGM on a constraint graph, the paper's neighbourhood
rewards are not a potential: a move can lower the sum of the local rewards,
see the test pinning this down, so termination rests on ``max_rounds``; in
our runs it is never reached.) An agent commits only when the flooded activity record
(:class:`~swarm.algorithms.consensus.Flood`) proves that no agent of its
connected component has had a positive gain for a full round: the state is
then a fixed point, so every agent's final action passes the paper's local
Nash test against its neighbours' final actions. ``max_rounds`` bounds an
epoch; an agent that reaches it commits its current action and records it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Annotated, ClassVar, NamedTuple

from pydantic import Field

from swarm.agent.actions import Action
from swarm.agent.algorithm import Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import EpochView
from swarm.algorithms.consensus import Flood
from swarm.algorithms.hoas import HoasPaln, HoasParams, Proposal, _Game

_EPS = 1e-9



class MgmProposal(NamedTuple):
    """The sender's current action, with its flooded activity phase and new ids."""

    side: int
    point: int
    active: int
    ids: tuple[int, ...]


class MgmGain(NamedTuple):
    """The sender's best-response gain this round, with its flood fields."""

    gain: float
    active: int
    ids: tuple[int, ...]


class MgmParams(HoasParams):
    max_rounds: Annotated[int, Field(ge=1, le=10_000)] = Field(
        150, description="gain rounds per epoch before an agent commits its current action")


def point_rewards(game: _Game, choices: Mapping[int, Proposal]) -> dict[int, float]:
    """``game.reward(p, choices)`` for every p in P_i and for staying (-1), in one pass."""
    pts = (-1, *game.aset.points)
    return dict(zip(pts, game.rewards(pts, choices), strict=True))


def best_response(game: _Game, current: int,
                  choices: Mapping[int, Proposal]) -> tuple[float, int]:
    """(gain, best point): the gain is 0 and the point ``current`` when no action raises the reward.

    Among equally good improving actions the nearest wins (then the lower id).
    """
    rewards = point_rewards(game, choices)
    mine = rewards.get(current, 0.0)
    best, best_key = current, None
    for p, d in zip(game.aset.points, game.aset.distances, strict=True):
        if rewards[p] > mine + _EPS:
            key = (-rewards[p], d, p)
            if best_key is None or key < best_key:
                best, best_key = p, key
    return (rewards[best] - mine, best) if best_key is not None else (0.0, current)


@register
class HoasMgm(HoasPaln):
    """HoAs-PALN with MGM moves: only the neighbourhood's largest gain moves, to its best response."""

    name: ClassVar[str] = "hoas-mgm"
    params_type: ClassVar[type[Params]] = MgmParams
    messages: ClassVar[tuple[type, ...]] = (Beacon, MgmProposal, MgmGain)

    def reset(self, view: EpochView) -> None:
        super().reset(view)
        self.moves = 0
        self._gain, self._target = 0.0, -1
        self._gains: dict[int, float] = {}  # last gain heard from each neighbour

    def step(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        if self._phase == 1:
            step = self._start_game(view, inbox)  # table, side, P_i, softmax sample
            self.flood = Flood(self.agent_id, self.table, self._phase)
            return step._replace(send=self._mgm_proposal())
        mine = [r for r in inbox if r.sender in self.table]
        self.flood.merge((r.msg.active, r.msg.ids) for r in mine
                         if isinstance(r.msg, MgmProposal | MgmGain))
        if self._phase % 2 == 0:
            return self._gain_phase(mine)
        return self._move_phase(mine)

    def _gain_phase(self, inbox: Sequence[Received]) -> Step:
        # a neighbour keeps its action until it announces a move, so a lost frame leaves the
        # last action heard in place (HoAs-PALN would drop the neighbour for the round)
        self._choices.update((r.sender, Proposal(r.msg.side, r.msg.point)) for r in inbox
                             if isinstance(r.msg, MgmProposal))
        if self.committed is None:
            self._gain, self._target = best_response(self.game, self.current, self._choices)
            if self._gain > _EPS:
                self.flood.mark(self._phase)
        else:
            self._gain = 0.0  # frozen: it cannot move, so it must not block a neighbour
        return Step(send=MgmGain(self._gain, self.flood.last_active, self.flood.delta),
                    expect=self.expect)

    def _move_phase(self, inbox: Sequence[Received]) -> Step:
        commit = None
        if self.committed is None:
            self._gains.update((r.sender, r.msg.gain) for r in inbox if isinstance(r.msg, MgmGain))
            mine = (self._gain, -self.agent_id)
            if self._gain > _EPS and all(mine > (g, -j) for j, g in self._gains.items()):
                self.current = self._target
                self.moves += 1
            commit = self.settle(self.flood.quiet(self._phase, multiple=1), self.p.max_rounds,
                                 lambda: self._action(self.current), "gain rounds")
            if commit is None:
                self.rounds += 1
            self.committed = commit
        return Step(send=self._mgm_proposal(), commit=commit, expect=self.expect)

    def at_round_cap(self) -> Action:
        """MGM's cap commits the current action."""
        return self._action(self.current)

    def _mgm_proposal(self) -> MgmProposal:
        return MgmProposal(int(self.game.aset.side), self.current, self.flood.last_active,
                           self.flood.delta)

    # -- what the verification needs -------------------------------------------
    @property
    def final_neighbour_actions(self) -> dict[int, Proposal]:
        """The neighbours' actions this agent received last (their final ones once all committed)."""
        return dict(self._choices)

    def is_local_nash(self, choices: Mapping[int, Proposal] | None = None) -> bool:
        """The paper's S_i for the current action against ``choices`` (default: the last received)."""
        if self._view is None or self._view.me.busy or not hasattr(self, "game"):
            return True  # busy agents take no decision
        return self.game.stable(self.current, self._choices if choices is None else choices)[0]

