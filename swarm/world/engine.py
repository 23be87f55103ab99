"""The world: the only ground truth (docs/spec.md §1-2).

Movement, energy, task execution, FCFS charging, online windows, busy agents
across epochs, aborts at downtime and the LimitTime cut-off are resolved here
in continuous simulated time: every arrival, completion and downtime is an
event at its exact minute, processed in (time, priority, sequence) order, so a
run is deterministic and does not depend on any step size.

Agents never touch this object. The runtime asks it for each online agent's
view at an epoch start (own state, points within its radius) and hands it the
agents' commits; nothing else crosses.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from swarm.agent.actions import Action, ActionKind
from swarm.agent.views import EpochView, Kind, SelfState, SensedPoint

EPS = 1e-9

# the kinds as plain ints: a numpy scalar compared with an IntEnum member looks up the
# array protocol on the enum class in Python (EnumType.__getattr__), 5 us a comparison
_UAV, _WORKER, _VEHICLE = int(Kind.UAV), int(Kind.WORKER), int(Kind.VEHICLE)


class Status(IntEnum):
    IDLE = 0  # online, no target (or target reached and served)
    MOVING = 1
    WAITING = 2  # at its target point, waiting for a partner or a free vehicle
    TASKING = 3
    CHARGING = 4


BUSY = (Status.TASKING, Status.CHARGING)

# event priorities at equal times: work finishes before anyone leaves; arrivals
# before downtimes (an agent arriving exactly at its downtime is already gone); a
# decision that takes effect then comes after the arrivals and before the downtimes.
_P_DONE, _P_ARRIVE, _P_COMMIT, _P_DOWN, _P_UP = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class AgentSpec:
    id: int
    kind: Kind
    x: float
    y: float
    speed: float
    radius: float
    uptime: float
    downtime: float
    full_power: float = 0.0
    power: float = 0.0
    charge_rate: float = 0.0


@dataclass(frozen=True)
class PointSpec:
    id: int
    x: float
    y: float
    cost: float = 0.0
    weight: float = 1.0


@dataclass(frozen=True)
class WorldSetup:
    width: float
    height: float
    agents: tuple[AgentSpec, ...]
    tasks: tuple[PointSpec, ...]
    charges: tuple[PointSpec, ...]


@dataclass
class WorldCounters:
    tasks_done: int = 0
    weight_done: float = 0.0
    charging_events: int = 0
    energy_charged: float = 0.0
    aborted_tasks: int = 0
    aborted_charges: int = 0
    invalid_commits: int = 0
    completion_times: list[float] = field(default_factory=list)
    #: (time, task id) of every completion, in order: which task was done when (replays)
    completions: list[tuple[float, int]] = field(default_factory=list)


class World:
    """Ground-truth state and physics of one run."""

    def __init__(self, setup: WorldSetup, *, limit_time: float) -> None:
        if not limit_time > 0:
            raise ValueError(f"limit_time must be > 0 minutes, got {limit_time}")
        self.setup = setup
        self.limit_time = float(limit_time)
        self.now = 0.0
        agents = sorted(setup.agents, key=lambda a: a.id)
        self.specs = agents
        n = len(agents)
        self.ids = np.array([a.id for a in agents], dtype=np.int64)
        self.index_of = {a.id: i for i, a in enumerate(agents)}
        self.kind = np.array([int(a.kind) for a in agents], dtype=np.int8)
        self.speed = np.array([a.speed for a in agents])
        self.radius = np.array([a.radius for a in agents])
        self.uptime = np.array([a.uptime for a in agents])
        self.downtime = np.array([a.downtime for a in agents])
        self.full = np.array([a.full_power for a in agents])
        self.rate = np.array([a.charge_rate for a in agents])
        # mutable state (python lists: the event loop touches single elements)
        self.x = [a.x for a in agents]
        self.y = [a.y for a in agents]
        self.energy = [a.power for a in agents]
        self.moved = [0.0] * n
        self.status = [Status.IDLE] * n
        self.online = [False] * n
        self.stranded = [False] * n
        self.tgt_kind = [ActionKind.STAY] * n
        self.tgt = [-1] * n  # point index
        self.arrived_at = [math.inf] * n
        self.partner = [-1] * n
        self.work_start = [0.0] * n
        self._version = [0] * n  # invalidates pending arrival events on retarget
        #: decisions that take effect later (apply's ``delays_min``): agent index ->
        #: (token of its event, the action); a newer decision replaces an older one
        self._pending: dict[int, tuple[int, Action]] = {}
        self._mt0 = [0.0] * n  # time of the last position update while moving

        self.task_ids = np.array([t.id for t in setup.tasks], dtype=np.int64)
        self.task_index = {t.id: k for k, t in enumerate(setup.tasks)}
        self.tx = np.array([t.x for t in setup.tasks])
        self.ty = np.array([t.y for t in setup.tasks])
        self.tcost = np.array([t.cost for t in setup.tasks])
        self.tweight = np.array([t.weight for t in setup.tasks])
        self.task_done = np.zeros(len(setup.tasks), dtype=bool)
        self.task_exec: list[tuple[int, int] | None] = [None] * len(setup.tasks)
        self._task_version = [0] * len(setup.tasks)

        self.charge_ids = np.array([c.id for c in setup.charges], dtype=np.int64)
        self.charge_index = {c.id: k for k, c in enumerate(setup.charges)}
        self.cx = np.array([c.x for c in setup.charges])
        self.cy = np.array([c.y for c in setup.charges])

        self.waiting_task: list[set[int]] = [set() for _ in setup.tasks]
        self.waiting_charge: list[set[int]] = [set() for _ in setup.charges]
        self.counters = WorldCounters()
        self._events: list[tuple[float, int, int, str, tuple[int, ...]]] = []
        self._seq = 0
        for i, a in enumerate(agents):
            self._push(a.uptime, _P_UP, "up", (i,))
            self._push(a.downtime, _P_DOWN, "down", (i,))

    # ------------------------------------------------------------------ events
    def _push(self, t: float, prio: int, kind: str, data: tuple[int, ...]) -> None:
        self._seq += 1
        heapq.heappush(self._events, (t, prio, self._seq, kind, data))

    def advance(self, t_end: float) -> None:
        """Process every event up to and including ``min(t_end, limit_time)``."""
        t_end = min(float(t_end), self.limit_time)
        if t_end < self.now - EPS:
            raise ValueError(f"cannot go back in time from {self.now} to {t_end}")
        ev = self._events
        while ev and ev[0][0] <= t_end + EPS:
            t, _, _, kind, data = heapq.heappop(ev)
            self.now = max(self.now, t)
            getattr(self, f"_on_{kind}")(t, *data)
        for i in range(len(self.specs)):
            if self.status[i] == Status.MOVING:
                self._materialize(i, t_end)
        self.now = t_end

    def _on_up(self, t: float, i: int) -> None:
        self.online[i] = True
        self.status[i] = Status.IDLE

    def _on_down(self, t: float, i: int) -> None:
        st = self.status[i]
        if st == Status.MOVING:
            self._materialize(i, t)
        elif st == Status.TASKING:
            self._abort_task(i, t)
        elif st == Status.CHARGING:
            self._abort_charge(i, t)
        elif st == Status.WAITING:
            self._leave_queue(i)
        self.online[i] = False
        self.status[i] = Status.IDLE
        self.tgt_kind[i] = ActionKind.STAY
        self._version[i] += 1

    def _on_commit(self, t: float, i: int, token: int) -> None:
        pending = self._pending.get(i)
        if pending is None or pending[0] != token:
            return
        del self._pending[i]
        self._commit(i, pending[1], t)

    def _on_arrive(self, t: float, i: int, version: int) -> None:
        if version != self._version[i] or self.status[i] != Status.MOVING:
            return
        self._materialize(i, t)
        k = self.tgt[i]
        if self.tgt_kind[i] == ActionKind.TASK:
            self.x[i], self.y[i] = float(self.tx[k]), float(self.ty[k])
        else:
            self.x[i], self.y[i] = float(self.cx[k]), float(self.cy[k])
        self._reach(i, t)

    def _on_strand(self, t: float, i: int, version: int) -> None:
        if version != self._version[i] or self.status[i] != Status.MOVING:
            return
        self._materialize(i, t)
        self.energy[i] = 0.0
        self.stranded[i] = True
        self.status[i] = Status.IDLE
        self.tgt_kind[i] = ActionKind.STAY

    def _on_task_done(self, t: float, k: int, version: int) -> None:
        if version != self._task_version[k] or self.task_exec[k] is None:
            return
        u, w = self.task_exec[k]  # type: ignore[misc]
        self.task_exec[k] = None
        self.task_done[k] = True
        self.counters.tasks_done += 1
        self.counters.weight_done += float(self.tweight[k])
        self.counters.completion_times.append(t)
        self.counters.completions.append((t, int(self.task_ids[k])))
        self.energy[u] = max(0.0, self.energy[u] - float(self.tcost[k]))
        for a in (u, w):
            self._release(a)
        for a in sorted(self.waiting_task[k]):  # the task is closed: waiting agents are free
            self._release(a)
        self.waiting_task[k].clear()

    def _on_charge_done(self, t: float, u: int, v: int, version: int) -> None:
        if version != self._version[u] or self.status[u] != Status.CHARGING:
            return
        y = self.tgt[u]
        self.counters.charging_events += 1
        self.counters.energy_charged += float(self.full[u]) - self.energy[u]
        self.energy[u] = float(self.full[u])
        self._release(u)
        self.status[v] = Status.WAITING  # the vehicle stays on duty at its point
        self.partner[v] = -1
        self.waiting_charge[y].add(v)
        self._match_charge(y, t)

    # ------------------------------------------------------------- mechanics
    def _release(self, i: int) -> None:
        self.status[i] = Status.IDLE
        self.tgt_kind[i] = ActionKind.STAY
        self.partner[i] = -1

    def _materialize(self, i: int, t: float) -> None:
        """Move agent ``i`` along its straight line to time ``t``; drain UAV energy."""
        dt = t - self._mt0[i]
        if dt <= 0:
            return
        k = self.tgt[i]
        if self.tgt_kind[i] == ActionKind.TASK:
            px, py = float(self.tx[k]), float(self.ty[k])
        else:
            px, py = float(self.cx[k]), float(self.cy[k])
        dx, dy = px - self.x[i], py - self.y[i]
        d = math.hypot(dx, dy)
        step = min(d, float(self.speed[i]) * dt)
        if self.kind[i] == _UAV:
            step = min(step, self.energy[i])
            self.energy[i] = max(0.0, self.energy[i] - step)
        if d > 0:
            self.x[i] += dx / d * step
            self.y[i] += dy / d * step
        self.moved[i] += step
        self._mt0[i] = t

    def _reach(self, i: int, t: float) -> None:
        self.status[i] = Status.WAITING
        self.arrived_at[i] = t
        k = self.tgt[i]
        if self.tgt_kind[i] == ActionKind.TASK:
            self.waiting_task[k].add(i)
            self._match_task(k, t)
        else:
            self.waiting_charge[k].add(i)
            self._match_charge(k, t)

    def _leave_queue(self, i: int) -> None:
        k = self.tgt[i]
        if self.tgt_kind[i] == ActionKind.TASK:
            self.waiting_task[k].discard(i)
        elif self.tgt_kind[i] == ActionKind.CHARGE:
            self.waiting_charge[k].discard(i)

    def _fcfs(self, members: Iterable[int]) -> list[int]:
        return sorted(members, key=lambda a: (self.arrived_at[a], int(self.ids[a])))

    def _match_task(self, k: int, t: float) -> None:
        if self.task_done[k] or self.task_exec[k] is not None:
            return
        cost = float(self.tcost[k])
        queue = self._fcfs(self.waiting_task[k])
        uavs = [a for a in queue if self.kind[a] == _UAV and self.energy[a] >= cost - EPS]
        workers = [a for a in queue if self.kind[a] == _WORKER]
        if not uavs or not workers:
            return
        u, w = uavs[0], workers[0]
        self.waiting_task[k] -= {u, w}
        self.task_exec[k] = (u, w)
        self._task_version[k] += 1
        for a, b in ((u, w), (w, u)):
            self.status[a] = Status.TASKING
            self.partner[a] = b
            self.work_start[a] = t
        self._push(t + cost / float(self.speed[u]), _P_DONE, "task_done", (k, self._task_version[k]))

    def _match_charge(self, y: int, t: float) -> None:
        queue = self._fcfs(self.waiting_charge[y])
        vehicles = [a for a in queue if self.kind[a] == _VEHICLE]
        uavs = [a for a in queue if self.kind[a] == _UAV and self.energy[a] < self.full[a] - EPS]
        for v, u in zip(vehicles, uavs, strict=False):
            self.waiting_charge[y] -= {u, v}
            for a, b in ((u, v), (v, u)):
                self.status[a] = Status.CHARGING
                self.partner[a] = b
                self.work_start[a] = t
            self._version[u] += 1
            dur = (float(self.full[u]) - self.energy[u]) / float(self.rate[v])
            self._push(t + dur, _P_DONE, "charge_done", (u, v, self._version[u]))

    def _abort_task(self, i: int, t: float) -> None:
        k = self.tgt[i]
        pair = self.task_exec[k]
        assert pair is not None
        u, w = pair
        self.task_exec[k] = None
        self._task_version[k] += 1
        self.counters.aborted_tasks += 1
        # the UAV flew part of the task: energy drains at its speed while working
        self.energy[u] = max(0.0, self.energy[u] - float(self.speed[u]) * (t - self.work_start[u]))
        other = w if i == u else u
        self.status[other] = Status.WAITING
        self.partner[other] = -1
        self.waiting_task[k].add(other)
        self._release(i)
        self._match_task(k, t)

    def _abort_charge(self, i: int, t: float) -> None:
        u, v = (i, self.partner[i]) if self.kind[i] == _UAV else (self.partner[i], i)
        y = self.tgt[u]
        self.counters.aborted_charges += 1
        added = min(float(self.full[u]) - self.energy[u], float(self.rate[v]) * (t - self.work_start[u]))
        self.energy[u] += added
        self.counters.energy_charged += added
        self._version[u] += 1
        other = v if i == u else u
        self.status[other] = Status.WAITING
        self.partner[other] = -1
        self.waiting_charge[y].add(other)
        self._release(i)
        self._match_charge(y, t)

    # ---------------------------------------------------------- epoch interface
    def busy(self, i: int) -> bool:
        return self.status[i] in BUSY

    def online_indices(self) -> list[int]:
        return [i for i in range(len(self.specs)) if self.online[i]]

    def positions(self) -> NDArray[np.float64]:
        return np.column_stack([np.asarray(self.x), np.asarray(self.y)])

    def open_tasks(self) -> NDArray[np.bool_]:
        executing = np.array([e is not None for e in self.task_exec], dtype=bool)
        return ~self.task_done & ~executing if len(executing) else self.task_done.copy()

    def views(self, epoch: int, indices: Sequence[int], *, sense_all: bool = False) -> list[EpochView]:
        """The view of each agent in ``indices`` at the current time (vectorized sensing).

        ``sense_all`` is for reference methods with global knowledge (docs/spec.md §3): every
        point is sensed whatever the radius.
        """
        if not indices:
            return []
        idx = np.asarray(indices, dtype=np.int64)
        pos = self.positions()[idx]
        rad = np.full(len(idx), np.inf) if sense_all else self.radius[idx]
        open_t = self.open_tasks()
        t_hits = _within(pos, rad, self.tx, self.ty, open_t if len(self.tx) else None)
        c_hits = _within(pos, rad, self.cx, self.cy, None)
        tasks = [SensedPoint(int(self.task_ids[k]), float(self.tx[k]), float(self.ty[k]),
                             float(self.tcost[k]), float(self.tweight[k]))
                 for k in range(len(self.tx))]
        charges = [SensedPoint(int(self.charge_ids[k]), float(self.cx[k]), float(self.cy[k]),
                               0.0, 1.0) for k in range(len(self.cx))]
        out = []
        for row, i in enumerate(indices):
            me = SelfState(
                id=int(self.ids[i]), kind=Kind(int(self.kind[i])), x=self.x[i], y=self.y[i],
                speed=float(self.speed[i]), radius=float(self.radius[i]),
                uptime=float(self.uptime[i]), downtime=float(self.downtime[i]),
                full_power=float(self.full[i]), power=self.energy[i],
                charge_rate=float(self.rate[i]), busy=self.busy(i))
            out.append(EpochView(
                epoch=epoch, t_min=self.now, me=me,
                tasks=tuple(tasks[k] for k in t_hits[row]),
                charges=tuple(charges[k] for k in c_hits[row])))
        return out

    def apply(self, commits: dict[int, Action],
              delays_min: dict[int, float] | None = None) -> None:
        """Set each committing agent's target (agent id -> action): at the current time,
        or ``delays_min[agent]`` minutes later (a decision that takes time in the world:
        until then the agent keeps its course, and the decision is applied by the same
        rules at that time; a later decision of the same agent replaces it).

        Busy, offline or stranded agents keep their state; an action that names a
        point of the wrong kind or an unknown point counts as invalid and means stay.
        """
        t = self.now
        for agent_id in sorted(commits):
            i = self.index_of.get(agent_id)
            if i is None:
                self.counters.invalid_commits += 1
                continue
            d = delays_min.get(agent_id, 0.0) if delays_min else 0.0
            if d > EPS:
                self._seq += 1
                self._pending[i] = (self._seq, commits[agent_id])
                self._push(t + d, _P_COMMIT, "commit", (i, self._seq))
                continue
            self._pending.pop(i, None)
            self._commit(i, commits[agent_id], t)

    def _commit(self, i: int, act: Action, t: float) -> None:
        """Agent ``i``'s decision takes effect at ``t`` (the rules of :meth:`apply`)."""
        if not self.online[i] or self.busy(i) or self.stranded[i]:
            return
        k = self._point_of(i, act)
        if k is None:  # a point of the wrong kind, or no such point
            self.counters.invalid_commits += 1
            act, k = Action.stay(), -1
        self._retarget(i, act.kind, k, t)

    def _point_of(self, i: int, act: Action) -> int | None:
        """The point index ``act`` names for agent ``i`` (-1 for stay); None if invalid."""
        if act.kind == ActionKind.STAY:
            return -1
        if act.kind == ActionKind.TASK and self.kind[i] != _VEHICLE:
            return self.task_index.get(act.point)
        if act.kind == ActionKind.CHARGE and self.kind[i] != _WORKER:
            return self.charge_index.get(act.point)
        return None

    def _retarget(self, i: int, kind: ActionKind, k: int, t: float) -> None:
        same = kind == self.tgt_kind[i] and k == self.tgt[i]
        if same and self.status[i] in (Status.WAITING, Status.MOVING):
            return  # keep the place in the queue / the flight
        if self.status[i] == Status.MOVING:
            self._materialize(i, t)
        if self.status[i] == Status.WAITING:
            self._leave_queue(i)
        self._version[i] += 1
        self.tgt_kind[i], self.tgt[i] = kind, k
        self.arrived_at[i] = math.inf
        if kind == ActionKind.STAY:
            self.status[i] = Status.IDLE
            return
        if kind == ActionKind.TASK:
            px, py = float(self.tx[k]), float(self.ty[k])
            if self.task_done[k]:
                self.status[i] = Status.IDLE
                self.tgt_kind[i] = ActionKind.STAY
                return
        else:
            px, py = float(self.cx[k]), float(self.cy[k])
        d = math.hypot(px - self.x[i], py - self.y[i])
        if d <= EPS:
            self.x[i], self.y[i] = px, py
            self._reach(i, t)
            return
        self.status[i] = Status.MOVING
        self._mt0[i] = t
        v = float(self.speed[i])
        if self.kind[i] == _UAV and d > self.energy[i] + EPS:
            self._push(t + self.energy[i] / v, _P_ARRIVE, "strand", (i, self._version[i]))
        else:
            self._push(t + d / v, _P_ARRIVE, "arrive", (i, self._version[i]))

    # ----------------------------------------------------------------- metrics
    def target(self, i: int) -> str:
        """Agent index ``i``'s current target as trajectory.csv writes it: ``task:ID``,
        ``charge:ID``, or ``""`` (none: staying, or its last target served or gone)."""
        k = self.tgt[i]
        if k < 0 or self.tgt_kind[i] == ActionKind.STAY:
            return ""
        if self.tgt_kind[i] == ActionKind.TASK:
            return f"task:{int(self.task_ids[k])}"
        return f"charge:{int(self.charge_ids[k])}"

    def snapshot(self) -> list[tuple[int, int, float, float, float, bool, int]]:
        """(id, kind, x, y, energy, online, status) of every agent, for trajectory logs."""
        return [(int(self.ids[i]), int(self.kind[i]), self.x[i], self.y[i], self.energy[i],
                 self.online[i], int(self.status[i])) for i in range(len(self.specs))]


