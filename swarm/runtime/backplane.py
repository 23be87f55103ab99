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

from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np
from numpy.typing import NDArray

from swarm.agent.actions import Action, ActionKind
from swarm.agent.views import EpochView, Kind, SelfState, SensedPoint
from swarm.runtime.base import HostCounters


class BackplaneError(ValueError):
    """A control message that does not decode or validate."""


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


# ------------------------------------------------------------------ views
def _point(p: SensedPoint) -> list[Any]:
    return [p.id, float(p.x), float(p.y), float(p.cost), float(p.weight)]


def view_to_wire(v: EpochView) -> list[Any]:
    """Only what :class:`EpochView` holds (``known_charges`` is the agent's own memory)."""
    m = v.me
    me = [m.id, int(m.kind), float(m.x), float(m.y), float(m.speed), float(m.radius),
          float(m.uptime), float(m.downtime), float(m.full_power), float(m.power),
          float(m.charge_rate), bool(m.busy)]
    return [v.epoch, float(v.t_min), me, [_point(p) for p in v.tasks],
            [_point(p) for p in v.charges]]


def view_from_wire(w: Any) -> EpochView:
    try:
        epoch, t_min, me, tasks, charges = w
        (aid, kind, x, y, speed, radius, up, down, full, power, rate, busy) = me
        state = SelfState(id=int(aid), kind=Kind(int(kind)), x=float(x), y=float(y),
                          speed=float(speed), radius=float(radius), uptime=float(up),
                          downtime=float(down), full_power=float(full), power=float(power),
                          charge_rate=float(rate), busy=bool(busy))
        return EpochView(epoch=int(epoch), t_min=float(t_min), me=state,
                         tasks=tuple(SensedPoint(int(i), float(a), float(b), float(c), float(d))
                                     for i, a, b, c, d in tasks),
                         charges=tuple(SensedPoint(int(i), float(a), float(b), float(c),
                                                   float(d)) for i, a, b, c, d in charges))
    except (TypeError, ValueError) as err:
        raise BackplaneError(f"bad view: {err}") from None


# ------------------------------------------------------------------ messages
@dataclass(frozen=True)
class HostConfig:
    """What a host needs to run its shard of agents (sent once, at join)."""

    algorithm: str
    params: dict[str, Any]
    seed: int
    radio: dict[str, Any]
    cell_km: float
    agents: tuple[int, ...]
    phase_timeout_s: float
    max_phases: int
    cpu_scale: float = 1.0  # --agent-cpu-scale: how much slower an agent's processor is
    hop_s: float = 0.0  # per-hop transmission cost on the causal clock

    def to_wire(self) -> bytes:
        return pack({"algorithm": self.algorithm, "params": self.params, "seed": self.seed,
                     "radio": self.radio, "cell_km": self.cell_km, "agents": list(self.agents),
                     "phase_timeout_s": self.phase_timeout_s, "max_phases": self.max_phases,
                     "cpu_scale": self.cpu_scale, "hop_s": self.hop_s})

    @staticmethod
    def from_wire(data: bytes) -> HostConfig:
        d = unpack(data)
        try:
            return HostConfig(str(d["algorithm"]), dict(d["params"]), int(d["seed"]),
                              dict(d["radio"]), float(d["cell_km"]),
                              tuple(int(a) for a in d["agents"]), float(d["phase_timeout_s"]),
                              int(d["max_phases"]), float(d["cpu_scale"]), float(d["hop_s"]))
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
            return EpochStart(int(epoch), i, p, r, tuple(view_from_wire(v) for v in views))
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


def commits_to_wire(host: str, epoch: int, commits: list[CommitRecord]) -> bytes:
    return pack([host, epoch, [[c.agent, int(c.action.kind), c.action.point, c.wall_s, c.phase,
                                c.rounds, c.critical_s] for c in commits]])


def commits_from_wire(data: bytes) -> tuple[str, int, list[CommitRecord]]:
    try:
        host, epoch, rows = unpack(data)
        return str(host), int(epoch), [
            CommitRecord(int(a), Action(ActionKind(int(k)), int(p)), float(w), int(ph), int(r),
                         float(cr))
            for a, k, p, w, ph, r, cr in rows]
    except (TypeError, ValueError) as err:
        raise BackplaneError(f"bad commit message: {err}") from None


def small_to_wire(*items: Any) -> bytes:
    return pack(list(items))


def small_from_wire(data: bytes, n: int) -> list[Any]:
    obj = unpack(data)
    if not isinstance(obj, list) or len(obj) != n:
        raise BackplaneError(f"control message is not a {n}-element array")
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

    def to_wire(self) -> bytes:
        return pack({"host": self.host, "epoch": self.epoch, "phase": self.phase,
                     "counters": self.counters.as_list(),
                     "transport_dropped": self.transport_dropped,
                     "control_invalid": self.control_invalid, "cpu_s": self.cpu_s})

    @staticmethod
    def from_wire(data: bytes) -> HostReport:
        d = unpack(data)
        try:
            return HostReport(str(d["host"]), int(d["epoch"]), int(d["phase"]),
                              HostCounters.from_list(d["counters"]),
                              int(d["transport_dropped"]), int(d["control_invalid"]),
                              float(d["cpu_s"]))
        except (KeyError, TypeError, ValueError, OverflowError) as err:
            raise BackplaneError(f"bad host report: {err}") from None
