"""The runtime interface: run one decision epoch for the online agents.

Runtimes move frames between agent hosts; they never look inside messages.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm.agent.actions import Action
from swarm.agent.views import EpochView


@dataclass
class HostCounters:
    """What one host counted in one epoch (summed over hosts by the world, and over the
    epochs by the run). Each field's name, meaning and unit is its entry in
    :mod:`swarm.measures`, the registry the result files follow (a test keeps the two in
    step): ``frames_sent`` is the swarm's message cost, ``frames_wire`` the emulator's."""

    frames_sent: int = 0
    bytes_sent: int = 0
    frames_delivered: int = 0  # (frame, receiver) pairs the radio let through
    frames_dropped: int = 0  # heard in range but dropped by loss / partition / failure
    frames_invalid: int = 0  # undecodable frames or bodies
    frames_stale: int = 0  # frames of an earlier phase or epoch
    frames_early: int = 0  # frames of a later phase, buffered until their phase
    frames_rejected: int = 0  # failed authentication or validation (forged, phase beyond the cap)
    frames_late: int = 0  # arrived, but their emulated delay was not over at the phase timeout
    phase_timeouts: int = 0  # phases ended by the timeout, and agents forced at the phase cap
    agent_errors: int = 0
    frames_unheard: int = 0  # from a sender in a heard cell but out of every local agent's range
    frames_ahead: int = 0  # of a later epoch than the host's own (benign: it had not begun it)
    frames_wire: int = 0  # frames put on the transport (a standing frame once)
    deliveries: int = 0  # messages handed to the algorithms' inboxes
    agent_calls: int = 0  # on_epoch_start and on_phase calls
    deadline_cuts: int = 0  # agents whose messaging clock passed the decision deadline
    # the pairs the radio lost (frames_dropped), by cause (swarm.runtime.airstats)
    frames_lost_snr: int = 0  # path loss or fading: the SNR fell short
    frames_lost_collision: int = 0  # interferers on the air: the SINR fell short
    frames_lost_burst: int = 0  # a Gilbert-Elliott burst
    frames_lost_half_duplex: int = 0  # the receiver was transmitting
    frames_lost_queue: int = 0  # never on the air: the duty cycle or the queue
    frames_lost_cut: int = 0  # a partition, a failed radio or the configured loss draw

    def as_list(self) -> list[int]:
        return [getattr(self, f.name) for f in fields(self)]

    @classmethod
    def from_list(cls, values: Sequence[int]) -> HostCounters:
        names = [f.name for f in fields(cls)]
        if len(values) != len(names):
            raise ValueError(f"host counters need {len(names)} values, got {len(values)}")
        return cls(**{n: int(v) for n, v in zip(names, values, strict=True)})

    def __iadd__(self, other: HostCounters) -> HostCounters:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))
        return self


@dataclass(frozen=True)
class Commit:
    action: Action
    wall_s: float  # emulator wall time from the epoch start to the commit
    phase: int
    rounds: int
    critical_s: float = 0.0  # causal critical path to the commit (virtual seconds)
    #: the messaging part of ``critical_s``: the emulated link delays alone (no computation,
    #: no per-hop cost), the same in every runtime: when a decision takes effect in the
    #: world under ``--decision-time world``
    message_s: float = 0.0


@dataclass
class EpochOutcome:
    commits: dict[int, Commit]
    counters: HostCounters
    phases: int
    wall_s: float  # epoch start to the last commit
    extra: dict[str, float] = field(default_factory=dict)
    cpu_s: float = 0.0  # CPU time of every agent's calls (unscaled)
    figures: dict[str, Any] = field(default_factory=dict)  # the agents' own (swarm.figures)
    #: what the radio did beyond the counts (a swarm.runtime.airstats.ChannelTally)
    channel: Any = None

    @property
    def critical_s(self) -> float:
        """The latest commit's causal critical path: the epoch's decision latency as a swarm
        with a processor per agent would see it."""
        return max((c.critical_s for c in self.commits.values()), default=0.0)


@dataclass(frozen=True)
class OnAir:
    """The agents on the air this epoch: ids, true positions and radii (from the world)."""

    ids: NDArray[np.int64]
    xy: NDArray[np.float64]
    radius: NDArray[np.float64]


#: ``(epoch, views, outcome)``: called after every epoch a run negotiated (the views of
#: its online agents and what came of it), before the world applies the commits
EpochObserver = Callable[[int, Sequence[EpochView], EpochOutcome], None]


class Runtime(ABC):
    """Runs one decision epoch for the given online agents and returns their commits."""

    #: True for reference methods whose agents know everything (global sensing, no range rule)
    global_knowledge: bool = False
    _observers: tuple[EpochObserver, ...] = ()

    @abstractmethod
    def run_epoch(self, epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome: ...

    def observe(self, observer: EpochObserver) -> None:
        """Call ``observer(epoch, views, outcome)`` after every epoch :func:`simulate` runs
        (a test's checks, a recorder, a live view); observers run in the order added."""
        self._observers = (*self._observers, observer)

    def notify(self, epoch: int, views: Sequence[EpochView], outcome: EpochOutcome) -> None:
        """Hand an epoch to the observers (the simulation loop calls it)."""
        for fn in self._observers:
            fn(epoch, views, outcome)

    def epoch_finished(self, entry: dict[str, Any], world: Any) -> None:  # noqa: B027
        """After each epoch: its ``result.json`` entry and the world once the epoch's
        commits are applied (positions still those of the epoch start). An observer's
        hook: the networked world publishes it for the live viewer (docs/viewer.md);
        it must not change the world."""

    def close(self) -> None:  # noqa: B027  (optional hook)
        """Release sessions and processes."""