#: positions x points up to which :func:`_within` tests every pair at once (no k-d tree,
#: and no import of SciPy's spatial package, for a swarm of a few hundred agents)
DENSE_PAIRS = 250_000


def _within(pos: NDArray[np.float64], rad: NDArray[np.float64], px: NDArray[np.float64],
            py: NDArray[np.float64], keep: NDArray[np.bool_] | None) -> list[list[int]]:
    """For each position, the indices (ascending) of the points within its radius, among
    those ``keep`` allows. The test is ``hypot(dx, dy) <= r``, as everywhere else: on every
    pair at once for a small swarm, else on the candidates a k-d tree finds (a hair wider
    than the radius); the result is the same either way."""
    n = len(pos)
    if not len(px) or not n:
        return [[] for _ in range(n)]
    if not np.isfinite(rad).all():  # global sensing: every point
        allowed = np.flatnonzero(keep) if keep is not None else np.arange(len(px))
        return [allowed.tolist()] * n
    if n * len(px) <= DENSE_PAIRS:
        return _within_dense(pos, rad, px, py, keep)
    return _within_tree(pos, rad, px, py, keep)


def _within_dense(pos: NDArray[np.float64], rad: NDArray[np.float64], px: NDArray[np.float64],
                  py: NDArray[np.float64], keep: NDArray[np.bool_] | None) -> list[list[int]]:
    d = np.hypot(pos[:, 0, None] - px[None, :], pos[:, 1, None] - py[None, :])
    ok = d <= rad[:, None]
    if keep is not None:
        ok &= keep[None, :]
    return [np.flatnonzero(row).tolist() for row in ok]


def _within_tree(pos: NDArray[np.float64], rad: NDArray[np.float64], px: NDArray[np.float64],
                 py: NDArray[np.float64], keep: NDArray[np.bool_] | None) -> list[list[int]]:
    from scipy.spatial import cKDTree

    tree = cKDTree(np.column_stack([px, py]))
    cand = tree.query_ball_point(pos, r=rad * (1 + 1e-9) + 1e-12)
    out: list[list[int]] = []
    for row, ks in enumerate(cand):
        if not ks:
            out.append([])
            continue
        k = np.sort(np.asarray(ks, dtype=np.int64))
        d = np.hypot(pos[row, 0] - px[k], pos[row, 1] - py[k])
        ok = d <= rad[row]
        if keep is not None:
            ok &= keep[k]
        out.append(k[ok].tolist())
    return out
