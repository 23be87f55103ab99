"""The radio model (docs/spec.md §6): who hears a frame, and when. A layer over any transport:
the transport moves bytes on keys, this decides which agent hears which frame.

One narrow interface, :class:`RadioModel`: what an agent host asks of the radio per epoch
(who is on the air, which pairs may deliver, whose frames its receivers' fates depend
on, how far its subscriptions must reach) and per phase (the fate of each pair: lost or
delivered, and after which link delay). One factory, :func:`make_radio`, builds it from
the run's :class:`RadioConfig`; runtimes, hosts, the learning environment and the
conformance kit all get theirs from it (:mod:`swarm.radio.factory`).

The ``ideal`` radio (:class:`DiscRadio`, the default) is a disc: a frame from sender
``s`` reaches receiver ``r`` iff ``Dis(s, r) <= Radius_s`` (or ``min(Radius_s,
Radius_r)``) on the world's true positions, neither is inside a partition that cuts them
apart or has a failed radio in that epoch, and an independent loss draw keyed by
``(seed, sender, receiver, epoch, phase)`` lets it through; it then arrives after
``latency + U[0, jitter]`` of wall time. Its fates do not depend on which frames are on
the air, so a host draws them when a phase begins. Every draw is keyed, so the same
frames are lost in every runtime.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any, Literal, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from swarm.limits import MAX_ID, MAX_KM, MAX_LATENCY_MS
from swarm.radio.channel import RadioProfile, load_profile
from swarm.radio.near import candidates
from swarm.rng import uniform_array


def strict_int(v: Any) -> Any:
    """An id or an epoch is an integer as the schema says: not a string ("1000"), a float
    (1000.0) or a boolean (true), which a lax reading would turn into one."""
    if isinstance(v, bool | str | bytes | float):
        raise ValueError(f"must be an integer, not a {type(v).__name__}")
    return v


def strict_number(v: Any) -> Any:
    """A number is a JSON number: not a string ("0.5") or a boolean."""
    if isinstance(v, bool | str | bytes):
        raise ValueError(f"must be a number, not a {type(v).__name__}")
    return v


# every number of a radio document is typed and bounded in the model itself (swarm.limits),
# so `swarm schema radio` says exactly what the reader accepts
# (the Field before the validator: so the constraints show in the JSON Schema as such)
Id = Annotated[int, Field(ge=0, le=MAX_ID), BeforeValidator(strict_int)]
Epoch = Annotated[int, Field(ge=0, le=MAX_ID), BeforeValidator(strict_int)]
Coord = Annotated[float, Field(ge=-MAX_KM, le=MAX_KM, allow_inf_nan=False),
                  BeforeValidator(strict_number)]
Millis = Annotated[float, Field(ge=0, le=MAX_LATENCY_MS, allow_inf_nan=False),
                   BeforeValidator(strict_number)]


def _exactly_one(schema: dict[str, Any]) -> None:
    """The schema of a partition: ``agents`` or ``region``, exactly one (the other left
    out or null, as a written document holds it)."""
    schema["oneOf"] = [{"required": [name], "properties": {name: {"type": "array"}}}
                       for name in ("agents", "region")]


class Partition(BaseModel):
    """During epochs ``[from_epoch, to_epoch)`` the agents in the set (or region) hear only
    each other; everyone else hears only everyone else."""

    model_config = ConfigDict(extra="forbid", frozen=True, json_schema_extra=_exactly_one)
    from_epoch: Epoch
    to_epoch: Epoch
    agents: tuple[Id, ...] | None = None
    region: tuple[Coord, Coord, Coord, Coord] | None = Field(
        None, description="x0, y0, x1, y1 in km: agents whose true position lies inside")

    @model_validator(mode="after")
    def _one_of(self) -> Partition:
        if (self.agents is None) == (self.region is None):
            raise ValueError("a partition needs exactly one of 'agents' or 'region'")
        if self.to_epoch <= self.from_epoch:
            raise ValueError(f"to_epoch ({self.to_epoch}) must exceed from_epoch ({self.from_epoch})")
        return self


class RadioFailure(BaseModel):
    """Agent ``agent``'s radio neither sends nor receives during epochs ``[from_epoch, to_epoch)``."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    agent: Id
    from_epoch: Epoch
    to_epoch: Epoch

    @model_validator(mode="after")
    def _span(self) -> RadioFailure:
        if self.to_epoch <= self.from_epoch:
            raise ValueError(f"to_epoch ({self.to_epoch}) must exceed from_epoch ({self.from_epoch})")
        return self


