"""The backplane: the emulator's control channel between the world and agent hosts.

It is not radio: no range rule, no loss. Keys live under ``swarm/<run>/ctl/``
and liveliness tokens under ``swarm/<run>/alive/``; payloads are msgpack and
every decoder validates what it reads and raises :class:`BackplaneError` (the
receiver counts and drops it).

Per epoch: the world sends each host ``start`` (its agents' :class:`EpochView`
and the true positions of everyone on the air, for the range rule); hosts
subscribe their cells and answer ``ready``; the world sends ``go``; hosts
report ``commit`` batches as their agents commit; once every online agent has
committed the world sends ``end`` and each host answers ``report``.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np
from numpy.typing import NDArray

from swarm import figures
from swarm.agent.actions import Action, ActionKind
from swarm.agent.views import EpochView, Kind, SelfState, SensedPoint
from swarm.runtime.airstats import ChannelTally
from swarm.runtime.base import HostCounters
from swarm.runtime.spec import HostSpec


class BackplaneError(ValueError):
    """A control message that does not decode or validate."""


#: a run id or a host name is one chunk of the run's key expressions: letters, digits,
#: ``.``, ``_`` and ``-`` (no ``/``, no wildcard ``*``, none of Zenoh's reserved ``$ # ?``)
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


def check_name(what: str, name: object) -> str:
    """``name`` if it is a valid run id or host name (:data:`NAME_RE`); else ValueError."""
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise ValueError(f"{what} {name!r}: 1 to 64 letters, digits, '.', '_' or '-', "
                         f"starting with a letter or digit (it is one key chunk of the run's "
                         f"key expressions: no '/' or '*')")
    return name


def ctl_key(run: str, *parts: str) -> str:
    return "/".join(("swarm", run, "ctl", *parts))


def host_token_key(run: str, host: str) -> str:
    return f"swarm/{run}/alive/host/{host}"


def world_token_key(run: str) -> str:
    return f"swarm/{run}/alive/world"


def pack(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def unpack(data: bytes) -> Any:
    try:
        return msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as err:
        raise BackplaneError(f"undecodable control message ({type(err).__name__})") from None


def _i(v: Any, lo: int = 0, hi: int = 2**31 - 1) -> int:
    """A wire int in ``[lo, hi]`` (ids, epochs, counters); not a bool, float or string."""
    if type(v) is not int or not lo <= v <= hi:
        raise ValueError(f"expected an integer in [{lo}, {hi}], got {type(v).__name__} "
                         f"{str(v)[:24]}")
    return v


def _f(v: Any) -> float:
    """A finite wire number (int or float, not a bool)."""
    if type(v) not in (int, float) or not math.isfinite(v):
        raise ValueError(f"expected a finite number, got {type(v).__name__} {str(v)[:24]}")
    return float(v)


def _b(v: Any) -> bool:
    if type(v) is not bool:
        raise ValueError(f"expected a boolean, got {type(v).__name__}")
    return v


def _plain(v: Any, depth: int = 0) -> None:
    """Reject what no control message holds: non-finite floats, ints beyond 64 bits,
    nesting deeper than 8 (so a caller's ``int(...)`` or ``float(...)`` cannot overflow)."""
    if type(v) is float and not math.isfinite(v):
        raise ValueError(f"non-finite number {v}")
    if type(v) is int and not -(2**63) <= v < 2**63:
        raise ValueError("integer beyond 64 bits")
    if isinstance(v, list | dict):
        if depth >= 8:
            raise ValueError("nested too deeply")
        for x in (v.values() if isinstance(v, dict) else v):
            _plain(x, depth + 1)


# ------------------------------------------------------------------ views
def _point(p: SensedPoint) -> list[Any]:
    return [p.id, float(p.x), float(p.y), float(p.cost), float(p.weight)]


#: SelfState on the wire: its fields in order, each with its reader (the types it
#: declares), so the wire form follows the record instead of restating it
def _kind(v: Any) -> Kind:
    return Kind(_i(v))


#: by declared type: the reader (validating) and the writer of a field
_CODECS: dict[str, tuple[Callable[[Any], Any], Callable[[Any], Any]]] = {
    "int": (_i, int), "Kind": (_kind, int), "float": (_f, float), "bool": (_b, bool)}
_SELF_FIELDS: tuple[tuple[str, Callable[[Any], Any], Callable[[Any], Any]], ...] = tuple(
    (f.name, *_CODECS[f.type if isinstance(f.type, str) else f.type.__name__])
    for f in dataclasses.fields(SelfState))


def view_to_wire(v: EpochView) -> list[Any]:
    """Only what :class:`EpochView` holds (``known_charges`` is the agent's own memory)."""
    m = v.me
    me = [write(getattr(m, name)) for name, _read, write in _SELF_FIELDS]
    return [v.epoch, float(v.t_min), me, [_point(p) for p in v.tasks],
            [_point(p) for p in v.charges]]


def view_from_wire(w: Any) -> EpochView:
    try:
        epoch, t_min, me, tasks, charges = w
        if len(me) != len(_SELF_FIELDS):
            raise ValueError(f"expected {len(_SELF_FIELDS)} fields of the agent's own state, "
                             f"got {len(me)}")
        state = SelfState(**{name: read(v) for (name, read, _write), v in
                             zip(_SELF_FIELDS, me, strict=True)})
        return EpochView(epoch=_i(epoch), t_min=_f(t_min), me=state,
                         tasks=tuple(SensedPoint(_i(i), _f(a), _f(b), _f(c), _f(d))
                                     for i, a, b, c, d in tasks),
                         charges=tuple(SensedPoint(_i(i), _f(a), _f(b), _f(c), _f(d))
                                       for i, a, b, c, d in charges))
    except (TypeError, ValueError) as err:
        raise BackplaneError(f"bad view: {err}") from None


# ------------------------------------------------------------------ messages
def host_config_to_wire(spec: HostSpec, agents: Sequence[int]) -> bytes:
    """What a host needs to run its shard of agents (sent once, at join): the run's one
    :class:`HostSpec` and the host's agent ids."""
    return pack({"spec": spec.to_wire(), "agents": [int(a) for a in agents]})


def host_config_from_wire(data: bytes) -> tuple[HostSpec, tuple[int, ...]]:
    d = unpack(data)
    try:
        if not isinstance(d, dict) or set(d) != {"spec", "agents"}:
            raise TypeError("not a map of a spec and agents")
        _plain(d)
        return HostSpec.from_wire(d["spec"]), tuple(_i(a) for a in d["agents"])
    except (KeyError, TypeError, ValueError) as err:
        raise BackplaneError(f"bad host config: {err}") from None


@dataclass(frozen=True)
class EpochStart:
    epoch: int
    ids: NDArray[np.int64]  # on the air (true positions, for the range rule)
    xy: NDArray[np.float64]
    radius: NDArray[np.float64]
    views: tuple[EpochView, ...]  # of this host's online agents only

    def to_wire(self) -> bytes:
        return pack([self.epoch, self.ids.astype("<i8").tobytes(),
                     self.xy.astype("<f8").tobytes(), self.radius.astype("<f8").tobytes(),
                     [view_to_wire(v) for v in self.views]])

    @staticmethod
    def from_wire(data: bytes) -> EpochStart:
        try:
            epoch, ids, xy, radius, views = unpack(data)
            i = np.frombuffer(ids, dtype="<i8").astype(np.int64)
            p = np.frombuffer(xy, dtype="<f8").astype(np.float64).reshape(-1, 2)
            r = np.frombuffer(radius, dtype="<f8").astype(np.float64)
            if not len(i) == len(p) == len(r):
                raise ValueError("ids, positions and radii differ in length")
            if len(i) and (i.min() < 0 or i.max() > 2**31 - 1):
                raise ValueError("agent id out of range")
            if not (np.isfinite(p).all() and np.isfinite(r).all()):
                raise ValueError("non-finite position or radius")
            return EpochStart(_i(epoch), i, p, r, tuple(view_from_wire(v) for v in views))
        except (TypeError, ValueError) as err:
            raise BackplaneError(f"bad epoch start: {err}") from None


@dataclass(frozen=True)
class CommitRecord:
    agent: int
    action: Action
    wall_s: float  # host wall time from its epoch go to the commit
    phase: int
    rounds: int
    critical_s: float = 0.0  # the agent's causal clock at the commit
    message_s: float = 0.0  # its messaging part


def commits_to_wire(host: str, epoch: int, commits: list[CommitRecord]) -> bytes:
    return pack([host, epoch, [[c.agent, int(c.action.kind), c.action.point, c.wall_s, c.phase,
                                c.rounds, c.critical_s, c.message_s] for c in commits]])


def commits_from_wire(data: bytes) -> tuple[str, int, list[CommitRecord]]:
    try:
        host, epoch, rows = unpack(data)
        if not isinstance(host, str):
            raise TypeError("host name is not a string")
        return host, _i(epoch), [
            CommitRecord(_i(a), Action(ActionKind(_i(k)), _i(p, -1)), _f(w), _i(ph), _i(r),
                         _f(cr), _f(m))
            for a, k, p, w, ph, r, cr, m in rows]
    except (TypeError, ValueError) as err:
        raise BackplaneError(f"bad commit message: {err}") from None


def small_to_wire(*items: Any) -> bytes:
    return pack(list(items))


def small_from_wire(data: bytes, n: int) -> list[Any]:
    obj = unpack(data)
    if not isinstance(obj, list) or len(obj) != n:
        raise BackplaneError(f"control message is not a {n}-element array")
    try:
        _plain(obj)
    except ValueError as err:
        raise BackplaneError(f"bad control message: {err}") from None
    return obj


@dataclass(frozen=True)
class HostReport:
    """What a host tells the world at an epoch's end: its counters, by name."""

    host: str
    epoch: int
    phase: int  # the phase it had reached
    counters: HostCounters
    transport_dropped: int  # frames its transport itself lost (never the radio)
    control_invalid: int  # control messages it could not decode
    cpu_s: float = 0.0  # CPU time of its agents' calls
    figures: dict[str, Any] = field(default_factory=dict)  # its agents' own (swarm.figures)
    channel: ChannelTally = field(default_factory=ChannelTally)  # its radio's tallies

    def to_wire(self) -> bytes:
        d = {"host": self.host, "epoch": self.epoch, "phase": self.phase,
             "counters": self.counters.as_list(), "transport_dropped": self.transport_dropped,
             "control_invalid": self.control_invalid, "cpu_s": self.cpu_s,
             "channel": self.channel.to_wire()}
        return pack(d | {"figures": self.figures} if self.figures else d)

    @staticmethod
    def from_wire(data: bytes) -> HostReport:
        d = unpack(data)
        try:
            if not isinstance(d, dict) or not isinstance(d["host"], str):
                raise TypeError("not a map with a host name")
            big = 2**63 - 1
            return HostReport(d["host"], _i(d["epoch"]), _i(d["phase"]),
                              HostCounters.from_list([_i(v, 0, big) for v in d["counters"]]),
                              _i(d["transport_dropped"], 0, big),
                              _i(d["control_invalid"], 0, big), _f(d["cpu_s"]),
                              figures.check(d.get("figures", {})),
                              ChannelTally.from_wire(d["channel"]))
        except (KeyError, TypeError, ValueError, OverflowError) as err:
            raise BackplaneError(f"bad host report: {err}") from None
