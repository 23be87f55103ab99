"""One conformance suite, run against every transport: the radio layer over it (the same
sparse rule the host loop uses) must give the same answers whether frames cross memory or
a Zenoh session."""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field

import numpy as np
import pytest

from swarm.radio import Partition, RadioConfig, RadioFailure, RadioModel
from swarm.radio.cells import radio_key
from swarm.radio.link import RadioLink
from swarm.testing import VirtualClockLoop
from transport.base import Transport
from transport.frame import Frame, encode_batch, encode_frame
from transport.memory import MemoryTransport
from transport.zenoh_transport import ZenohConfig, ZenohTransport

CELL = 8.0


@dataclass
class Harness:
    transport: Transport
    pump: Callable[[], None]  # lets the memory transport deliver what was published
    got: list[tuple[int, Frame, float]] = field(default_factory=list)
    link: RadioLink | None = None
    arrived: asyncio.Event = field(default_factory=asyncio.Event)

    def make_link(self, cfg: RadioConfig, ids: list[int], xy: list[tuple[float, float]],
                  receivers: list[int], epoch: int = 0) -> RadioLink:
        loop = asyncio.get_running_loop()

        def sink(r: int, f: Frame) -> None:
            self.got.append((r, f, time.perf_counter()))
            self.arrived.set()

        link = RadioLink(self.transport, RadioModel(cfg, seed=7), "conf", CELL, loop, sink)
        link.begin_epoch(epoch, np.array(ids, dtype=np.int64), np.array(xy, dtype=float),
                         np.full(len(ids), 8.0))
        link.listen(receivers)
        self.link = link
        return link

    async def settle(self, heard: int, invalid: int = 0, timeout: float = 10.0,
                     in_flight_ok: bool = False) -> None:
        """Wait until ``heard`` valid frames reached the link and (unless ``in_flight_ok``)
        none is still waiting out its emulated delay."""
        link = self.link
        assert link is not None
        link.on_batch = self.arrived.set
        c = link.counters
        deadline = time.perf_counter() + timeout
        self.pump()
        while c.frames_heard < heard or c.frames_invalid < invalid or (
                link.in_flight and not in_flight_ok):
            self.arrived.clear()
            await asyncio.wait_for(self.arrived.wait(), max(deadline - time.perf_counter(), 0))
            self.pump()


@pytest.fixture(params=["memory", "zenoh"])
async def harness(request: pytest.FixtureRequest) -> AsyncIterator[Harness]:
    if request.param == "memory":
        mem = MemoryTransport()
        yield Harness(mem, mem.flush)
        mem.close()
    else:
        z = ZenohTransport(ZenohConfig(mode="peer"), asyncio.get_running_loop())
        yield Harness(z, lambda: None)
        z.close()


def frames(senders: list[int], phase: int = 0, epoch: int = 0) -> list[Frame]:
    return [Frame(epoch, phase, s, ["Stability", True]) for s in senders]


async def test_delivers_within_range_only(harness: Harness) -> None:
    # receiver 0 at (12, 12); 1 at 1 km, 2 at 7.9 km (in), 3 at 8.1 km, 4 far away (out)
    ids = [0, 1, 2, 3, 4]
    xy = [(12.0, 12.0), (13.0, 12.0), (12.0, 19.9), (20.1, 12.0), (40.0, 40.0)]
    link = harness.make_link(RadioConfig(), ids, xy, receivers=[0])
    link.send(frames([1, 2, 3, 4]))
    await harness.settle(heard=3)  # 4 is in no cell the receiver listens to
    assert sorted(f.sender for _, f, _ in harness.got) == [1, 2]
    assert link.counters.frames_dropped == 0


async def test_loss_rate_matches_the_setting(harness: Harness) -> None:
    ids = list(range(101))
    rng = np.random.default_rng(3)
    xy = [(12.0, 12.0)] + [tuple(12.0 + rng.uniform(-4, 4, 2)) for _ in range(100)]
    link = harness.make_link(RadioConfig(loss=0.2), ids, xy, receivers=[0])
    for phase in range(100):  # 100 senders x 100 phases = 10^4 frames
        link.send(frames(ids[1:], phase))
    await harness.settle(heard=10_000, timeout=60)
    rate = 1 - len(harness.got) / 10_000
    assert abs(rate - 0.2) <= 0.01, rate
    assert link.counters.frames_dropped == 10_000 - len(harness.got)


