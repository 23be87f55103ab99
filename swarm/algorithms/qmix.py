"""MARL by QMIX (paper Section 5.3 (4)): per-agent Q networks trained through a monotone
mixing network over the global state, with a target network and epsilon-greedy
exploration, reward = tasks completed (:mod:`swarm.learn.qmix`).

The mixer is for training only. Executed per agent, the Q network sees only local
information (its own state, the points it senses, the beacons delivered to it) and
the agent commits the greedy action: a decentralized method like HoAs-PALN.
"""

from __future__ import annotations

from typing import ClassVar

from swarm.agent.algorithm import Params
from swarm.agent.registry import register
from swarm.algorithms.learned import LearnedParams, LearnedPolicy


class QmixParams(LearnedParams):
    """QMIX's weights: a checkpoint that `swarm train qmix` made."""

    method: ClassVar[str | None] = "qmix"


@register
class Qmix(LearnedPolicy):
    """The trained per-agent Q network's greedy action over local information."""

    name: ClassVar[str] = "qmix"
    checkpoint: ClassVar[str] = "qmix.pt"
    params_type: ClassVar[type[Params]] = QmixParams