class RadioConfig(BaseModel):
    """Radio settings of a scenario or a run."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    profile: str | RadioProfile = Field(
        "ideal", description="the radio: a shipped profile's name (swarm channel profiles) "
                             "or a profile document; 'ideal' (the default) is the disc")
    loss: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False),
                    BeforeValidator(strict_number)] = 0.0
    latency_ms: Millis = 0.0
    jitter_ms: Millis = 0.0
    range_rule: Literal["sender", "min"] = "sender"
    partitions: tuple[Partition, ...] = ()
    failures: tuple[RadioFailure, ...] = ()

    @field_validator("profile", mode="before")
    @classmethod
    def _known_profile(cls, v: Any) -> Any:
        """A name must be a shipped profile's; a document is validated as a profile (an
        unknown field, a negative bandwidth, a NaN: a ValueError naming it)."""
        if isinstance(v, str):
            load_profile(v)
            return v
        if isinstance(v, dict):
            return load_profile(v)
        return v

    @model_validator(mode="after")
    def _range_rule_is_the_discs(self) -> RadioConfig:
        if self.range_rule != "sender" and self.radio_profile.kind != "ideal":
            raise ValueError(f"range_rule {self.range_rule!r} is the ideal radio's; under "
                             f"profile {self.radio_profile.name!r} the link budget decides "
                             f"who hears whom")
        return self

    @model_serializer(mode="wrap")
    def _ideal_unsaid(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        """The default profile is left out of the document: a radio (and so a scenario)
        written before profiles existed reads and writes byte for byte as it did."""
        doc: dict[str, Any] = handler(self)
        if self.profile == "ideal":
            doc.pop("profile", None)
        return doc

    @property
    def radio_profile(self) -> RadioProfile:
        """The profile itself (a name resolved to the shipped document)."""
        return load_profile(self.profile)


def partition_groups(ids: NDArray[np.int64], xy: NDArray[np.float64],
                     partitions: Sequence[Partition], epoch: int) -> NDArray[np.int64]:
    """Each agent's partition group in ``epoch``: two agents talk iff their groups are equal
    (the same side of every partition in force). Any number of partitions: the sides are
    a boolean matrix, and equal rows get one label (a bit mask of int64 held 64)."""
    sides = []
    for p in partitions:
        if not p.from_epoch <= epoch < p.to_epoch:
            continue
        if p.agents is not None:
            sides.append(np.isin(ids, np.asarray(p.agents, dtype=np.int64)))
        else:
            x0, y0, x1, y1 = p.region  # type: ignore[misc]
            sides.append((xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0)
                         & (xy[:, 1] <= y1))
    if not sides or not len(ids):
        return np.zeros(len(ids), dtype=np.int64)
    _, label = np.unique(np.stack(sides, axis=1), axis=0, return_inverse=True)
    return label.reshape(-1).astype(np.int64)


class Heard(NamedTuple):
    """Aligned arrays, one entry per (sender, receiver) pair in range."""

    sender: NDArray[np.int64]
    receiver: NDArray[np.int64]
    lost: NDArray[np.bool_]
    delay_s: NDArray[np.float64]


class Audience(NamedTuple):
    """What an epoch's positions decide for a set of receivers (:meth:`RadioModel.audience`).

    ``s_rows``, ``r_idx``: every (sender row, receiver index) pair that may deliver this
    epoch, the sender not being the receiver (``r_idx`` indexes the receivers asked);
    ``context``: the rows of every agent whose frames of a phase the fates at these
    receivers depend on (the senders of the pairs for the disc; for a shared medium every
    agent within the distance it needs, the receivers included); ``counted``: the pairs
    the radio's delivered/dropped counters count whatever their fate (``None``: all of
    them; a shared medium counts those within the sender's Radius, and the deliveries
    beyond it to a receiver that listens for the sender)."""

    s_rows: NDArray[np.int64]
    r_idx: NDArray[np.int64]
    context: NDArray[np.int64]
    counted: NDArray[np.bool_] | None = None


class PhaseFrames(NamedTuple):
    """The frames on the air in one phase near the receivers asked about: the sender's row
    and the frame's bytes as the emulator counts it (``bytes_sent``), one entry per frame."""

    rows: NDArray[np.int64]
    nbytes: NDArray[np.int64]


