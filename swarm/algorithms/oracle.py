"""``oracle``: the myopic centralized planner (global knowledge, per epoch), by a MILP (HiGHS).

Registered as ``oracle`` for compatibility; it is **not** a ceiling. Each epoch it
solves that epoch's assignment exactly, blind to agents not yet online and to
later epochs, so decentralized methods can beat it; the sound ceiling of a run
is :mod:`swarm.analysis.bounds` (and on small instances the exact optimum of
:mod:`swarm.analysis.exact`). A reference method with global knowledge (docs/spec.md
§3, §7). It runs inside the per-agent interface: every agent broadcasts its beacon, every online agent
hears every beacon (``Knowledge.GLOBAL``) and senses every open task and every
charge point, so every agent builds the *same* :class:`Problem`, solves it with
``scipy.optimize.milp`` (HiGHS branch and cut, an established exact solver) and
commits its own part. Solutions are memoized per process in a module-level
cache keyed by a hash of the problem (a pure function of its inputs), so a
process solves each epoch once however many agents it hosts.

The epoch problem (docs/baselines.md, "The oracle"), over the free online
agents at the epoch start:

* a *task triple* (u, w, k) -- UAV u, worker w, open task k -- is a candidate
  iff u satisfies constraint 7 for k (reach k, fly its cost, still reach the
  nearest charge point) and the task, started when the later of the two
  arrives and lasting ``cost / uRge``, finishes no later than both downtimes.
  LimitTime is not used: the agents do not know it either;
* a *charge triple* (u, v, c) -- UAV u, vehicle v, charge point c -- is a
  candidate iff u can reach c (constraint 6), u has a deficit, and the later of
  the two arrivals comes before both downtimes;
* choose a set of candidates, each agent and each task in at most one, that
  maximizes, lexicographically by construction of the weights,
  (1) the number of task triples, then (2) the energy ``Fullpower - uPow``
  (Eq. 24) of the UAVs sent to charge, with (3) a small preference for
  earlier task completion (and earlier charging);
* agents in no chosen triple stay.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Algorithm, Knowledge, Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import EpochView, Kind, SensedPoint
from swarm.algorithms.common import beacon_of, neighbour_table

EPS_T = 1e-6  # minutes of slack kept before a downtime (float safety)
#: weight of the whole charge term (< 1/2 of one task) and of the whole time term (< 1/4)
CHARGE_SHARE, TIME_SHARE = 0.5, 0.25
#: UAV speed assumed for a task's duration when no UAV is online (as HoasParams.nominal_uav_speed)
NOMINAL_UAV_SPEED = 1.0


class OracleParams(Params):
    time_limit_s: Annotated[float, Field(gt=0)] = Field(
        60.0, description="HiGHS time limit per epoch; the best solution found is used if hit")
    limit_time: Annotated[float, Field(gt=0)] | None = Field(
        None, description="the run's LimitTime, minutes, if the planner is told it (it should be: "
                          "work finishing later does not count); None: LimitTime-agnostic")


@dataclass(frozen=True)
class Problem:
    """Everything the epoch's optimum depends on (identical at every agent)."""

    t: float
    agents: tuple[Beacon, ...]  # free online agents, by id
    tasks: tuple[SensedPoint, ...]  # open task points, by id
    charges: tuple[SensedPoint, ...]  # charge points, by id
    limit_time: float | None = None  # the mission's end if the planner knows it

    def key(self) -> str:
        """A hash of the inputs (``repr`` of floats round-trips exactly)."""
        return hashlib.sha256(repr(self).encode()).hexdigest()


@dataclass(frozen=True)
class Solution:
    actions: Mapping[int, Action]  # agent id -> action, for agents in a chosen triple
    task_triples: tuple[tuple[int, int, int], ...]  # (uav, worker, task id)
    charge_triples: tuple[tuple[int, int, int], ...]  # (uav, vehicle, charge id)
    objective: float
    status: int  # scipy milp status (0: optimal)
    staged: tuple[int, ...] = ()  # agents sent to a point by the positioning stage

    def action(self, agent: int) -> Action:
        return self.actions.get(agent, Action.stay())


