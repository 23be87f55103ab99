"""The causal decision clock: each agent's clock becomes max(own, latest consumed frame's
send clock + link delay) + its own CPU time per call; the epoch's critical path is the
latest commit. Hand-computed on a three-agent chain with a fake CPU meter."""

from __future__ import annotations

import pytest

from swarm.agent.algorithm import Params
from swarm.radio import Partition, RadioConfig
from swarm.runtime.host import AgentHost
from swarm.runtime.spec import HostSpec
from swarm.testing.fakes import Echo
from tests.helpers import begun_host
from transport.frame import decode_batch, encode_batch

MS = 1e-3
CHAIN = [(0.0, 0.0), (5.0, 0.0), (10.0, 0.0)]  # radius 6: 0 - 1 - 2, 0 and 2 apart
COST = {0: 1 * MS, 1: 2 * MS, 2: 3 * MS}  # CPU per call of agents 0, 1, 2
LAT, HOP = 10 * MS, 0.5 * MS


class FakeMeter:
    """CPU time that advances only inside a call, by the called agent's known cost. The
    host reads it once before a phase's calls and once after each (every agent is called
    every phase, in agent-id order): of every four reads, the k-th after the first follows
    agent k - 1's call."""

    def __init__(self) -> None:
        self.t, self.reads = 0.0, 0

    def __call__(self) -> float:
        k = self.reads % 4
        self.reads += 1
        if k:  # the read after agent k - 1's call
            self.t += COST[k - 1]
        return self.t


class Wall:
    """The emulator's clock, moved on by the test: every frame is long due at each step."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        self.now += 1.0
        return self.now


def _chain(radio: RadioConfig, timeout_s: float = 0.0) -> AgentHost:
    spec = HostSpec(Echo, Params(), 0, cpu_scale=1.0, hop_s=HOP,
                    phase_timeout_s=timeout_s or 2.0)
    return begun_host(spec, [0, 1, 2], CHAIN, radio, radio_seed=1, radius=6.0,
                      cpu_meter=FakeMeter(), clock=Wall())


def _run(host: AgentHost, withhold: tuple[int, int] | None = None) -> dict[int, float]:
    """Loop the host's frames back phase by phase; ``withhold`` = (phase, sender): that
    frame never arrives and the phase ends by the timeout."""
    out = host.start()
    phase = 0
    while host.pending:
        for frames in out.values():
            keep = [f for f in frames
                    if withhold is None or decode_batch(encode_batch([f]))[0][0].sender
                    != withhold[1] or phase != withhold[0]]
            host.receive(encode_batch(keep))
        out = host.step(timed_out=withhold is not None and phase == withhold[0])
        phase += 1
    return {a: c.critical_s for a, c in host.commits.items()}


def test_the_critical_path_of_a_three_agent_chain_is_the_hand_computed_one() -> None:
    got = _run(_chain(RadioConfig(latency_ms=LAT / MS)))
    # phase 0: 1, 2, 3 ms. Each later phase: max(own, neighbours' clocks + 10.5) + cost:
    # p1 13.5 15.5 15.5, p2 27 28 29, p3 39.5 41.5 41.5 (ms)
    assert got == pytest.approx({0: 39.5 * MS, 1: 41.5 * MS, 2: 41.5 * MS}, abs=1e-12)


def test_a_dropped_frame_carries_nothing() -> None:
    cut = RadioConfig(latency_ms=LAT / MS,
                      partitions=(Partition(from_epoch=0, to_epoch=1, agents=(2,)),))
    got = _run(_chain(cut))
    # 2 hears nobody (3, 6, 9, 12 ms); 0 and 1 only each other: 13.5 13.5, 25 26, 37.5 37.5
    assert got == pytest.approx({0: 37.5 * MS, 1: 37.5 * MS, 2: 12 * MS}, abs=1e-12)


def test_a_phase_timeout_counts_its_timeout_in_the_chain() -> None:
    got = _run(_chain(RadioConfig(latency_ms=LAT / MS), timeout_s=50 * MS), withhold=(0, 2))
    # 1 waits 50 ms for 2's beacon: 2 + 50 -> 52 + 2 = 54; it then listens to 0 only.
    # p1 13.5 54 15.5, p2 65.5 56 67.5, p3 67.5 78 70.5 (ms)
    assert got == pytest.approx({0: 67.5 * MS, 1: 78 * MS, 2: 70.5 * MS}, abs=1e-12)


def test_with_cpu_scale_zero_the_clock_is_the_messaging_chain_alone() -> None:
    host = begun_host(HostSpec(Echo, Params(), 0, cpu_scale=0.0, hop_s=0.0), [0, 1, 2], CHAIN,
                      RadioConfig(latency_ms=2), radio_seed=1, radius=6.0)
    got = _run(host)
    assert got == {0: pytest.approx(6 * MS), 1: pytest.approx(6 * MS), 2: pytest.approx(6 * MS)}
    assert host.cpu_s > 0  # the CPU was measured, only not counted