class Fate(NamedTuple):
    """The radio's verdict on aligned (sender row, receiver row) pairs of one phase.

    ``lost``: the frame does not reach the receiver; ``delay_s``: the link delay of each
    pair, seconds of emulated time (``None``: every delay is 0); ``counted``: the pairs
    the radio's delivered/dropped counters count (``None``: all of them; a shared medium
    counts the pairs within the sender's Radius and the deliveries beyond it)."""

    lost: NDArray[np.bool_]
    delay_s: NDArray[np.float64] | None = None
    counted: NDArray[np.bool_] | None = None


class RadioModel(Protocol):
    """What an agent host asks of the radio; build one with :func:`make_radio`.

    Per epoch: :meth:`begin_epoch` (who is on the air, from the world), :meth:`rows`,
    :meth:`audience` and :meth:`listen_reach_km`. Per phase: :meth:`fate`. If
    :attr:`needs_frames` is False the fates do not depend on which frames are sent, and a
    host may draw them before the phase's frames are in (``frames`` is ignored);
    otherwise it must pass every frame of the phase sent by an agent of the audience's
    ``context`` (and nothing decides a fate before all of those are known)."""

    config: RadioConfig
    seed: int
    epoch: int
    #: the agents on the air this epoch, their true positions (km) and radii (km)
    ids: NDArray[np.int64]
    xy: NDArray[np.float64]
    radius: NDArray[np.float64]

    @property
    def needs_frames(self) -> bool: ...

    def begin_epoch(self, epoch: int, ids: NDArray[np.int64], xy: NDArray[np.float64],
                    radius: NDArray[np.float64]) -> None: ...

    def rows(self, agent_ids: NDArray[np.int64]) -> NDArray[np.int64]: ...

    def audience(self, receivers: NDArray[np.int64]) -> Audience: ...

    def listen_reach_km(self) -> float: ...

    def fate(self, phase: int, s_rows: NDArray[np.int64], r_rows: NDArray[np.int64],
             frames: PhaseFrames | None = None) -> Fate: ...

    def hear(self, senders: NDArray[np.int64], receivers: NDArray[np.int64], phase: int,
             nbytes: NDArray[np.int64] | None = None) -> Heard: ...


