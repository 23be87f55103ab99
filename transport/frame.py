"""The frame envelope: what every transport carries (msgpack).

``[version, epoch, phase, sender, clock, body]``: the transport and the radio layer
read the header; the body is the algorithm's message, opaque down here. ``clock`` is
the sender's causal decision clock at the send (seconds of virtual time since the
epoch start: the critical path of computation and radio hops that led to this frame).
Where the clock's messaging part (the emulated link delays alone, without computation
or the per-hop cost) differs from it, ``clock`` is the pair ``[clock, message_clock]``:
:data:`MESSAGE_CLOCK_BYTES` more bytes, which the emulator's byte counts leave out (they
are its own bookkeeping, like the clock, but their presence depends on the settings).

A *standing* frame has a seventh element, ``standing``: a list of the bodies of the
phases after this one (``[]``: this body stands for every later phase of the epoch;
``[b1]``: this body and ``b1`` alternate, ``b1`` in the next phase). The sender's
messages repeat that cycle until the epoch ends, and the frame crosses the transport
once; a body of a standing cycle may be ``nil`` (the sender is silent in those phases).

Decoding raises only :class:`FrameError` (:func:`decode_frame`, :func:`frame_from_obj`)
or nothing at all (:func:`decode_batch` counts what it drops). Header numbers are ints
in ``[0, MAX_HEADER_INT]``, so every id and counter fits the int64 arrays downstream.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import msgpack

FRAME_VERSION = 2
#: epoch, phase and sender are at most this (the emulator's id bound, 2**31 - 1)
MAX_HEADER_INT = 2**31 - 1
#: the largest clock a frame may carry (seconds; far beyond any epoch)
MAX_CLOCK_S = 1e9
#: the longest cycle a standing frame may declare (its own body and the ones after it)
MAX_STANDING_PERIOD = 2
#: what a message clock adds to an encoded frame: a 2-array (1 byte) of two float64
#: (9 bytes each) in place of one float64
MESSAGE_CLOCK_BYTES = 10


class FrameError(ValueError):
    """Bytes that are not a valid frame (garbled, foreign or of another version)."""


class Frame(NamedTuple):
    epoch: int
    phase: int
    sender: int
    body: Any
    clock: float = 0.0
    #: ``None``: an ordinary frame; else the bodies of the later phases of a standing cycle
    standing: tuple[Any, ...] | None = None
    #: the messaging part of ``clock`` (``None``: the same as ``clock``)
    message_clock: float | None = None

    @property
    def mclock(self) -> float:
        """The sender's messaging clock at the send."""
        return self.clock if self.message_clock is None else self.message_clock


def encode_frame(frame: Frame) -> bytes:
    """Pack a frame; raise :class:`FrameError` if its body is not msgpack data (an
    object msgpack cannot pack, an int beyond 64 bits)."""
    clock: float | list[float] = float(frame.clock)
    if frame.message_clock is not None and frame.message_clock != frame.clock:
        clock = [float(frame.clock), float(frame.message_clock)]
    head = [FRAME_VERSION, frame.epoch, frame.phase, frame.sender, clock, frame.body]
    if frame.standing is not None:
        head.append(list(frame.standing))
    try:
        return msgpack.packb(head, use_bin_type=True)
    except (TypeError, ValueError, OverflowError) as err:
        raise FrameError(f"frame body cannot be packed: {err}") from None


def decode_frame(data: bytes) -> Frame:
    """Decode and check the header; raise :class:`FrameError` on anything else."""
    try:
        obj = msgpack.unpackb(data, raw=False, strict_map_key=True)
    except Exception as err:  # msgpack raises several unrelated types on garbage
        raise FrameError(f"undecodable frame ({type(err).__name__})") from None
    return frame_from_obj(obj)


def frame_from_obj(obj: Any) -> Frame:
    """Check an already unpacked frame (an element of a batch); raise :class:`FrameError`."""
    if not isinstance(obj, list) or len(obj) not in (6, 7):
        raise FrameError("frame is not a 6-element (or, standing, 7-element) array")
    version, epoch, phase, sender, clock, body = obj[:6]
    if not (type(version) is int and version == FRAME_VERSION and type(epoch) is int
            and type(phase) is int and type(sender) is int
            and 0 <= epoch <= MAX_HEADER_INT and 0 <= phase <= MAX_HEADER_INT
            and 0 <= sender <= MAX_HEADER_INT):  # (every frame heard: one test, then why)
        if type(version) is not int or version != FRAME_VERSION:
            raise FrameError(f"frame version {_short(version)} is not {FRAME_VERSION}")
        for name, v in (("epoch", epoch), ("phase", phase), ("sender", sender)):
            if type(v) is not int or not 0 <= v <= MAX_HEADER_INT:
                raise FrameError(f"frame {name} {_short(v)} is not an integer in "
                                 f"[0, {MAX_HEADER_INT}]")
    mclock = None
    if type(clock) is list and len(clock) == 2:
        clock, mclock = clock
        if type(mclock) is not float or not 0.0 <= mclock <= MAX_CLOCK_S:
            raise FrameError(f"frame message clock {_short(mclock)} is not a number of "
                             f"seconds in [0, {MAX_CLOCK_S:g}]")
    if type(clock) is not float or not 0.0 <= clock <= MAX_CLOCK_S:
        raise FrameError(f"frame clock {_short(clock)} is not a number of seconds in "
                         f"[0, {MAX_CLOCK_S:g}]")
    if len(obj) == 6:
        return Frame(epoch, phase, sender, body, clock, None, mclock)
    later = obj[6]
    if not isinstance(later, list) or len(later) >= MAX_STANDING_PERIOD:
        raise FrameError(f"frame standing cycle is not a list of at most "
                         f"{MAX_STANDING_PERIOD - 1} bodies")
    return Frame(epoch, phase, sender, body, clock, tuple(later), mclock)


def _short(v: Any) -> str:
    """A bounded preview of a header value (a hostile frame may put anything there)."""
    return str(v) if type(v) is int and abs(v) < 10**20 else f"<{type(v).__name__}>"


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
