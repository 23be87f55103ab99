"""The Zenoh transport's inbox (samples waiting for the loop) has a bound in frames and
in bytes (a sample's payload, its key and what its objects cost: the memory it holds): a
stalled loop under a flood loses what does not fit, counted, and then receives normally
again."""

from __future__ import annotations

import asyncio
import time

import pytest

from transport.zenoh_transport import SAMPLE_OVERHEAD, ZenohConfig, ZenohTransport

#: what one 30-byte sample on key inbox/a counts against the byte bound
SAMPLE = 30 + len("inbox/a") + SAMPLE_OVERHEAD


def _wait_queued(z: ZenohTransport, n: int, timeout: float = 10.0) -> None:
    """Wait (without letting the loop drain) until ``n`` samples reached the inbox,
    queued or refused."""
    deadline = time.monotonic() + timeout
    while len(z._inbox) + z._overflow < n:
        assert time.monotonic() < deadline, "samples did not arrive"
        time.sleep(0.005)


async def _settle(got: list[bytes], n: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while len(got) < n:
        assert time.monotonic() < deadline
        await asyncio.sleep(0.001)


@pytest.mark.parametrize(("frames", "nbytes", "size", "fit"),
                         [(10, 1 << 20, 30, 10), (1000, 3 * SAMPLE + SAMPLE // 2, 30, 3),
                          (1000, 3 * SAMPLE, 30, 3), (1000, 3 * SAMPLE - 1, 30, 2)])
async def test_a_full_inbox_drops_and_counts_and_then_recovers(
        frames: int, nbytes: int, size: int, fit: int) -> None:
    z = ZenohTransport(ZenohConfig(mode="peer"), asyncio.get_running_loop(),
                       max_inbox_frames=frames, max_inbox_bytes=nbytes)
    got: list[bytes] = []
    try:
        z.subscribe("inbox/**", lambda key, data: got.append(data))
        for i in range(50):  # the loop does not run in between: nothing is drained
            z.publish("inbox/a", bytes([i]) * size)
        _wait_queued(z, 50)
        await _settle(got, fit)
        await asyncio.sleep(0)
        assert [g[0] for g in got] == list(range(fit))  # the first ones, in order
        assert z.counters.dropped == 50 - fit and z.counters.received == fit
        got.clear()
        for i in range(fit):  # drained: room again
            z.publish("inbox/a", bytes([i]) * size)
        await _settle(got, fit)
        assert len(got) == fit and z.counters.dropped == 50 - fit
    finally:
        z.close()


def test_inbox_bounds_must_be_positive() -> None:
    loop = asyncio.new_event_loop()
    try:
        with pytest.raises(ValueError, match="inbox bounds must be >= 1"):
            ZenohTransport(ZenohConfig(mode="peer"), loop, max_inbox_frames=0)
    finally:
        loop.close()
