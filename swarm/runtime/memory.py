"""The in-memory runtime: every agent in one host over the in-memory transport, phase by
phase as barriers (lockstep): deterministic and fast. A thin driver over the host loop
(:func:`~swarm.runtime.host.lockstep_epoch`): it publishes the host's batches on their
cell keys, flushes, and steps."""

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
    batches,
    lockstep_epoch,
    make_host,
)
from swarm.runtime.spec import HostSpec
from transport.memory import MemoryTransport


class MemoryRuntime(Runtime):
    """All agents in one host; phases as barriers over the in-memory transport.

    ``on_phase`` sees every phase's frames before they are delivered (the conformance
    kit's send-every-phase check)."""

    def __init__(self, spec: HostSpec, agent_ids: Sequence[int], *, run_id: str = "local",
                 clock: Clock = time.perf_counter, on_phase: PhaseObserver | None = None,
                 trace: TraceHook | None = None) -> None:
        self.spec = spec
        self.transport = MemoryTransport()
        self.global_knowledge = spec.global_knowledge
        host, cells = make_host(spec, agent_ids, self.transport, run=run_id, clock=clock,
                                trace=trace)
        assert cells is not None
        self.host: AgentHost = host
        self.radio = host.radio
        self.cells = cells
        self.hop_s = spec.hop
        self._on_phase = on_phase

    def run_epoch(self, epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome:
        return lockstep_epoch(self.host, epoch, on_air, views, self._deliver,
                              listen=lambda h: self.cells.listen(h.listen_cells()),
                              on_phase=self._on_phase)

    def _deliver(self, out: Mapping[str, list[bytes]]) -> None:
        for key, data in batches(out):
            self.transport.publish(key, data)
        self.transport.flush()

    def close(self) -> None:
        self.cells.close()
        self.transport.close()