class OnAirRadio:
    """The part every radio shares: the agents on the air this epoch, their rows, and the
    partitions and failed radios of the epoch."""

    needs_frames = False

    def __init__(self, config: RadioConfig, seed: int, *, global_range: bool = False) -> None:
        self.config = config
        self.seed = seed
        self.global_range = global_range
        self.epoch = -1
        self.ids = np.zeros(0, dtype=np.int64)
        self.xy = np.zeros((0, 2))
        self.radius = np.zeros(0)
        self._sorted_ids = np.zeros(0, dtype=np.int64)
        self._sorted_rows = np.zeros(0, dtype=np.int64)
        self._group = np.zeros(0, dtype=np.int64)
        self._deaf = np.zeros(0, dtype=bool)

    def begin_epoch(self, epoch: int, ids: NDArray[np.int64], xy: NDArray[np.float64],
                    radius: NDArray[np.float64]) -> None:
        """Set the agents on the air this epoch with their true positions and radii."""
        self.epoch = epoch
        self.ids = np.asarray(ids, dtype=np.int64)
        self.xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        self.radius = np.asarray(radius, dtype=np.float64)
        order = np.argsort(self.ids, kind="stable")
        self._sorted_ids, self._sorted_rows = self.ids[order], order.astype(np.int64)
        # agents talk iff they are on the same side of every partition in force
        self._group = partition_groups(self.ids, self.xy, self.config.partitions, epoch)
        failed = [f.agent for f in self.config.failures if f.from_epoch <= epoch < f.to_epoch]
        self._deaf = np.isin(self.ids, np.asarray(failed, dtype=np.int64))

    def rows(self, agent_ids: NDArray[np.int64]) -> NDArray[np.int64]:
        """Row index of each agent id on the air (-1 if not on the air)."""
        ids = np.asarray(agent_ids, dtype=np.int64)
        if not len(self.ids) or not len(ids):
            return np.full(len(ids), -1, dtype=np.int64)
        pos = np.searchsorted(self._sorted_ids, ids)
        pos = np.minimum(pos, len(self._sorted_ids) - 1)
        hit = self._sorted_ids[pos] == ids
        return np.where(hit, self._sorted_rows[pos], -1).astype(np.int64)

    def audience(self, receivers: NDArray[np.int64]) -> Audience:
        raise NotImplementedError

    def fate(self, phase: int, s_rows: NDArray[np.int64], r_rows: NDArray[np.int64],
             frames: PhaseFrames | None = None) -> Fate:
        raise NotImplementedError

    def hear(self, senders: NDArray[np.int64], receivers: NDArray[np.int64], phase: int,
             nbytes: NDArray[np.int64] | None = None) -> Heard:
        """The fate of the frames of ``phase`` from ``senders`` at ``receivers`` (agent
        ids): every (sender, receiver) pair that may deliver (the sender not being the
        receiver), whether the radio drops it, and its delay. ``nbytes``: each sender's
        frame size, which a shared medium needs (the senders are then every frame on the
        air). What the host loop does per phase, for callers that hold ids rather than
        rows (the learning environment, tests)."""
        r_ids = np.asarray(receivers, dtype=np.int64)
        s_all = np.asarray(senders, dtype=np.int64)
        aud = self.audience(r_ids)
        s_rows, r_idx = aud.s_rows, aud.r_idx
        s_ids = self.ids[s_rows]
        keep = np.isin(s_ids, s_all)
        s_rows, r_idx, s_ids = s_rows[keep], r_idx[keep], s_ids[keep]
        r_out = r_ids[r_idx]
        frames = None
        if self.needs_frames:
            if nbytes is None or len(nbytes) != len(s_all):
                raise ValueError("a shared medium needs the size of every sender's frame")
            on = self.rows(s_all)
            frames = PhaseFrames(on[on >= 0], np.asarray(nbytes, dtype=np.int64)[on >= 0])
        f = self.fate(phase, s_rows, self.rows(r_out), frames)
        delay = f.delay_s if f.delay_s is not None else np.zeros(len(s_ids))
        return Heard(s_ids, r_out, f.lost, delay)

    def _cut(self, s_rows: NDArray[np.int64], r_rows: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Pairs cut by a partition or a failed radio at either end."""
        return ((self._group[s_rows] != self._group[r_rows]) | self._deaf[s_rows]
                | self._deaf[r_rows])

    def _loss(self, s_rows: NDArray[np.int64], r_rows: NDArray[np.int64],
              phase: int) -> NDArray[np.bool_]:
        """The keyed Bernoulli loss of ``config.loss`` per (sender, receiver, epoch, phase)."""
        if self.config.loss <= 0:
            return np.zeros(len(s_rows), dtype=bool)
        u = uniform_array(self.seed, "loss", self.ids[s_rows], self.ids[r_rows], self.epoch,
                          phase)
        return u < self.config.loss

    def pair_delays_s(self, senders: NDArray[np.int64], receivers: NDArray[np.int64],
                      phase: int) -> NDArray[np.float64]:
        """The configured delay of each aligned (sender, receiver) delivery, seconds:
        ``latency + U[0, jitter]`` with a keyed draw."""
        base = self.config.latency_ms / 1000.0
        if self.config.jitter_ms <= 0:
            return np.full(len(senders), base)
        u = uniform_array(self.seed, "jitter", np.asarray(senders, dtype=np.int64),
                          np.asarray(receivers, dtype=np.int64), self.epoch, phase)
        return base + u * (self.config.jitter_ms / 1000.0)


class DiscRadio(OnAirRadio):
    """The ``ideal`` radio: the disc of the module docstring, with no airtime."""

    def listen_reach_km(self) -> float:
        """How far around each receiver a host must hear senders: the largest radius."""
        return float(self.radius.max(initial=0.0))

    def audience(self, receivers: NDArray[np.int64]) -> Audience:
        s_rows, r_idx = self.in_range_rows(receivers)
        return Audience(s_rows, r_idx, np.unique(s_rows))

    def fate(self, phase: int, s_rows: NDArray[np.int64], r_rows: NDArray[np.int64],
             frames: PhaseFrames | None = None) -> Fate:
        """Partitions, failures, the keyed loss and the configured delays; ``frames`` does
        not matter to a disc."""
        lost = self.fate_rows(s_rows, r_rows, phase)
        cfg = self.config
        if not len(s_rows) or (cfg.latency_ms <= 0 and cfg.jitter_ms <= 0):
            return Fate(lost)
        return Fate(lost, self.pair_delays_s(self.ids[s_rows], self.ids[r_rows], phase))

    # ------------------------------------------------ sparse, by row index
    def in_range_rows(self, receivers: NDArray[np.int64]) -> tuple[NDArray[np.int64],
                                                                   NDArray[np.int64]]:
        """Every (sender row, receiver index) pair in range this epoch, the sender not being
        the receiver ("heard", before loss, partitions and failures), for all on-air
        senders. ``receivers`` are agent ids; the second array
        indexes into it. Cost grows with the pairs in range, not with all pairs."""
        r_rows = self.rows(np.asarray(receivers, dtype=np.int64))
        ok = np.flatnonzero(r_rows >= 0)
        if not len(ok) or not len(self.ids):
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        if self.global_range:
            s_rows = np.tile(np.arange(len(self.ids)), len(ok))
            r_idx = np.repeat(ok, len(self.ids))
        else:
            s_rows, r_idx = pairs_within(self.xy, r_rows, ok, float(self.radius.max()))
            rr = r_rows[r_idx]
            d = np.hypot(self.xy[s_rows, 0] - self.xy[rr, 0], self.xy[s_rows, 1] - self.xy[rr, 1])
            reach = self.radius[s_rows]
            if self.config.range_rule == "min":
                reach = np.minimum(reach, self.radius[rr])
            keep = d <= reach
            s_rows, r_idx = s_rows[keep], r_idx[keep]
        not_self = s_rows != r_rows[r_idx]
        return s_rows[not_self], r_idx[not_self]

    def fate_rows(self, s_rows: NDArray[np.int64], r_rows: NDArray[np.int64],
                  phase: int) -> NDArray[np.bool_]:
        """For heard (sender row, receiver row) pairs: True where the frame is lost
        (partition, failed radio, or the keyed loss draw)."""
        lost = self._cut(s_rows, r_rows)
        if self.config.loss > 0:
            lost = lost | self._loss(s_rows, r_rows, phase)
        return lost


def pairs_within(xy: NDArray[np.float64], r_rows: NDArray[np.int64], ok: NDArray[np.int64],
                 reach: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Candidate (row, receiver index) pairs within a hair more than ``reach`` km of the
    receivers ``r_rows[ok]`` (a grid of cells, :func:`swarm.radio.near.candidates`; the
    caller applies the exact rule)."""
    # a hair wider than the reach: the exact rule decides the boundary
    s_rows, k = candidates(xy, xy[r_rows[ok]], reach * (1 + 1e-9) + 1e-12)
    return s_rows, ok[k]
