"""A sound upper bound on the tasks any schedule of the world can complete.

This is an analysis tool on the world side (global knowledge of the whole
scenario, every agent's window, every point), not an algorithm. It relaxes the
whole-horizon scheduling problem of :class:`swarm.world.World` to a mixed-integer
program whose optimum every feasible run satisfies; the argument, constraint by
constraint, is in docs/bounds.md. In short:

* a task counts only if one UAV ``u`` and one worker ``w`` are both at it and it
  finishes (``cost / speed_u`` minutes after the later arrival) by both
  downtimes and LimitTime; the earliest arrival of an agent is its first epoch
  start while online plus the straight-line trip from its start position; ``u``
  needs ``cost`` km left on arrival, and its energy there is at most what it had
  at its last charge point or start minus the straight distance since;
* each task is done at most once (``task_once``);
* a worker's tasks and the trips between them fit in its window
  (``worker_time``), the trip into a task being at least the distance from the
  nearest other place it could come from (its start or another task it could
  do);
* a UAV's tasks, trips and charging time fit in its window (``uav_time``);
* a UAV's energy spent on trips and tasks is at most its initial energy plus
  what vehicles charged into it (``uav_energy``);
* what vehicles charge is at most their rate times the time they can be at a
  charge point (``vehicle_energy``), and per UAV at most what the vehicles whose
  windows overlap its own can deliver (variable bounds).

The program is solved with HiGHS (:func:`scipy.optimize.milp`) with the task
assignment integral; if that does not finish in its time limit, the LP
relaxation (or the solver's dual bound) is used, which is still a bound.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, linprog, milp

from swarm.agent.views import Kind
from swarm.limits import MAX_SOLVE_S, epoch_times
from swarm.world import WorldSetup

#: the formulation's version: cached bounds (``bounds.json`` of a grid) of another
#: version are solved again
BOUND_VERSION = 3
#: slack in every feasibility test and on every right-hand side, in the direction
#: that admits more schedules (the world compares times and energies with 1e-9)
TOL = 1e-6
#: seconds for the LP relaxation (past it only the count of reachable tasks is used)
LP_TIME_LIMIT_S = 120.0
#: above this many triples the LP is not tried (minutes on 2 cores): the count of
#: reachable tasks is the bound
MAX_TRIPLES = 60_000
#: above this many (triple, finish epoch) columns the decision-grid rows are left out
#: (the bound stays sound, only looser); Random_1 at LimitTime 180 has about 72,000
MAX_EPOCH_COLUMNS = 400_000
#: route arcs kept explicitly per task: from its nearest possible predecessors; the
#: others share one arc (see docs/bounds.md)
NEAREST = 4
#: in the paths in time, explicit arcs per task to its nearest others; the rest share a
#: hub per departure epoch (see docs/bounds.md)
PATH_NEAREST = 6
#: above this many columns in all, the paths in time are left out (their LP takes minutes:
#: Random_1 at LimitTime 120 has about 150,000); the bound stays sound, only looser
MAX_PATH_COLUMNS = 40_000


def first_decision(uptime: float, downtime: float, times: list[float]) -> float:
    """The first epoch start at which an agent with this window is online (inf: never).

    Before it an agent has no target: it stays where it starts.
    """
    for t in times:
        if uptime <= t + TOL and t < downtime + TOL:
            return t
    return math.inf


@dataclass
class Bound:
    """The bound and the pieces it is made of."""

    n_tasks: int
    total_weight: float
    upper_bound_tasks: float  # tasks (an integer unless only the LP could be solved)
    upper_bound: float  # fraction of tasks
    upper_bound_weighted: float  # fraction of the total weight
    reachable_tasks: int  # tasks with at least one feasible (UAV, worker) pair
    lp_value: float  # LP relaxation, tasks
    milp_value: float | None  # integral optimum of the relaxation, tasks (None: not solved)
    milp_status: str
    triples: int
    binding: dict[str, int] = field(default_factory=dict)  # tight rows at the LP optimum
    limit_time: float = 0.0
    interval: float = 0.0
    epoch_columns: int = 0  # size of the decision-grid part (0: not used)
    path_columns: int = 0  # size of the paths-in-time part (0: not used)

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready summary."""
        return {
            "upper_bound": self.upper_bound, "upper_bound_weighted": self.upper_bound_weighted,
            "upper_bound_tasks": self.upper_bound_tasks, "n_tasks": self.n_tasks,
            "total_weight": self.total_weight, "reachable_tasks": self.reachable_tasks,
            "lp_value": self.lp_value, "milp_value": self.milp_value,
            "milp_status": self.milp_status, "triples": self.triples,
            "binding": self.binding, "limit_time": self.limit_time, "interval": self.interval,
            "epoch_columns": self.epoch_columns, "path_columns": self.path_columns,
        }