def _xy(items: Sequence[Beacon] | Sequence[SensedPoint]) -> NDArray[np.float64]:
    return np.array([(a.x, a.y) for a in items], dtype=np.float64).reshape(-1, 2)


def _dist(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])


@dataclass(frozen=True)
class Candidates:
    """The candidate triples with their objective coefficients (to maximize)."""

    kind: NDArray[np.int8]  # 0 task triple, 1 charge triple
    uav: NDArray[np.int64]  # index into the UAV list
    partner: NDArray[np.int64]  # index into the worker (task) or vehicle (charge) list
    point: NDArray[np.int64]  # index into tasks or charges
    value: NDArray[np.float64]


def candidates(pb: Problem) -> tuple[Candidates, list[Beacon], list[Beacon], list[Beacon]]:
    """Feasible triples (vectorized) and their lexicographic objective weights."""
    uavs = [b for b in pb.agents if b.kind == Kind.UAV]
    workers = [b for b in pb.agents if b.kind == Kind.WORKER]
    vehicles = [b for b in pb.agents if b.kind == Kind.VEHICLE]
    t = pb.t
    up = np.array([b.power for b in uavs])
    us = np.array([b.speed for b in uavs])
    ud = np.array([b.downtime for b in uavs])
    uf = np.array([b.full_power for b in uavs])
    uxy, wxy, vxy = _xy(uavs), _xy(workers), _xy(vehicles)
    txy, cxy = _xy(pb.tasks), _xy(pb.charges)
    cost = np.array([p.cost for p in pb.tasks])

    # task triples (u, w, k)
    back = _dist(txy, cxy).min(axis=1) if len(pb.charges) else np.full(len(pb.tasks), np.inf)
    d_uk = _dist(uxy, txy)
    ok_uk = d_uk + cost[None, :] + back[None, :] <= up[:, None] + 1e-9  # constraint 7
    arr_uk = t + d_uk / us[:, None] if len(uavs) else d_uk
    dur_uk = cost[None, :] / us[:, None] if len(uavs) else d_uk
    ws = np.array([b.speed for b in workers])
    wd = np.array([b.downtime for b in workers])
    arr_wk = t + _dist(wxy, txy) / ws[:, None] if len(workers) else _dist(wxy, txy)
    finish = np.maximum(arr_uk[:, None, :], arr_wk[None, :, :]) + dur_uk[:, None, :]
    ok = ok_uk[:, None, :] & (finish <= np.minimum(ud[:, None, None], wd[None, :, None]) - EPS_T)
    if pb.limit_time is not None:  # work that would finish after LimitTime does not count
        ok &= finish <= pb.limit_time - EPS_T
    tu, tw, tk = np.nonzero(ok)
    t_fin = finish[tu, tw, tk] - t

    # charge triples (u, v, c)
    d_uc = _dist(uxy, cxy)
    deficit = uf - up
    vs = np.array([b.speed for b in vehicles])
    vd = np.array([b.downtime for b in vehicles])
    vr = np.array([b.charge_rate for b in vehicles])
    arr_uc = t + d_uc / us[:, None] if len(uavs) else d_uc
    arr_vc = t + _dist(vxy, cxy) / vs[:, None] if len(vehicles) else _dist(vxy, cxy)
    start = np.maximum(arr_uc[:, None, :], arr_vc[None, :, :])
    okc = ((d_uc <= up[:, None] + 1e-9)[:, None, :]  # constraint 6
           & (deficit > 1e-9)[:, None, None]
           & (start < np.minimum(ud[:, None, None], vd[None, :, None]) - EPS_T))
    if pb.limit_time is not None:
        okc &= start < pb.limit_time - EPS_T
    cu, cv, cc = np.nonzero(okc)
    c_end = start[cu, cv, cc] + (uf[cu] - up[cu] + d_uc[cu, cc]) / vr[cv] - t

    # weights: one task > every charge term together (< CHARGE_SHARE) + every time term (< TIME_SHARE)
    horizon = float(max(t_fin.max(initial=0.0), c_end.max(initial=0.0))) + 1.0
    n_max = min(len(uavs), len(workers) + len(vehicles)) + 1
    gamma = TIME_SHARE / n_max
    beta = CHARGE_SHARE / (float(deficit.sum(initial=0.0)) + 1.0)
    value = np.concatenate([1.0 - gamma * t_fin / horizon,
                            beta * deficit[cu] - 0.1 * gamma * c_end / horizon])
    cands = Candidates(
        kind=np.concatenate([np.zeros(len(tu), np.int8), np.ones(len(cu), np.int8)]),
        uav=np.concatenate([tu, cu]).astype(np.int64),
        partner=np.concatenate([tw, cv]).astype(np.int64),
        point=np.concatenate([tk, cc]).astype(np.int64),
        value=value)
    return cands, uavs, workers, vehicles


