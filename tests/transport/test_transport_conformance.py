"""One conformance suite, run against every transport: the real agent host over it (the
host factory, its cell listener and its radio plan, as every run uses them) must give the
same answers whether frames cross memory or a Zenoh session; and the public transport kit
(:mod:`transport.conformance`) passes on both transports."""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import numpy as np
import pytest

from swarm.agent.algorithm import Algorithm, Params, Received, Step
from swarm.agent.views import EpochView, Kind
from swarm.radio import Partition, RadioConfig, RadioFailure
from swarm.radio.cells import radio_key
from swarm.runtime.base import OnAir
from swarm.runtime.host import AgentHost, batches, make_host
from swarm.runtime.spec import HostSpec
from swarm.testing import VirtualClockLoop, me, view
from transport.base import Transport
from transport.conformance import check_transport
from transport.frame import Frame, encode_batch, encode_frame
from transport.memory import MemoryTransport
from transport.zenoh_transport import ZenohConfig, ZenohTransport

CELL = 8.0
RUN = "conf"


class Ping(NamedTuple):
    phase: int


class Talker(Algorithm):
    """Says its phase in every phase, hears whoever is in range, never commits; records
    the senders it heard in each phase."""

    name: ClassVar[str] = "talker-test"
    messages: ClassVar[tuple[type, ...]] = (Ping,)

    def on_epoch_start(self, view: EpochView) -> Step:
        self.heard: list[list[int]] = []
        return Step(send=Ping(0))

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        self.heard.append([r.sender for r in inbox])
        return Step(send=Ping(len(self.heard)))


@dataclass
class Pair:
    """A sending host and a receiving host over one transport, as two hosts of a run."""

    transport: Transport
    pump: Callable[[], None]  # lets the memory transport deliver what was published
    hosts: list[AgentHost] = field(default_factory=list)
    arrived: asyncio.Event = field(default_factory=asyncio.Event)
    sent_at: dict[int, float] = field(default_factory=dict)

    def make(self, cfg: RadioConfig, xy: Sequence[tuple[float, float]], receivers: list[int],
             clock: Callable[[], float] = time.perf_counter) -> tuple[AgentHost, AgentHost]:
        ids = list(range(len(xy)))
        spec = HostSpec(Talker, Params(), 7, radio=cfg, cell_km=CELL, time_scale=1.0)
        out: list[AgentHost] = []
        for agents in ([a for a in ids if a not in receivers], receivers):
            def heard(_key: str, data: bytes, i: int = len(out)) -> None:
                self.hosts[i].receive(data)
                self.arrived.set()
            host, cells = make_host(spec, agents, self.transport, run=RUN, clock=clock,
                                    on_batch=heard)
            assert cells is not None
            out.append(host)
            self.hosts.append(host)
            self._cells.append(cells)
        return out[0], out[1]

    def __post_init__(self) -> None:
        self._cells: list[object] = []

    def begin(self, epoch: int, xy: Sequence[tuple[float, float]]) -> None:
        ids = np.arange(len(xy), dtype=np.int64)
        on_air = OnAir(ids, np.array(xy, dtype=float), np.full(len(xy), 8.0))
        views = [view(me(int(a), Kind.WORKER, x, y), [], []) for a, (x, y) in zip(ids, xy,
                                                                                 strict=True)]
        for host, cells in zip(self.hosts, self._cells, strict=True):
            host.begin_epoch(epoch, on_air, views)
            cells.move(host.positions, 8.0)  # type: ignore[attr-defined]

    def publish(self, out: dict[str, list[bytes]], now: Callable[[], float]) -> None:
        for key, data in batches(out):
            self.transport.publish(key, data)
        self.sent_at[len(self.sent_at)] = now()

    async def ready(self, host: AgentHost, timeout: float = 20.0) -> float:
        """Wait until every frame ``host`` will deliver is in; its ready time."""
        deadline = time.perf_counter() + timeout
        self.pump()
        while (due := host.ready_at()) is None:
            self.arrived.clear()
            await asyncio.wait_for(self.arrived.wait(), max(deadline - time.perf_counter(), 0))
            self.pump()
        return due

    def close(self) -> None:
        for c in self._cells:
            c.close()  # type: ignore[attr-defined]