@dataclass
class _Model:
    c: NDArray[np.float64]  # objective (to maximize)
    a: sparse.csr_matrix
    lb: NDArray[np.float64]  # row bounds
    ub: NDArray[np.float64]
    rows: list[str]  # constraint family of every row
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    integral: NDArray[np.int64]
    n_triples: int
    reachable: int
    epoch_columns: int = 0  # (triple, finish epoch) columns; 0: no decision-grid rows
    #: per triple (UAV id, worker id, task index), and per decision-grid column (triple,
    #: slot, column): what a solution's columns mean (the hindsight planner reads them)
    triple_ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros((0, 3), np.int64))
    grid: tuple[NDArray[np.int64], ...] = ()
    path_columns: int = 0  # arc and stock columns of the paths in time; 0: none


def _build(setup: WorldSetup, limit_time: float, interval: float,
           weights: NDArray[np.float64], routes: bool = False,
           epochs: bool = False, paths: bool = False,
           path_nearest: int | None = None, max_columns: float = math.inf) -> _Model:
    times = epoch_times(interval, limit_time)
    ag = sorted(setup.agents, key=lambda a: a.id)
    first = np.array([first_decision(a.uptime, a.downtime, times) for a in ag])
    end = np.array([min(a.downtime, limit_time) for a in ag])
    active = np.isfinite(first) & (end > first)
    uavs = [i for i, a in enumerate(ag) if a.kind == Kind.UAV and active[i] and a.speed > 0]
    workers = [i for i, a in enumerate(ag) if a.kind == Kind.WORKER and active[i] and a.speed > 0]
    vehicles = [i for i, a in enumerate(ag) if a.kind == Kind.VEHICLE and active[i]
                and a.speed > 0 and a.charge_rate > 0]
    tx = np.array([t.x for t in setup.tasks])
    ty = np.array([t.y for t in setup.tasks])
    cost = np.array([t.cost for t in setup.tasks])
    cx = np.array([c.x for c in setup.charges])
    cy = np.array([c.y for c in setup.charges])
    nt, nu, nw = len(tx), len(uavs), len(workers)
    can_charge = bool(len(cx)) and bool(vehicles)

    def pos(idx: list[int]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return np.array([ag[i].x for i in idx]), np.array([ag[i].y for i in idx])

    ux, uy = pos(uavs)
    wx, wy = pos(workers)
    us = np.array([ag[i].speed for i in uavs])
    ws = np.array([ag[i].speed for i in workers])
    upow = np.array([ag[i].power for i in uavs])
    ufull = np.array([ag[i].full_power for i in uavs])
    du = np.hypot(ux[:, None] - tx[None, :], uy[:, None] - ty[None, :])  # (nu, nt)
    dw = np.hypot(wx[:, None] - tx[None, :], wy[:, None] - ty[None, :])  # (nw, nt)
    dct = (np.hypot(cx[:, None] - tx[None, :], cy[:, None] - ty[None, :]).min(axis=0)
           if len(cx) else np.full(nt, np.inf))  # nearest charge point of each task
    arr_u = first[uavs][:, None] + du / us[:, None]
    arr_w = first[workers][:, None] + dw / ws[:, None]
    dur = cost[None, :] / us[:, None]  # (nu, nt): a task lasts cost / speed of its UAV
    # energy on arrival is at most what it had at its start or at a charge point, minus
    # the straight distance since
    e_arr = upow[:, None] - du
    if can_charge:
        e_arr = np.maximum(e_arr, ufull[:, None] - dct[None, :])
    uav_ok = e_arr + TOL >= cost[None, :]  # (nu, nt)
    # (u, w, j): the later arrival plus the duration ends by both windows' ends
    start = np.maximum(arr_u[:, None, :], arr_w[None, :, :])  # (nu, nw, nt)
    fin = start + dur[:, None, :]
    ok = (fin <= np.minimum(end[uavs][:, None, None], end[workers][None, :, None]) + TOL)
    ok &= uav_ok[:, None, :]
    iu, iw, ij = np.nonzero(ok)
    ntr = len(iu)
    reachable = len(np.unique(ij))

    dtt = np.hypot(tx[:, None] - tx[None, :], ty[:, None] - ty[None, :]) if nt else np.zeros((0, 0))
    u_end, w_end = end[uavs], end[workers]
    pair_end = np.minimum(u_end[:, None], w_end[None, :])  # (nu, nw)

    # columns: p (one per triple), then route arcs and charged energies, allocated below
    ncol = ntr
    lb: list[float] = []
    ub: list[float] = []
    rows: list[str] = []
    ri: list[NDArray[np.int64]] = []
    ci: list[NDArray[np.int64]] = []
    data: list[NDArray[np.float64]] = []

    cap = math.inf  # more columns than this raise _TooLarge (the paths in time set it)

    def cols(n: int) -> NDArray[np.int64]:
        nonlocal ncol
        ncol += n
        if ncol > cap:
            raise _TooLarge
        return np.arange(ncol - n, ncol, dtype=np.int64)

    def row(family: str, col: NDArray[np.int64], val: NDArray[np.float64], lo: float,
            hi: float) -> None:
        ri.append(np.full(len(col), len(ub), dtype=np.int64))
        ci.append(np.asarray(col, dtype=np.int64))
        data.append(np.asarray(val, dtype=float))
        lb.append(lo)
        ub.append(hi)
        rows.append(family)

    tri = np.arange(ntr, dtype=np.int64)
    for j in np.unique(ij):
        row("task_once", tri[ij == j], np.ones(int((ij == j).sum())), -np.inf, 1.0)

    def arcs(family: str, t_of: NDArray[np.int64], d0: NDArray[np.float64], speed: float,
               ef: NDArray[np.float64], ls: NDArray[np.float64],
               via: NDArray[np.float64] | None) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Arcs of one agent's route (start or a task -> a task; a UAV also charge -> task).

        Every task the agent completes has one predecessor: its start, the task it
        completed last, or (a UAV) a charge point visited since; each task and the
        start precede at most one task. Returns the arc columns and their lengths, km.
        """
        f = np.unique(ij[t_of])
        a_cols: list[NDArray[np.int64]] = []
        a_len: list[NDArray[np.float64]] = []
        in_c: dict[int, list[NDArray[np.int64]]] = {int(j): [] for j in f}
        out_c: dict[int, list[NDArray[np.int64]]] = {int(j): [] for j in f}
        s_cols = cols(len(f))
        a_cols.append(s_cols)
        a_len.append(d0[f])
        for k, cc in zip(f, s_cols, strict=True):
            in_c[int(k)].append(np.array([cc]))
        if via is not None:
            v_cols = cols(len(f))
            a_cols.append(v_cols)
            a_len.append(via[f])
            for k, cc in zip(f, v_cols, strict=True):
                in_c[int(k)].append(np.array([cc]))
        # k -> j only if j can still start after k's earliest finish and the trip
        feas = (f[:, None] != f[None, :]) & (
            ef[f][:, None] + dtt[np.ix_(f, f)] / speed <= ls[f][None, :] + TOL)  # (k, j)
        for jj, j in enumerate(f):
            preds = f[feas[:, jj]]
            if not len(preds):
                continue
            order = np.argsort(dtt[preds, j], kind="stable")
            near, far = preds[order[:NEAREST]], preds[order[NEAREST:]]
            cc = cols(len(near))
            a_cols.append(cc)
            a_len.append(dtt[near, j])
            in_c[int(j)].append(cc)
            for k, c1 in zip(near, cc, strict=True):
                out_c[int(k)].append(np.array([c1]))
            if len(far):
                # every farther predecessor, merged into one arc without its out-degree
                # limit: a relaxation of their separate arcs
                c1 = cols(1)
                a_cols.append(c1)
                a_len.append(np.array([dtt[far[0], j]]))
                in_c[int(j)].append(c1)
        row(f"{family}_start", s_cols, np.ones(len(s_cols)), -np.inf, 1.0)
        for k in f:
            mine = t_of[ij[t_of] == k]
            inn = np.concatenate(in_c[int(k)])
            row(f"{family}_in", np.concatenate([inn, mine]),
                np.concatenate([np.ones(len(inn)), -np.ones(len(mine))]), 0.0, 0.0)
            if out_c[int(k)]:
                out = np.concatenate(out_c[int(k)])
                row(f"{family}_out", np.concatenate([out, mine]),
                    np.concatenate([np.ones(len(out)), -np.ones(len(mine))]), -np.inf, 0.0)
        return np.concatenate(a_cols), np.concatenate(a_len)

    def trip(d0: NDArray[np.float64], can: NDArray[np.bool_],
             extra: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """Per (agent, task): the shortest trip into the task from anywhere the agent could
        come from (its start, another task it could do, a UAV also a charge point), km."""
        dmask = dtt.copy()
        np.fill_diagonal(dmask, np.inf)
        out = d0.copy()
        for a in range(d0.shape[0]):
            if can[a].any():
                out[a] = np.minimum(out[a], dmask[can[a]].min(axis=0))
            if extra is not None:
                out[a] = np.minimum(out[a], extra)
        return out

    trip_u = trip(du, ok.any(axis=1), dct if can_charge else None)  # (nu, nt) km
    trip_w = trip(dw, ok.any(axis=0), None)  # (nw, nt) km
    fin_ok = np.where(ok, fin, np.inf)
    ls_all = np.where(ok, pair_end[:, :, None] - dur[:, None, :], -np.inf)
    for a in range(nw):
        t_of = tri[iw == a]
        if not len(t_of):
            continue
        if routes:
            ac, al = arcs("worker", t_of, dw[a], float(ws[a]), fin_ok[:, a, :].min(axis=0),
                          ls_all[:, a, :].max(axis=0), None)
        else:  # each task's trip in its own coefficient
            ac, al = np.zeros(0, dtype=np.int64), np.zeros(0)
        row("worker_time", np.concatenate([t_of, ac]),
            np.concatenate([dur[iu[t_of], ij[t_of]]
                            + (0.0 if routes else trip_w[a, ij[t_of]] / ws[a]), al / ws[a]]),
            -np.inf,
            float(w_end[a] - first[workers[a]]) + TOL)

    rmax = max((ag[v].charge_rate for v in vehicles), default=0.0)
    q_cols = cols(nu) if can_charge else np.zeros(0, dtype=np.int64)
    qhi = np.zeros(nu)
    if can_charge:
        vx, vy = pos(vehicles)
        dvc = np.hypot(vx[:, None] - cx[None, :], vy[:, None] - cy[None, :])  # (nv, nc)
        duc = np.hypot(ux[:, None] - cx[None, :], uy[:, None] - cy[None, :])  # (nu, nc)
        v_at = first[vehicles][:, None] + dvc / np.array([ag[v].speed for v in vehicles])[:, None]
        u_at = first[uavs][:, None] + duc / us[:, None]
        rates = np.array([ag[v].charge_rate for v in vehicles])
        v_on = np.maximum(0.0, end[vehicles] - v_at.min(axis=1))
        row("vehicle_energy", q_cols, np.ones(nu), -np.inf, float(rates @ v_on) + TOL)
        for a in range(nu):
            # a session of u with v starts once both are at the same charge point
            start_uv = np.maximum(u_at[a][None, :], v_at).min(axis=1)  # (nv,)
            overlap = np.maximum(0.0, np.minimum(u_end[a], end[vehicles]) - start_uv)
            qhi[a] = float(rates @ overlap) + TOL
    for a in range(nu):
        t_of = tri[iu == a]
        q = q_cols[a:a + 1] if can_charge else np.zeros(0, dtype=np.int64)
        if len(t_of) and routes:
            ac, al = arcs("uav", t_of, du[a], float(us[a]), fin_ok[a].min(axis=0),
                          ls_all[a].max(axis=0), dct if can_charge else None)
        else:
            ac, al = np.zeros(0, dtype=np.int64), np.zeros(0)
        own = np.zeros(len(t_of)) if routes else trip_u[a, ij[t_of]]
        row("uav_time", np.concatenate([t_of, ac, q]),
            np.concatenate([dur[a, ij[t_of]] + own / us[a], al / us[a],
                            np.full(len(q), 1.0 / max(rmax, 1e-12))]),
            -np.inf, float(u_end[a] - first[uavs[a]]) + TOL)
        row("uav_energy", np.concatenate([t_of, ac, q]),
            np.concatenate([cost[ij[t_of]] + own, al, -np.ones(len(q))]), -np.inf,
            float(upow[a]) + TOL * (1 + nt))
    n_epoch_cols = 0
    if epochs and ntr:
        n_epoch_cols = _epoch_columns(fin[iu, iw, ij], pair_end[iu, iw], interval)
    grid: tuple[NDArray[np.int64], ...] = ()
    n_path_cols = 0
    if epochs and ntr and n_epoch_cols <= MAX_EPOCH_COLUMNS:
        t_rep, k_rep, zc = _epoch_rows(ntr, iu, iw, ij, fin[iu, iw, ij], pair_end[iu, iw],
                                       dur[iu, ij], trip_u[iu, ij] / us[iu],
                                       trip_w[iw, ij] / ws[iw], first[uavs][iu] / interval,
                                       first[workers][iw] / interval, nu, interval, cols, row)
        if paths:
            before, n_rows = ncol, len(ub)
            dmin_w = np.broadcast_to(_min_dur(iu, ij, dur, nt), (nw, nt))
            near = PATH_NEAREST if path_nearest is None else path_nearest
            cap = max_columns
            fly: dict[int, tuple[NDArray[np.int64], NDArray[np.float64]]] = {}
            try:
                _walk_rows("walk", iw[t_rep], ij[t_rep], k_rep, zc, dmin_w, dw, ws,
                           first[workers], dtt, interval, cols, row, near)
                fly = _walk_rows("flight", iu[t_rep], ij[t_rep], k_rep, zc, dur, du, us,
                                 first[uavs], dtt, interval, cols, row, near)
            except _TooLarge:
                # left out: the program is as if they had never been asked for
                ncol = before
                for lst in (ri, ci, data, lb, ub, rows):
                    del lst[n_rows:]
                fly = {}
            cap = math.inf
            for a, (fc, fl) in fly.items():
                # the energy of the path: straight arcs (a detour by a charge point is
                # longer), the tasks' costs, less what vehicles put in
                t_of = tri[iu == a]
                q = q_cols[a:a + 1] if can_charge else np.zeros(0, dtype=np.int64)
                row("flight_energy", np.concatenate([t_of, fc, q]),
                    np.concatenate([cost[ij[t_of]], fl, -np.ones(len(q))]), -np.inf,
                    float(upow[a]) + TOL * (1 + nt))
            n_path_cols = ncol - before
        grid = (t_rep, k_rep, zc)
    c = np.zeros(ncol)
    c[:ntr] = weights[ij]
    if data:
        a_mat = sparse.csr_matrix((np.concatenate(data), (np.concatenate(ri),
                                                          np.concatenate(ci))),
                                  shape=(len(ub), ncol))
    else:  # no agent can do anything before LimitTime: no rows
        a_mat = sparse.csr_matrix((0, ncol))
    lo = np.zeros(ncol)
    hi = np.full(ncol, np.inf)
    hi[:ntr] = 1.0
    if can_charge:
        hi[q_cols] = qhi
    # every column but the charged energies counts whole things in a run (a task done, the
    # slot it finishes in, the arc an agent takes, arrivals not yet used): integral in the
    # MILP. Only the assignments would let the paths split across slots and revisit tasks.
    integral = np.ones(ncol, dtype=np.int64)
    integral[q_cols] = 0
    return _Model(c, a_mat, np.asarray(lb, dtype=float), np.asarray(ub, dtype=float), rows, lo,
                  hi, integral, ntr, reachable,
                  n_epoch_cols if epochs and ntr and n_epoch_cols <= MAX_EPOCH_COLUMNS else 0,
                  np.column_stack([np.array([ag[uavs[i]].id for i in iu], dtype=np.int64),
                                   np.array([ag[workers[i]].id for i in iw], dtype=np.int64),
                                   ij.astype(np.int64)]).reshape(-1, 3), grid, n_path_cols)


class _TooLarge(Exception):
    """The paths in time would take the program past its column budget."""


def build_model(setup: WorldSetup, limit_time: float, interval: float, *,
                paths: bool = True, weights: NDArray[np.float64] | None = None,
                path_nearest: int | None = None) -> _Model:
    """The bound's program with the decision grid (and the paths in time unless ``paths``
    is False, whatever their size), to read its columns: the hindsight planner solves it,
    integral but for the charged energies, for a window of the run (``_Model.triple_ids``,
    ``_Model.grid``)."""
    w = np.ones(len(setup.tasks)) if weights is None else weights
    return _build(setup, limit_time, interval, w, False, True, paths, path_nearest)


def _slots(ef: NDArray[np.float64], lf: NDArray[np.float64],
           h: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Per triple, the first and last epoch its task can finish in (see _epoch_rows)."""
    # slot k holds finishes in (t_k + TOL, t_k+1 + TOL]: the world handles events up to
    # 1e-9 past an epoch start before that epoch's commits, so an agent whose task ends
    # in slot k can leave again at t_k+1 at the earliest
    k_lo = np.maximum(0, np.ceil((ef - 2 * TOL) / h) - 1).astype(np.int64)
    # the last slot with t_k < latest finish (a finish in it is > t_k + TOL)
    k_hi = (np.ceil(lf / h) - 1).astype(np.int64)
    return k_lo, k_hi


