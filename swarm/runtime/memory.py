"""The in-memory runtime: every agent in one host over the in-memory transport, phase by
phase as barriers (lockstep): deterministic and fast. A thin driver over the host loop:
it publishes the host's batches on their cell keys, flushes, and steps."""

from __future__ import annotations

import time
from collections.abc import Sequence

from swarm.agent.algorithm import Algorithm, Knowledge, Params
from swarm.agent.views import EpochView
from swarm.radio import CellListener, RadioConfig, RadioModel
from swarm.runtime.base import EpochOutcome, OnAir, Runtime
from swarm.runtime.host import AgentHost, Clock, batches
from transport.memory import MemoryTransport


class MemoryRuntime(Runtime):
    """All agents in one host; phases as barriers over the in-memory transport."""

    def __init__(self, algo_cls: type[Algorithm], params: Params, seed: int,
                 agent_ids: Sequence[int], radio: RadioConfig, *, cell_km: float,
                 run_id: str = "local", max_phases: int = 1000,
                 clock: Clock = time.perf_counter, cpu_scale: float = 1.0,
                 hop_s: float = 0.0, standing: bool = True) -> None:
        self.transport = MemoryTransport()
        self.global_knowledge = algo_cls.knowledge == Knowledge.GLOBAL
        self.radio = RadioModel(radio, seed, global_range=self.global_knowledge)
        self.host = AgentHost(algo_cls, params, seed, agent_ids, self.radio, run=run_id,
                              cell_km=cell_km, max_phases=max_phases, clock=clock,
                              cpu_scale=cpu_scale, hop_s=hop_s, standing=standing)
        self.cells = CellListener(self.transport, run_id, cell_km,
                                  lambda _k, d: self.host.receive(d),
                                  everything=self.global_knowledge)

    def run_epoch(self, epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome:
        host = self.host
        host.begin_epoch(epoch, on_air, views)
        self.cells.move(host.positions, float(on_air.radius.max(initial=0.0)))
        out = host.start()
        while host.pending and not host.capped:
            for key, data in batches(out):
                self.transport.publish(key, data)
            self.transport.flush()
            out = host.step()
        commits = dict(host.commits)
        wall = max((c.wall_s for c in commits.values()), default=0.0)
        return EpochOutcome(commits, host.counters, host.phase, wall,
                            host.counters.phase_timeouts, cpu_s=host.cpu_s)

    def close(self) -> None:
        self.cells.close()
        self.transport.close()