@pytest.fixture(params=["memory", "zenoh"])
async def pair(request: pytest.FixtureRequest) -> AsyncIterator[Pair]:
    if request.param == "memory":
        mem = MemoryTransport()
        p = Pair(mem, mem.flush)
        yield p
        p.close()
        mem.close()
    else:
        z = ZenohTransport(ZenohConfig(mode="peer"), asyncio.get_running_loop())
        p = Pair(z, lambda: None)
        yield p
        p.close()
        z.close()


async def _phases(pair: Pair, sender: AgentHost, receiver: AgentHost, n: int) -> None:
    """``n`` phases: both hosts publish, the receiver waits for its frames and steps."""
    out_s, out_r = sender.start(), receiver.start()
    for _ in range(n):
        pair.publish(out_s, time.perf_counter)
        pair.publish(out_r, time.perf_counter)
        await pair.ready(receiver)
        out_r = receiver.step()
        out_s = sender.step()  # the sender's agents hear nobody they wait for


async def test_delivers_within_range_only(pair: Pair) -> None:
    # receiver 0 at (12, 12); 1 at 1 km, 2 at 7.9 km (in), 3 at 8.1 km, 4 far away (out)
    xy = [(12.0, 12.0), (13.0, 12.0), (12.0, 19.9), (20.1, 12.0), (40.0, 40.0)]
    sender, receiver = pair.make(RadioConfig(), xy, receivers=[0])
    pair.begin(0, xy)
    await _phases(pair, sender, receiver, 1)
    assert receiver.logic[0].heard == [[1, 2]]  # type: ignore[attr-defined]
    c = receiver.counters
    assert (c.frames_delivered, c.frames_dropped) == (2, 0)
    # 3 is in a cell the receiver listens to but out of range: never buffered (counted as
    # rejected when it comes, as 0's own frame coming back to a host where nobody hears it)
    assert c.frames_rejected <= 2


async def test_loss_rate_matches_the_setting(pair: Pair) -> None:
    rng = np.random.default_rng(3)
    xy = [(12.0, 12.0)] + [tuple(12.0 + rng.uniform(-4, 4, 2)) for _ in range(100)]
    sender, receiver = pair.make(RadioConfig(loss=0.2), xy, receivers=[0])  # type: ignore[arg-type]
    pair.begin(0, xy)  # type: ignore[arg-type]
    await _phases(pair, sender, receiver, 100)  # 100 senders x 100 phases = 10^4 frames
    got = sum(len(h) for h in receiver.logic[0].heard)  # type: ignore[attr-defined]
    assert abs(1 - got / 10_000 - 0.2) <= 0.01
    assert receiver.counters.frames_dropped == 10_000 - got


async def test_no_phase_is_ready_before_its_frames_emulated_latency(pair: Pair) -> None:
    # a lower bound only: how late a loaded machine wakes its event loop is not the radio's
    # doing (the exact delays are pinned in virtual time below)
    latency = 0.005
    xy = [(12.0, 12.0), (13.0, 12.0)]
    sender, receiver = pair.make(RadioConfig(latency_ms=latency * 1e3), xy, receivers=[0])
    pair.begin(0, xy)
    out_s, out_r = sender.start(), receiver.start()
    for _ in range(20):
        t0 = time.perf_counter()
        pair.publish(out_s, time.perf_counter)
        pair.publish(out_r, time.perf_counter)
        due = await pair.ready(receiver)
        assert due - t0 >= latency - 1e-4
        out_r, out_s = receiver.step(), sender.step()
    assert receiver.logic[0].heard == [[1]] * 20  # type: ignore[attr-defined]


