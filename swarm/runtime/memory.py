"""The in-memory runtime: every agent in one host over the in-memory transport, phase by
phase as barriers (lockstep): deterministic and fast."""

from __future__ import annotations

import time
from collections.abc import Sequence

from swarm.agent.algorithm import Algorithm, Knowledge, Params
from swarm.agent.views import EpochView
from swarm.radio import RadioConfig, RadioModel
from swarm.radio.cells import cell_of, radio_key
from swarm.runtime.base import EpochOutcome, OnAir, Runtime
from swarm.runtime.host import AgentHost, Outgoing
from transport.memory import MemoryTransport


class MemoryRuntime(Runtime):
    """All agents in one host; phases as barriers over the in-memory transport."""

    def __init__(self, algo_cls: type[Algorithm], params: Params, seed: int,
                 agent_ids: Sequence[int], radio: RadioConfig, *, cell_km: float,
                 run_id: str = "local", max_phases: int = 1000) -> None:
        if max_phases < 1:
            raise ValueError(f"max_phases must be >= 1, got {max_phases}")
        self.transport = MemoryTransport()
        self.global_knowledge = algo_cls.knowledge == Knowledge.GLOBAL
        self.radio = RadioModel(radio, seed, global_range=self.global_knowledge)
        self.host = AgentHost(algo_cls, params, seed, agent_ids, self.radio)
        self.run_id, self.cell_km, self.max_phases = run_id, cell_km, max_phases
        self._heard: list[bytes] = []
        self._sub = self.transport.subscribe(f"swarm/{run_id}/radio/**",
                                             lambda _k, d: self._heard.append(d))

    def run_epoch(self, epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome:
        self.radio.begin_epoch(epoch, on_air.ids, on_air.xy, on_air.radius)
        keys = {v.me.id: radio_key(self.run_id, cell_of(v.me.x, v.me.y, self.cell_km))
                for v in views}
        host = self.host
        t0 = time.perf_counter()
        out = host.start_epoch(epoch, views, t0)
        phases = 0
        while host.pending and phases < self.max_phases:
            self._publish(out, keys)
            self.transport.flush()
            msgs = host.decode(self._heard)
            self._heard.clear()
            out = host.step(msgs)
            phases += 1
        timeouts = host.force_commit_pending()
        wall = max((c.wall_s for c in host.log.commits.values()), default=0.0)
        return EpochOutcome(dict(host.log.commits), host.log.counters, phases, wall, timeouts)

    def _publish(self, out: list[Outgoing], keys: dict[int, str]) -> None:
        for o in out:
            self.transport.publish(keys[o.sender], o.data)

    def close(self) -> None:
        self._sub.close()
        self.transport.close()