def _epoch_columns(ef: NDArray[np.float64], lf: NDArray[np.float64], h: float) -> int:
    k_lo, k_hi = _slots(ef, lf, h)
    return int(np.maximum(0, k_hi - k_lo + 1).sum())


def _epoch_rows(ntr: int, iu: NDArray[np.int64], iw: NDArray[np.int64], ij: NDArray[np.int64],
                ef: NDArray[np.float64], lf: NDArray[np.float64], dur: NDArray[np.float64],
                trip_u: NDArray[np.float64], trip_w: NDArray[np.float64],
                k_u: NDArray[np.float64], k_w: NDArray[np.float64], nu: int, interval: float,
                cols: Any, row: Any) -> tuple[NDArray[np.int64], NDArray[np.int64],
                                              NDArray[np.int64]]:
    """The decision grid: columns ``z[t, k]`` (triple ``t`` finishes in ``(t_k, t_k+1]``),
    ``p_t = sum_k z[t, k]``, and for every agent and epoch at most one task in progress.

    An agent leaves for a task only at an epoch start (from where it finished its last
    task, its start or a charge point) and is free again only at the first epoch start
    after the task ends; the epochs from its departure to the one the task finishes in
    are its own, disjoint across its tasks. A task that finishes in ``(t_k, t_k+1]`` left
    no later than ``t_k+1 - duration - trip``: its epochs include those from that
    departure's latest index to ``k``.
    """
    h = interval
    k_lo, k_hi = _slots(ef, lf, h)
    n_k = np.maximum(0, k_hi - k_lo + 1)
    t_rep = np.repeat(np.arange(ntr, dtype=np.int64), n_k)
    k_rep = np.repeat(k_lo, n_k) + (np.arange(len(t_rep)) - np.repeat(np.cumsum(n_k) - n_k, n_k))
    zc = cols(len(t_rep))
    # p_t - sum_k z[t, k] = 0 (t_rep is sorted: each triple's columns are one run)
    starts = np.cumsum(n_k) - n_k
    for t in range(ntr):
        zs = zc[starts[t]:starts[t] + n_k[t]]
        row("epoch_link", np.concatenate([np.array([t]), zs]),
            np.concatenate([[1.0], -np.ones(len(zs))]), 0.0, 0.0)
    occ: dict[tuple[int, int], list[int]] = {}
    for side, agent, trip, k_first in (("u", iu, trip_u, k_u), ("w", iw, trip_w, k_w)):
        off = 0 if side == "u" else nu
        lo = np.floor(((k_rep + 1) * h + TOL - dur[t_rep] - trip[t_rep]) / h + 1e-6).astype(
            np.int64)
        lo = np.maximum(np.minimum(lo, k_rep), np.round(k_first[t_rep]).astype(np.int64))
        for col, a, e0, e1 in zip(zc, agent[t_rep], lo, k_rep, strict=True):
            for e in range(int(e0), int(e1) + 1):
                occ.setdefault((off + int(a), e), []).append(int(col))
    for (_, _), cs in occ.items():
        if len(cs) > 1:
            row("epoch_busy", np.array(cs, dtype=np.int64), np.ones(len(cs)), -np.inf, 1.0)
    return t_rep, k_rep, zc