def test_latency_and_jitter_are_exact_in_virtual_time() -> None:
    loop = VirtualClockLoop()
    bus = MemoryTransport(loop=loop)
    pair = Pair(bus, lambda: None)
    xy = [(12.0, 12.0), (13.0, 12.0), (12.0, 13.0)]
    sender, receiver = pair.make(RadioConfig(latency_ms=20.0, jitter_ms=4.0), xy,
                                 receivers=[0, 2], clock=loop.time)
    pair.begin(0, xy)
    dues: list[float] = []

    async def main() -> None:
        out_s, out_r = sender.start(), receiver.start()
        for _ in range(50):
            t0 = loop.time()
            pair.publish(out_s, loop.time)
            pair.publish(out_r, loop.time)
            due = await pair.ready(receiver)
            dues.append(due - t0)
            await asyncio.sleep(max(due - loop.time(), 0.0) + 0.003)
            out_r, out_s = receiver.step(), sender.step()

    loop.run_until_complete(main())
    loop.close()
    radio = receiver.radio
    for phase, d in enumerate(dues):  # the latest planned delay of the phase, exactly
        want = max(float(radio.hear(np.array([s]), np.array([r]), phase).delay_s[0])
                   for s in (0, 1, 2) for r in (0, 2) if s != r)
        assert d == pytest.approx(want, abs=1e-12)
    assert min(dues) >= 0.020 and max(dues) <= 0.024 and len(set(dues)) > 40


async def test_partition_and_radio_failure_are_respected(pair: Pair) -> None:
    cfg = RadioConfig(partitions=(Partition(from_epoch=0, to_epoch=1, agents=(1, 2)),),
                      failures=(RadioFailure(agent=3, from_epoch=0, to_epoch=1),))
    xy = [(12.0, 12.0), (13, 12), (12, 13), (11, 12), (12, 11)]
    sender, receiver = pair.make(cfg, xy, receivers=[0, 1])  # type: ignore[arg-type]
    pair.begin(0, xy)  # type: ignore[arg-type]
    await _phases(pair, sender, receiver, 1)
    # 0 hears only 4 (1, 2 are cut off, 3's radio is down); 1 hears only 2
    assert receiver.logic[0].heard == [[4]]  # type: ignore[attr-defined]
    assert receiver.logic[1].heard == [[2]]  # type: ignore[attr-defined]
    pair.begin(1, xy)  # type: ignore[arg-type]  # the partition and the failure end
    await _phases(pair, sender, receiver, 1)
    assert receiver.logic[0].heard == [[1, 2, 3, 4]]  # type: ignore[attr-defined]
    assert receiver.logic[1].heard == [[0, 2, 3, 4]]  # type: ignore[attr-defined]


async def test_undecodable_frames_are_counted_and_dropped(pair: Pair) -> None:
    xy = [(12.0, 12.0), (13.0, 12.0)]
    sender, receiver = pair.make(RadioConfig(), xy, receivers=[0])
    pair.begin(0, xy)
    key = radio_key(RUN, (1, 1))
    t = pair.transport
    t.publish(key, b"\xc1\xff not msgpack")  # garbage
    t.publish(key, encode_batch([encode_frame(Frame(0, 1, 1, ["Ping", 1])),
                                 b"\x93\x01\x02\x03"]))  # a frame of phase 1 and garbage
    t.publish(key, encode_frame(Frame(0, 0, 1, ["Nope", 1])))  # lone frame, foreign body
    out_r = receiver.start()
    pair.publish(out_r, time.perf_counter)
    await pair.ready(receiver)
    assert receiver.counters.frames_invalid == 2 and receiver.counters.frames_early == 1
    receiver.step()
    assert receiver.logic[0].heard == [[]]  # type: ignore[attr-defined]
    assert receiver.counters.frames_invalid == 3  # the body did not validate: dropped
    del sender


async def test_the_public_transport_kit_passes_on_memory_and_zenoh() -> None:
    loop = asyncio.get_running_loop()
    await check_transport(lambda: MemoryTransport(loop=loop))
    await check_transport(lambda: MemoryTransport(), pump=lambda t: t.flush())  # type: ignore[attr-defined]
    await check_transport(lambda: ZenohTransport(ZenohConfig(mode="peer"), loop))
