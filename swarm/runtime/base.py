"""The runtime interface: run one decision epoch for the online agents.

Runtimes move frames between agent hosts; they never look inside messages.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from swarm.agent.views import EpochView
from swarm.runtime.host import Commit, HostCounters


@dataclass
class EpochOutcome:
    commits: dict[int, Commit]
    counters: HostCounters
    phases: int
    wall_s: float  # epoch start to the last commit
    timeouts: int = 0  # agents forced to stay because the epoch hit its phase cap
    extra: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class OnAir:
    """The agents on the air this epoch: ids, true positions and radii (from the world)."""

    ids: NDArray[np.int64]
    xy: NDArray[np.float64]
    radius: NDArray[np.float64]


class Runtime(ABC):
    """Runs one decision epoch for the given online agents and returns their commits."""

    #: True for reference methods whose agents know everything (global sensing, no range rule)
    global_knowledge: bool = False

    @abstractmethod
    def run_epoch(self, epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome: ...

    def close(self) -> None:  # noqa: B027  (optional hook)
        """Release sessions and processes."""
