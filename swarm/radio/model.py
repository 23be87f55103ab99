"""The radio model (docs/spec.md §6): who hears a frame, and when. A layer over any transport:
the transport moves bytes on keys, this decides which agent hears which frame.

A frame from sender ``s`` reaches receiver ``r`` iff ``Dis(s, r) <= Radius_s``
(or ``min(Radius_s, Radius_r)``) on the world's true positions, neither is
inside a partition that cuts them apart or has a failed radio in that epoch,
and an independent loss draw keyed by ``(seed, sender, receiver, epoch, phase)``
lets it through; it then arrives after ``latency + U[0, jitter]`` of wall time.
Every draw is keyed, so the same frames are lost in every runtime.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from swarm.limits import MAX_ID, MAX_KM, MAX_LATENCY_MS
from swarm.radio.near import candidates
from swarm.rng import uniform_array


def _strict_int(v: Any) -> Any:
    """An id or an epoch is an integer as the schema says: not a string ("1000"), a float
    (1000.0) or a boolean (true), which a lax reading would turn into one."""
    if isinstance(v, bool | str | bytes | float):
        raise ValueError(f"must be an integer, not a {type(v).__name__}")
    return v


def _strict_number(v: Any) -> Any:
    """A number is a JSON number: not a string ("0.5") or a boolean."""
    if isinstance(v, bool | str | bytes):
        raise ValueError(f"must be a number, not a {type(v).__name__}")
    return v


# every number of a radio document is typed and bounded in the model itself (swarm.limits),
# so `swarm schema radio` says exactly what the reader accepts
# (the Field before the validator: so the constraints show in the JSON Schema as such)
Id = Annotated[int, Field(ge=0, le=MAX_ID), BeforeValidator(_strict_int)]
Epoch = Annotated[int, Field(ge=0, le=MAX_ID), BeforeValidator(_strict_int)]
Coord = Annotated[float, Field(ge=-MAX_KM, le=MAX_KM, allow_inf_nan=False),
                  BeforeValidator(_strict_number)]
Millis = Annotated[float, Field(ge=0, le=MAX_LATENCY_MS, allow_inf_nan=False),
                   BeforeValidator(_strict_number)]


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
    loss: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False),
                    BeforeValidator(_strict_number)] = 0.0
    latency_ms: Millis = 0.0
    jitter_ms: Millis = 0.0
    range_rule: Literal["sender", "min"] = "sender"
    partitions: tuple[Partition, ...] = ()
    failures: tuple[RadioFailure, ...] = ()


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


class RadioModel:
    """Answers "does this frame reach that agent, and after how long" for whole batches."""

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

    # ------------------------------------------------ the one API: sparse pairs
    def hear(self, senders: NDArray[np.int64], receivers: NDArray[np.int64],
             phase: int) -> Heard:
        """The fate of the frames of ``phase`` from ``senders`` at ``receivers`` (agent
        ids): every (sender, receiver) pair in range (the sender not being the receiver),
        whether the radio drops it, and its delay. What the host loop does per phase, for
        callers that hold ids rather than rows (the radio link, tests)."""
        r_ids = np.asarray(receivers, dtype=np.int64)
        s_rows, r_idx = self.in_range_rows(r_ids)
        s_ids = self.ids[s_rows]
        keep = np.isin(s_ids, np.asarray(senders, dtype=np.int64))
        s_rows, r_idx, s_ids = s_rows[keep], r_idx[keep], s_ids[keep]
        r_out = r_ids[r_idx]
        lost = self.fate_rows(s_rows, self.rows(r_out), phase)
        return Heard(s_ids, r_out, lost, self.pair_delays_s(s_ids, r_out, phase))

    def pair_delays_s(self, senders: NDArray[np.int64], receivers: NDArray[np.int64],
                      phase: int) -> NDArray[np.float64]:
        """Wall-time delay of each aligned (sender, receiver) delivery, seconds:
        ``latency + U[0, jitter]`` with a keyed draw."""
        base = self.config.latency_ms / 1000.0
        if self.config.jitter_ms <= 0:
            return np.full(len(senders), base)
        u = uniform_array(self.seed, "jitter", np.asarray(senders, dtype=np.int64),
                          np.asarray(receivers, dtype=np.int64), self.epoch, phase)
        return base + u * (self.config.jitter_ms / 1000.0)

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
            # a hair wider than the largest radius: the exact rule below decides the boundary
            s_rows, k = candidates(self.xy, self.xy[r_rows[ok]],
                                   float(self.radius.max()) * (1 + 1e-9) + 1e-12)
            r_idx = ok[k]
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
        lost = (self._group[s_rows] != self._group[r_rows]) | self._deaf[s_rows] \
            | self._deaf[r_rows]
        if self.config.loss > 0:
            u = uniform_array(self.seed, "loss", self.ids[s_rows], self.ids[r_rows], self.epoch,
                              phase)
            lost = lost | (u < self.config.loss)
        return lost
