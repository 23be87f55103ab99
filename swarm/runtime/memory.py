"""The in-memory runtime: every agent in one host, phase by phase as barriers (lockstep):
deterministic and fast. A thin driver over the host loop
(:func:`~swarm.runtime.host.lockstep_epoch`): every frame a phase produced is its own host's,
so it hands them straight back (:meth:`~swarm.runtime.host.AgentHost.hear_own`: the same
buffering and counts as if they had crossed a transport, nothing encoded twice or
decoded), and steps."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

from swarm.agent.views import EpochView
from swarm.runtime.base import EpochOutcome, OnAir, Runtime
from swarm.runtime.host import (
    AgentHost,
    Clock,
    PhaseObserver,
    TraceHook,
    lockstep_epoch,
    make_host,
)
from swarm.runtime.spec import HostSpec


class MemoryRuntime(Runtime):
    """All agents in one host; phases as barriers; the host hears its own frames.

    ``on_phase`` sees every phase's frames before they are delivered (the conformance
    kit's send-every-phase check)."""

    def __init__(self, spec: HostSpec, agent_ids: Sequence[int], *, run_id: str = "local",
                 clock: Clock = time.perf_counter, on_phase: PhaseObserver | None = None,
                 trace: TraceHook | None = None) -> None:
        self.spec = spec
        self.global_knowledge = spec.global_knowledge
        host, _ = make_host(spec, agent_ids, run=run_id, clock=clock, trace=trace)
        self.host: AgentHost = host
        self.radio = host.radio
        self.hop_s = spec.hop
        self._on_phase = on_phase

    def run_epoch(self, epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome:
        return lockstep_epoch(self.host, epoch, on_air, views, self._deliver,
                              on_phase=self._on_phase)

    def _deliver(self, _out: Mapping[str, list[bytes]]) -> None:
        self.host.hear_own()

    def close(self) -> None:
        pass
