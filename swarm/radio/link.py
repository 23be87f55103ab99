"""The radio model as a layer over any transport, frame by frame (SPEC §6).

:class:`RadioLink` publishes frames as batches on the sender's cell key and,
for the receivers it listens for, decides each frame's fate with the
:class:`~swarm.radio.RadioModel` (range on true positions, partitions, failures,
keyed loss) and hands it over after its emulated latency + jitter. It is what
the transport conformance suite drives over every transport; the networked
runtime's hosts use the same model, batches and decoding, plus a per-phase wait.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.radio import RadioModel
from swarm.radio.cells import cell_of, cells_around, radio_key
from transport.base import Subscription, Transport
from transport.frame import Frame, decode_batch, encode_batch, encode_frame

FrameSink = Callable[[int, Frame], None]  # (receiver, frame), called on the event loop


@dataclass
class LinkCounters:
    frames_sent: int = 0
    frames_heard: int = 0  # valid frames that reached a subscribed cell
    frames_delivered: int = 0  # (frame, receiver) pairs handed over
    frames_dropped: int = 0  # in range, dropped by the radio model (loss, partition, failure)
    frames_invalid: int = 0  # undecodable or invalid frames (dropped, never raised)
    frames_stale: int = 0  # frames of another epoch


class RadioLink:
    """Send and receive frames through ``model`` over ``transport``."""

    def __init__(self, transport: Transport, model: RadioModel, run: str, cell_km: float,
                 loop: asyncio.AbstractEventLoop, sink: FrameSink) -> None:
        self.t, self.model, self.run, self.cell_km = transport, model, run, cell_km
        self.loop, self.sink = loop, sink
        self.counters = LinkCounters()
        self.receivers: NDArray[np.int64] = np.zeros(0, dtype=np.int64)
        self._subs: dict[tuple[int, int], Subscription] = {}
        self._pending = 0  # deliveries waiting for their emulated delay
        #: called after every batch is processed (tests wait on it instead of sleeping)
        self.on_batch: Callable[[], None] | None = None

    @property
    def in_flight(self) -> int:
        return self._pending

    def begin_epoch(self, epoch: int, ids: NDArray[np.int64], xy: NDArray[np.float64],
                    radius: NDArray[np.float64]) -> None:
        self.model.begin_epoch(epoch, ids, xy, radius)

    def listen(self, receivers: Sequence[int]) -> None:
        """Receive for these agents (on the air this epoch); subscribe the cells they hear."""
        self.receivers = np.array(sorted(receivers), dtype=np.int64)
        rows = self.model.rows(self.receivers)
        xy = self.model.xy[rows[rows >= 0]]
        reach = float(self.model.radius.max()) if len(self.model.radius) else self.cell_km
        want = cells_around(xy, max(reach, self.cell_km), self.cell_km)
        for c in [c for c in self._subs if c not in want]:
            self._subs.pop(c).close()
        for c in sorted(want - set(self._subs)):
            self._subs[c] = self.t.subscribe(radio_key(self.run, c), self._on_batch)

    def send(self, frames: Sequence[Frame]) -> None:
        """Publish frames, one batch per sender cell (true positions from the model)."""
        by_key: dict[str, list[bytes]] = {}
        rows = self.model.rows(np.array([f.sender for f in frames], dtype=np.int64))
        for f, r in zip(frames, rows.tolist(), strict=True):
            if r < 0:
                raise ValueError(f"sender {f.sender} is not on the air in epoch {self.model.epoch}")
            x, y = self.model.xy[r]
            by_key.setdefault(radio_key(self.run, cell_of(x, y, self.cell_km)), []).append(
                encode_frame(f))
        for key, data in sorted(by_key.items()):
            self.t.publish(key, encode_batch(data))
            self.counters.frames_sent += len(data)

    def _on_batch(self, _key: str, data: bytes) -> None:
        frames, bad = decode_batch(data)
        c = self.counters
        c.frames_invalid += bad
        by_phase: dict[int, list[Frame]] = {}
        for f in frames:
            if f.epoch != self.model.epoch:
                c.frames_stale += 1
                continue
            by_phase.setdefault(f.phase, []).append(f)
        for phase, fs in sorted(by_phase.items()):
            c.frames_heard += len(fs)
            if not len(self.receivers):
                continue
            senders = np.array([f.sender for f in fs], dtype=np.int64)
            ok, dropped = self.model.deliveries(senders, self.receivers, phase)
            c.frames_dropped += int(dropped.sum())
            delays = self.model.delays_s(senders, self.receivers, phase)
            for si, ri in zip(*np.nonzero(ok), strict=True):
                r, f, d = int(self.receivers[ri]), fs[si], float(delays[si, ri])
                if d > 0:
                    self._pending += 1
                    self.loop.call_later(d, self._deliver, r, f)
                else:
                    c.frames_delivered += 1
                    self.sink(r, f)
        if self.on_batch is not None:
            self.on_batch()

    def _deliver(self, receiver: int, frame: Frame) -> None:
        self._pending -= 1
        self.counters.frames_delivered += 1
        self.sink(receiver, frame)

    def close(self) -> None:
        for s in self._subs.values():
            s.close()
        self._subs.clear()