def _min_dur(iu: NDArray[np.int64], ij: NDArray[np.int64], dur: NDArray[np.float64],
             nt: int) -> NDArray[np.float64]:
    """Per task, the shortest duration of its triples (its fastest possible UAV)."""
    out = np.full(nt, np.inf)
    np.minimum.at(out, ij, dur[iu, ij])
    return out


def _walk_rows(family: str, agent: NDArray[np.int64], aj: NDArray[np.int64],
               ak: NDArray[np.int64], zc: NDArray[np.int64], dmin: NDArray[np.float64],
               d0: NDArray[np.float64], speed: NDArray[np.float64], first: NDArray[np.float64],
               dtt: NDArray[np.float64], h: float, cols: Any, row: Any, nearest: int,
               ) -> dict[int, tuple[NDArray[np.int64], NDArray[np.float64]]]:
    """Each agent's path in time: every task it completes is reached from its start or
    from the task it completed before, leaving at the first epoch start after that one
    finished (docs/bounds.md, "Paths in time").

    Per agent ``a`` (an index into ``d0``, ``speed``, ``first``): ``do[j, m]`` is the sum
    of its decision-grid columns of task ``j`` finishing in slot ``m``. Arcs ``s[j]``
    (start -> j) and ``x[k, e, j]`` (j next after k, which finished in slot ``e``) each
    reach ``j`` no earlier than a slot ``m0`` (a straight trip at the agent's speed from
    the departure, then the task's shortest duration ``dmin[a, j]``); a stock ``w[j, m]``
    of arrivals not yet used: ``w[j, m] = w[j, m-1] + arrivals(j, m) - do[j, m] >= 0``;
    ``sum_j s[j] <= 1``; ``sum_j x[k, e, j] <= do[k, e]``. Arcs go forward in time, so
    there are no cycles. Returns each agent's arc columns and lengths (km).
    """
    out: dict[int, tuple[NDArray[np.int64], NDArray[np.float64]]] = {}

    def slot_of(fin: float) -> int:
        return max(0, math.ceil((fin - 2 * TOL) / h) - 1)

    for a in np.unique(agent):
        sel = agent == a
        jj, kk, cc = aj[sel], ak[sel], zc[sel]
        tasks = np.unique(jj)
        k_last = {int(j): int(kk[jj == j].max()) for j in tasks}
        k_first = {int(j): int(kk[jj == j].min()) for j in tasks}
        lo = min(k_first.values())
        arr: dict[tuple[int, int], list[int]] = {}
        outs: dict[tuple[int, int], list[int]] = {}
        sp = float(speed[a])
        s_cols = cols(len(tasks))
        a_cols: list[NDArray[np.int64]] = [s_cols]
        a_len: list[NDArray[np.float64]] = [d0[a, tasks]]
        for j, c in zip(tasks, s_cols, strict=True):
            m0 = max(k_first[int(j)], slot_of(float(first[a]) + d0[a, j] / sp + dmin[a, j]))
            arr.setdefault((int(j), m0), []).append(int(c))
        row(f"{family}_start", s_cols, np.ones(len(s_cols)), -np.inf, 1.0)
        # explicit arcs from each task to its PATH_NEAREST nearest others; every other
        # successor j is reached through one shared "hub" per departure epoch, at the
        # shortest distance to j of the tasks without an explicit arc to it
        dd = dtt[np.ix_(tasks, tasks)].copy()
        np.fill_diagonal(dd, np.inf)
        near = np.argsort(dd, axis=1, kind="stable")[:, :nearest]
        explicit = np.zeros(dd.shape, dtype=bool)
        np.put_along_axis(explicit, near, True, axis=1)
        explicit &= np.isfinite(dd)
        far_len = np.where(explicit | ~np.isfinite(dd), np.inf, dd).min(axis=0)  # per j
        hub_in: dict[int, list[int]] = {}
        for x, k in enumerate(tasks):
            for e in range(k_first[int(k)], k_last[int(k)] + 1):
                dep = (e + 1) * h
                m0s = [(int(tasks[y]), max(k_first[int(tasks[y])],
                                           slot_of(dep + dd[x, y] / sp + dmin[a, tasks[y]])))
                       for y in np.flatnonzero(explicit[x])]
                m0s = [(j, m0) for j, m0 in m0s if m0 <= k_last[j]]
                xs: list[int] = []
                if m0s:
                    xc = cols(len(m0s))
                    a_cols.append(xc)
                    a_len.append(dtt[k, [j for j, _ in m0s]])
                    xs = [int(c) for c in xc]
                    for (j, m0), c in zip(m0s, xc, strict=True):
                        arr.setdefault((j, m0), []).append(int(c))
                if (~explicit[x] & np.isfinite(dd[x])).any():
                    hc = int(cols(1)[0])
                    a_cols.append(np.array([hc]))
                    a_len.append(np.zeros(1))
                    xs.append(hc)
                    hub_in.setdefault(e, []).append(hc)
                if xs:
                    outs[(int(k), e)] = xs
        for e, ins in hub_in.items():
            dep = (e + 1) * h
            m0s = [(int(j), max(k_first[int(j)],
                                slot_of(dep + far_len[y] / sp + dmin[a, j])))
                   for y, j in enumerate(tasks) if np.isfinite(far_len[y])]
            m0s = [(j, m0) for j, m0 in m0s if m0 <= k_last[j]]
            hc_out = cols(len(m0s))
            a_cols.append(hc_out)
            a_len.append(far_len[[int(np.searchsorted(tasks, j)) for j, _ in m0s]])
            for (j, m0), c in zip(m0s, hc_out, strict=True):
                arr.setdefault((j, m0), []).append(int(c))
            # what leaves the hub came into it
            row(f"{family}_hub", np.concatenate([hc_out, np.array(ins, dtype=np.int64)]),
                np.concatenate([np.ones(len(hc_out)), -np.ones(len(ins))]), -np.inf, 0.0)
        do: dict[tuple[int, int], list[int]] = {}
        for j, k, c in zip(jj, kk, cc, strict=True):
            do.setdefault((int(j), int(k)), []).append(int(c))
        for (k, e), xs in outs.items():
            mine = do.get((k, e), [])
            row(f"{family}_out", np.array(xs + mine, dtype=np.int64),
                np.concatenate([np.ones(len(xs)), -np.ones(len(mine))]), -np.inf, 0.0)
        for j in tasks:
            prev = None
            for m in range(lo, k_last[int(j)] + 1):
                a_in = arr.get((int(j), m), [])
                d_m = do.get((int(j), m), [])
                if prev is None and not a_in and not d_m:
                    continue
                wcol = int(cols(1)[0])
                # w[j, m] - w[j, m-1] - arrivals(j, m) + do[j, m] = 0
                idx = [wcol] + ([prev] if prev is not None else []) + a_in + d_m
                val = ([1.0] + ([-1.0] if prev is not None else []) + [-1.0] * len(a_in)
                       + [1.0] * len(d_m))
                row(f"{family}_stock", np.array(idx, dtype=np.int64), np.array(val), 0.0, 0.0)
                prev = wcol
        out[int(a)] = (np.concatenate(a_cols), np.concatenate(a_len))
    return out