def _solve(pb: Problem, time_limit_s: float) -> Solution:
    cands, uavs, workers, vehicles = candidates(pb)
    n = len(cands.value)
    if n == 0:
        actions: dict[int, Action] = {}
        staged = _stage(pb, workers, vehicles, actions, time_limit_s)
        return Solution(actions, (), (), 0.0, 0, staged)
    from scipy.optimize import Bounds, LinearConstraint, milp  # here: hosts start without it
    from scipy.sparse import coo_matrix

    nu, nw, nv, nk = len(uavs), len(workers), len(vehicles), len(pb.tasks)
    col = np.arange(n)
    is_task = cands.kind == 0
    # rows: UAVs | workers | vehicles | tasks; every row "at most one"
    rows = [cands.uav,
            np.where(is_task, nu + cands.partner, nu + nw + cands.partner),
            nu + nw + nv + cands.point[is_task]]
    cols = [col, col, col[is_task]]
    a = coo_matrix((np.ones(sum(len(r) for r in rows)), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(nu + nw + nv + nk, n)).tocsr()
    res = milp(-cands.value, integrality=np.ones(n), bounds=Bounds(0, 1),
               constraints=LinearConstraint(a, -np.inf, 1),
               options={"time_limit": time_limit_s, "mip_rel_gap": 1e-9})
    if res.x is None:
        return Solution({}, (), (), 0.0, int(res.status))
    chosen = np.flatnonzero(res.x > 0.5)
    actions = {}
    tt: list[tuple[int, int, int]] = []
    ct: list[tuple[int, int, int]] = []
    for j in chosen:
        u = uavs[cands.uav[j]].id
        if cands.kind[j] == 0:
            p, k = workers[cands.partner[j]].id, pb.tasks[cands.point[j]].id
            actions[u] = actions[p] = Action.task(k)
            tt.append((u, p, k))
        else:
            p, k = vehicles[cands.partner[j]].id, pb.charges[cands.point[j]].id
            actions[u] = actions[p] = Action.charge(k)
            ct.append((u, p, k))
    staged = _stage(pb, workers, vehicles, actions, time_limit_s)
    return Solution(actions, tuple(sorted(tt)), tuple(sorted(ct)), float(-res.fun), int(res.status),
                    staged)


def _assign(value: NDArray[np.float64], ok: NDArray[np.bool_], time_limit_s: float) -> list[tuple[int, int]]:
    """Max-value one-to-one assignment of rows to columns over the ``ok`` pairs (MILP)."""
    r, c = np.nonzero(ok)
    n = len(r)
    if n == 0:
        return []
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import coo_matrix

    nr, nc = ok.shape
    col = np.arange(n)
    a = coo_matrix((np.ones(2 * n), (np.concatenate([r, nr + c]), np.concatenate([col, col]))),
                   shape=(nr + nc, n)).tocsr()
    res = milp(-value[r, c], integrality=np.ones(n), bounds=Bounds(0, 1),
               constraints=LinearConstraint(a, -np.inf, 1),
               options={"time_limit": time_limit_s, "mip_rel_gap": 1e-9})
    if res.x is None:
        return []
    return [(int(r[j]), int(c[j])) for j in np.flatnonzero(res.x > 0.5)]


def _stage(pb: Problem, workers: list[Beacon], vehicles: list[Beacon], actions: dict[int, Action],
           time_limit_s: float) -> tuple[int, ...]:
    """Stage 2, positioning: free workers walk to distinct open tasks no triple took (most
    workers placed, then least walking), free vehicles drive to distinct charge points no
    chosen vehicle holds; only points within the agent's online window (as in the local
    action sets). Adds to ``actions``; returns the staged agents' ids."""
    staged: list[int] = []
    uav_speed = max((b.speed for b in pb.agents if b.kind == Kind.UAV), default=NOMINAL_UAV_SPEED)
    taken_tasks = {a.point for a in actions.values() if a.kind == ActionKind.TASK}
    taken_charges = {a.point for a in actions.values() if a.kind == ActionKind.CHARGE}
    for agents, points, taken, make in ((workers, pb.tasks, taken_tasks, Action.task),
                                        (vehicles, pb.charges, taken_charges, Action.charge)):
        free = [b for b in agents if b.id not in actions]
        pts = [p for p in points if p.id not in taken]
        if not free or not pts:
            continue
        d = _dist(_xy(free), _xy(pts))
        spd = np.array([b.speed for b in free])[:, None]
        down = np.array([b.downtime for b in free])[:, None]
        # the online-window rule of the local action sets (common.worker_task_ok, reach_ok):
        # a worker must also stay through the task's execution at the fastest UAV's speed
        stay = np.array([p.cost for p in pts])[None, :] / uav_speed
        ok = pb.t + d / spd + stay < down - EPS_T
        value = 1.0 - 0.5 * d / (float(d.max()) + 1.0)
        for i, k in _assign(value, ok, time_limit_s):
            actions[free[i].id] = make(pts[k].id)
            staged.append(free[i].id)
    return tuple(sorted(staged))


_CACHE: OrderedDict[str, Solution] = OrderedDict()
_CACHE_SIZE = 64
stats = {"solves": 0, "hits": 0}


def solve(pb: Problem, time_limit_s: float = 60.0) -> Solution:
    """The optimum of ``pb``, memoized: a pure function of the problem (and the time limit)."""
    key = f"{pb.key()}:{time_limit_s!r}"
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        stats["hits"] += 1
        return hit
    sol = _solve(pb, time_limit_s)
    stats["solves"] += 1
    _CACHE[key] = sol
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return sol


def problem_of(view: EpochView, inbox: Sequence[Received],
               limit_time: float | None = None) -> Problem:
    """The epoch problem as this agent sees it: its own state plus every beacon it heard."""
    table = neighbour_table(view.me.id, inbox)
    agents = sorted([*table.values(), beacon_of(view.me)], key=lambda b: b.id)
    return Problem(t=view.t_min, agents=tuple(agents),
                   tasks=tuple(sorted(view.tasks, key=lambda p: p.id)),
                   charges=tuple(sorted(view.charges, key=lambda p: p.id)),
                   limit_time=limit_time)


@register
class Oracle(Algorithm):
    """Myopic centralized planner: beacon; every agent solves the same epoch MILP, commits its part."""

    name: ClassVar[str] = "oracle"
    params_type: ClassVar[type[Params]] = OracleParams
    messages: ClassVar[tuple[type, ...]] = (Beacon,)
    knowledge: ClassVar[Knowledge] = Knowledge.GLOBAL

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        super().__init__(agent_id, params, seed)
        assert isinstance(params, OracleParams)
        self.p: OracleParams = params
        self.rounds = 0
        self._view: EpochView | None = None
        self._done = False

    def on_epoch_start(self, view: EpochView) -> Step:
        self._view = view
        self._done = view.me.busy
        if view.me.busy:  # busy agents take no new decision (docs/spec.md §2)
            return Step(send=beacon_of(view.me), commit=Action.stay(), expect=frozenset())
        return Step(send=beacon_of(view.me))

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        view = self._view
        assert view is not None, "on_phase before on_epoch_start"
        if self._done:
            return Step(expect=frozenset(), standing=1)
        self._done = True
        self.rounds = 1
        sol = solve(problem_of(view, inbox, self.p.limit_time), self.p.time_limit_s)
        # committed and silent for the rest of the epoch: it stands
        return Step(commit=sol.action(view.me.id), expect=frozenset(), standing=1)