async def test_no_frame_arrives_before_its_emulated_latency(harness: Harness) -> None:
    # a lower bound only: how late a loaded machine wakes its event loop is not the radio's
    # doing (the exact delays are pinned in virtual time below)
    latency = 0.005
    link = harness.make_link(RadioConfig(latency_ms=latency * 1e3), [0, 1],
                             [(12.0, 12.0), (13.0, 12.0)], receivers=[0])
    sent_at: dict[int, float] = {}
    for phase in range(20):
        sent_at[phase] = time.perf_counter()
        link.send(frames([1], phase))
        await harness.settle(heard=phase + 1, in_flight_ok=True)
    await harness.settle(heard=20)
    assert len(harness.got) == 20
    assert min(t - sent_at[f.phase] for _, f, t in harness.got) >= latency - 1e-4


def test_latency_and_jitter_are_exact_in_virtual_time() -> None:
    loop = VirtualClockLoop()
    bus = MemoryTransport(loop=loop)
    got: list[tuple[int, Frame, float]] = []
    cfg = RadioConfig(latency_ms=20.0, jitter_ms=4.0)
    model = RadioModel(cfg, seed=7)
    link = RadioLink(bus, model, "conf", CELL, loop,
                     lambda r, f: got.append((r, f, loop.time())))
    ids = np.array([0, 1, 2], dtype=np.int64)
    link.begin_epoch(0, ids, np.array([(12.0, 12.0), (13.0, 12.0), (12.0, 13.0)]), np.full(3, 8.0))
    link.listen([0, 2])
    sent: dict[int, float] = {}

    async def main() -> None:
        for phase in range(50):
            sent[phase] = loop.time()
            link.send(frames([1], phase))
            await asyncio.sleep(0.003)
        await asyncio.sleep(1.0)

    loop.run_until_complete(main())
    loop.close()
    assert len(got) == 100
    want = {(r, ph): float(model.hear(np.array([1]), np.array([r]), ph).delay_s[0])
            for r in (0, 2) for ph in range(50)}
    for r, f, t in got:
        assert t - sent[f.phase] == pytest.approx(want[(r, f.phase)], abs=1e-12)
    delays = list(want.values())
    assert min(delays) >= 0.020 and max(delays) <= 0.024 and len(set(delays)) > 50


async def test_partition_and_radio_failure_are_respected(harness: Harness) -> None:
    cfg = RadioConfig(partitions=(Partition(from_epoch=0, to_epoch=1, agents=(1, 2)),),
                      failures=(RadioFailure(agent=3, from_epoch=0, to_epoch=1),))
    ids, xy = [0, 1, 2, 3, 4], [(12.0, 12.0), (13, 12), (12, 13), (11, 12), (12, 11)]
    link = harness.make_link(cfg, ids, xy, receivers=[0, 1])
    link.send(frames([1, 2, 3, 4]))
    await harness.settle(heard=4)
    pairs = sorted((r, f.sender) for r, f, _ in harness.got)
    # 0 hears only 4 (1, 2 are cut off, 3's radio is down); 1 hears only 2
    assert pairs == [(0, 4), (1, 2)]
    # the partition and the failure end at epoch 1
    harness.got.clear()
    link.begin_epoch(1, np.array(ids), np.array(xy, dtype=float), np.full(5, 8.0))
    link.send(frames([1, 2, 3, 4], epoch=1))
    await harness.settle(heard=8)
    assert sorted((r, f.sender) for r, f, _ in harness.got) == [
        (0, 1), (0, 2), (0, 3), (0, 4), (1, 2), (1, 3), (1, 4)]


async def test_undecodable_frames_are_counted_and_dropped(harness: Harness) -> None:
    link = harness.make_link(RadioConfig(), [0, 1], [(12.0, 12.0), (13.0, 12.0)], receivers=[0])
    key = radio_key("conf", (1, 1))
    harness.transport.publish(key, b"\xc1\xff not msgpack")  # garbage
    harness.transport.publish(key, encode_batch([encode_frame(frames([1])[0]), b"\x93\x01\x02\x03"]))
    harness.transport.publish(key, encode_frame(Frame(0, 1, 1, ["Stability", False])))  # lone frame
    await harness.settle(heard=2, invalid=2)
    assert link.counters.frames_invalid == 2
    assert sorted(f.phase for _, f, _ in harness.got) == [0, 1]