def _solve(m: _Model, time_limit_s: float, say: Callable[[str], None] | None = None,
           ) -> tuple[float, float | None, str, dict[str, int]]:
    """(LP value, MILP bound or None, status, tight rows per family at the LP optimum).

    ``say`` hears each stage as it starts and ends (HiGHS's interior point method and
    SciPy's ``milp`` report nothing while they run; each stage's result is already a bound).
    """
    def tell(msg: str) -> None:
        if say is not None:
            say(msg)

    if m.n_triples == 0:
        return 0.0, 0.0, "no feasible triple", {}
    if m.n_triples > MAX_TRIPLES:
        return float(m.reachable), None, (f"{m.n_triples} triples: LP not tried; "
                                          "reachable tasks used"), {}
    cons = LinearConstraint(m.a, m.lb, m.ub)
    bounds = Bounds(m.lo, m.hi)
    # the LP by HiGHS's interior point method (with crossover to a vertex): on the
    # decision-grid form it is about 1.5x faster than the simplex milp() would use
    eq = np.isfinite(m.lb) & (m.lb == m.ub)
    le, ge = ~eq & np.isfinite(m.ub), ~eq & np.isfinite(m.lb)
    tell(f"LP relaxation: {m.a.shape[0]} rows x {m.a.shape[1]} columns ({m.n_triples} "
         f"triples, {m.epoch_columns} decision-grid columns, {m.path_columns} path "
         f"columns), HiGHS interior point "
         f"(up to {max(LP_TIME_LIMIT_S, time_limit_s):g} s) ...")
    t0 = time.perf_counter()
    lp = linprog(-m.c, A_ub=sparse.vstack([m.a[le], -m.a[ge]]).tocsr(),
                 b_ub=np.concatenate([m.ub[le], -m.lb[ge]]), A_eq=m.a[eq], b_eq=m.ub[eq],
                 bounds=np.column_stack([m.lo, m.hi]), method="highs-ipm",
                 options={"time_limit": max(LP_TIME_LIMIT_S, time_limit_s), "disp": False})
    if lp.status != 0 or lp.x is None:
        # no LP optimum in time: the count of reachable tasks is still a bound
        return float(m.reachable), None, f"LP not solved ({lp.message}); reachable tasks used", {}
    lp_val = float(-lp.fun)
    tell(f"LP relaxation: {lp_val:.3f} tasks (a bound already) in "
         f"{time.perf_counter() - t0:.1f} s")
    ax = m.a @ lp.x
    binding: dict[str, int] = {}
    for fam, v, lo, hi in zip(m.rows, ax, m.lb, m.ub, strict=True):
        if fam.endswith("_in") or fam == "epoch_link":
            continue  # equalities: always tight
        if hi - v <= 1e-7 or v - lo <= 1e-7:
            binding[fam] = binding.get(fam, 0) + 1
    p = lp.x[m.integral == 1]
    if np.all(np.minimum(p, 1.0 - p) <= 1e-9):
        tell("LP solution integral: no branch and bound needed")
        return lp_val, lp_val, "optimal (LP integral)", binding
    tell(f"integral solve (HiGHS branch and cut, up to {time_limit_s:g} s): LP value "
         f"{lp_val:.3f} rounds down to {math.floor(lp_val + 1e-6)} ...")
    t0 = time.perf_counter()
    res = milp(-m.c, constraints=cons, bounds=bounds, integrality=m.integral,
               options={"time_limit": time_limit_s, "mip_rel_gap": 1e-9, "disp": False})
    dual = getattr(res, "mip_dual_bound", None)
    inc = None if res.fun is None else float(-res.fun)
    tell(f"integral solve: {res.message.strip()} after {time.perf_counter() - t0:.1f} s "
         f"(incumbent {inc if inc is None else round(inc, 3)}, dual bound "
         f"{dual if dual is None else round(-float(dual), 3)})")
    if res.status == 0 and res.fun is not None:
        return lp_val, float(-res.fun), "optimal", binding
    if dual is not None and math.isfinite(dual):
        return lp_val, min(lp_val, float(-dual)), "time limit: dual bound", binding
    if res.status == 1:  # the time limit, before HiGHS had a dual bound below the LP's
        return lp_val, None, "time limit: LP used", binding
    return lp_val, None, f"not solved ({res.message}); LP used", binding


