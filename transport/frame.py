"""The frame envelope: what every transport carries (msgpack).

``[version, epoch, phase, sender, clock, body]``: the transport and the radio layer
read the header; the body is the algorithm's message, opaque down here. ``clock`` is
the sender's causal decision clock at the send (seconds of virtual time since the
epoch start: the critical path of computation and radio hops that led to this frame).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import msgpack

FRAME_VERSION = 2


class FrameError(ValueError):
    """Bytes that are not a valid frame (garbled, foreign or of another version)."""


class Frame(NamedTuple):
    epoch: int
    phase: int
    sender: int
    body: Any
    clock: float = 0.0


def encode_frame(frame: Frame) -> bytes:
    return msgpack.packb([FRAME_VERSION, frame.epoch, frame.phase, frame.sender,
                          float(frame.clock), frame.body], use_bin_type=True)


def decode_frame(data: bytes) -> Frame:
    """Decode and check the header; raise :class:`FrameError` on anything else."""
    try:
        obj = msgpack.unpackb(data, raw=False, strict_map_key=True)
    except Exception as err:  # msgpack raises several unrelated types on garbage
        raise FrameError(f"undecodable frame ({type(err).__name__})") from None
    return frame_from_obj(obj)


def frame_from_obj(obj: Any) -> Frame:
    """Check an already unpacked frame (an element of a batch); raise :class:`FrameError`."""
    if not isinstance(obj, list) or len(obj) != 6:
        raise FrameError("frame is not a 6-element array")
    version, epoch, phase, sender, clock, body = obj
    if version != FRAME_VERSION:
        raise FrameError(f"frame version {version!r:.20} is not {FRAME_VERSION}")
    for name, v in (("epoch", epoch), ("phase", phase), ("sender", sender)):
        if type(v) is not int or v < 0:
            raise FrameError(f"frame {name} {v!r:.20} is not a non-negative integer")
    if type(clock) is not float or not 0.0 <= clock <= 1e9:
        raise FrameError(f"frame clock {clock!r:.20} is not a finite number of seconds >= 0")
    return Frame(epoch, phase, sender, body, clock)


def encode_batch(frames: list[bytes]) -> bytes:
    """Many encoded frames as one msgpack array, without re-encoding them.

    A msgpack array is its header followed by its elements, so the batch is the
    header for ``len(frames)`` plus the frames' bytes: a stock msgpack reader sees
    ``[[version, epoch, phase, sender, clock, body], ...]``.
    """
    n = len(frames)
    if n < 16:
        head = bytes((0x90 | n,))
    elif n < 1 << 16:
        head = b"\xdc" + n.to_bytes(2, "big")
    else:
        head = b"\xdd" + n.to_bytes(4, "big")
    return head + b"".join(frames)


def decode_batch(data: bytes) -> tuple[list[Frame], int]:
    """Decode a batch (or a single frame) in one pass: (valid frames, invalid count).

    Never raises: an undecodable payload counts as one invalid frame; inside a
    batch every element that is not a valid frame counts as one.
    """
    try:
        obj = msgpack.unpackb(data, raw=False, strict_map_key=True)
    except Exception:
        return [], 1
    if not isinstance(obj, list) or not obj:
        return [], 1
    if not isinstance(obj[0], list):  # a lone frame, e.g. from a stock publisher
        try:
            return [frame_from_obj(obj)], 0
        except FrameError:
            return [], 1
    out: list[Frame] = []
    bad = 0
    for item in obj:
        try:
            out.append(frame_from_obj(item))
        except FrameError:
            bad += 1
    return out, bad
