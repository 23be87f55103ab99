"""The radio model as a layer over any transport, frame by frame.

:class:`RadioLink` publishes frames as batches on the sender's cell key and, for the
receivers it listens for, decides each frame's fate with :meth:`RadioModel.hear` (the
same sparse rule the host loop uses: range on true positions, partitions, failures,
keyed loss) and hands it over after its emulated latency + jitter. It is what the
transport conformance suite drives over every transport.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.radio.cells import CellListener, cell_of, radio_key
from swarm.radio.model import RadioModel
from transport.base import Transport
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
        self._cells = CellListener(transport, run, cell_km, self._on_batch)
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
        reach = float(self.model.radius.max()) if len(self.model.radius) else self.cell_km
        self._cells.move(self.model.xy[rows[rows >= 0]], reach)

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
        by_phase: dict[int, dict[int, Frame]] = {}
        for f in frames:
            if f.epoch != self.model.epoch:
                c.frames_stale += 1
                continue
            by_phase.setdefault(f.phase, {})[f.sender] = f
        for phase, fs in sorted(by_phase.items()):
            c.frames_heard += len(fs)
            if not len(self.receivers):
                continue
            heard = self.model.hear(np.fromiter(fs, dtype=np.int64, count=len(fs)),
                                    self.receivers, phase)
            c.frames_dropped += int(heard.lost.sum())
            ok = ~heard.lost
            for s, r, d in zip(heard.sender[ok].tolist(), heard.receiver[ok].tolist(),
                               heard.delay_s[ok].tolist(), strict=True):
                if d > 0:
                    self._pending += 1
                    self.loop.call_later(d, self._deliver, r, fs[s])
                else:
                    c.frames_delivered += 1
                    self.sink(r, fs[s])
        if self.on_batch is not None:
            self.on_batch()

    def _deliver(self, receiver: int, frame: Frame) -> None:
        self._pending -= 1
        self.counters.frames_delivered += 1
        self.sink(receiver, frame)

    def close(self) -> None:
        self._cells.close()