def upper_bound(setup: WorldSetup, *, limit_time: float, interval: float,
                time_limit_s: float = 20.0, routes: bool = False,
                epochs: bool = True, paths: bool = True,
                progress: Callable[[str], None] | None = None) -> Bound:
    """The bound on completion (and weighted completion) of every run of ``setup``.

    Valid for every schedule of commits at the epoch starts ``k * interval`` and
    every sensing radius (the world accepts any point; the radius only limits what
    an algorithm sees). ``routes`` replaces each agent's per-task trip lower bound
    by route arcs (each task and the start precede at most one task): never looser,
    much larger, rarely tighter in practice (docs/bounds.md). ``epochs`` adds the
    decision grid (an agent leaves for a task only at an epoch start and is free again
    only at the first one after the task ends; :func:`_epoch_rows`): much tighter where
    agents are scarce, several times slower to solve; left out (``epoch_columns`` 0)
    above ``MAX_EPOCH_COLUMNS``. ``paths`` adds each agent's path in time to the grid (every
    task reached from the start or the task before, leaving at an epoch start after it:
    :func:`_walk_rows`): left out (``path_columns`` 0) where the program would exceed
    ``MAX_PATH_COLUMNS`` columns. ``progress`` hears each stage (model, LP, integral solve).
    """
    if not (interval > 0 and math.isfinite(interval)):
        raise ValueError(f"interval must be a positive number of minutes, got {interval}")
    if not (limit_time > 0 and math.isfinite(limit_time)):
        raise ValueError(f"limit_time must be a positive number of minutes, got {limit_time}")
    if not 0 < time_limit_s <= MAX_SOLVE_S:  # (NaN too: HiGHS took NaN and -1 as no limit)
        raise ValueError(f"the solve's time limit must be > 0 and at most {MAX_SOLVE_S:g} "
                         f"seconds, got {time_limit_s}")
    nt = len(setup.tasks)
    w = np.array([t.weight for t in setup.tasks], dtype=float)
    total_w = float(w.sum())
    if nt == 0:
        return Bound(0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, 0.0, "no tasks", 0, {}, limit_time, interval)
    if progress is not None:
        progress(f"building the model: {nt} tasks, {len(setup.agents)} agents, "
                 f"{len(epoch_times(interval, limit_time))} epochs ...")
    m = _sized(setup, limit_time, interval, np.ones(nt), routes, epochs, paths)
    if progress is not None:
        progress(f"model built: {m.n_triples} feasible triples, {m.reachable} reachable tasks "
                 f"(a first bound)")
    lp_val, milp_val, status, binding = _solve(m, time_limit_s, progress)
    # the count is an integer: any bound on it can be rounded down
    best = min(lp_val, milp_val if milp_val is not None else math.inf, float(m.reachable))
    tasks_ub = float(math.floor(best + 1e-6))
    if np.allclose(w, w[0]):
        weighted = tasks_ub / nt
    else:
        if progress is not None:
            progress(f"tasks: at most {tasks_ub:g}; now the weighted bound ...")
        mw = _sized(setup, limit_time, interval, w, routes, epochs, paths)
        lw, mwv, _, _ = _solve(mw, time_limit_s, progress)
        weighted = min(lw, mwv if mwv is not None else lw) / total_w
    return Bound(nt, total_w, tasks_ub, min(1.0, tasks_ub / nt),
                 min(1.0, weighted + 1e-12) if weighted > 0 else 0.0,
                 m.reachable, lp_val, milp_val, status, m.n_triples, binding, limit_time,
                 interval, m.epoch_columns, m.path_columns)


def _sized(setup: WorldSetup, limit_time: float, interval: float, weights: NDArray[np.float64],
           routes: bool, epochs: bool, paths: bool) -> _Model:
    """The program with the paths in time where it stays below ``MAX_PATH_COLUMNS`` (their
    building stops as soon as it would not)."""
    return _build(setup, limit_time, interval, weights, routes, epochs, paths and epochs,
                  max_columns=MAX_PATH_COLUMNS)
