"""MADL, multi-agent deep learning (paper Section 5.3 (3)): one shared network over the
global distribution of tasks and charges plus each agent's local state, trained
end-to-end for immediate task completion (:mod:`swarm.learn.madl`).

Executed per agent: a beacon round, then the network's greedy action over the
observation of :mod:`swarm.algorithms.observation`. The distribution map it reads is
global information, so MADL declares ``Knowledge.GLOBAL`` like the oracle: every
online agent hears every beacon and senses every point; the candidate actions are
still the points of its own action set within its radius.
"""

from __future__ import annotations

from typing import ClassVar

from swarm.agent.algorithm import Knowledge, Params
from swarm.agent.registry import register
from swarm.algorithms.learned import LearnedParams, LearnedPolicy


class MadlParams(LearnedParams):
    """MADL's weights: a checkpoint that `swarm train madl` made."""

    method: ClassVar[str | None] = "madl"


@register
class Madl(LearnedPolicy):
    """The shared MADL network's greedy action (global distribution map, local actions)."""

    name: ClassVar[str] = "madl"
    knowledge: ClassVar[Knowledge] = Knowledge.GLOBAL
    checkpoint: ClassVar[str] = "madl.pt"
    params_type: ClassVar[type[Params]] = MadlParams
