"""The hindsight planner: a whole-run schedule made with everything known in advance.

An analysis tool on the world side, like :mod:`swarm.analysis.bounds` and :mod:`swarm.analysis.exact`: it
knows every agent's online window (also of the agents not online yet), every task and
every charge point, and plans the commits of every agent at every epoch start. The
schedule is driven through copies of the real :class:`swarm.world.World` while it is
made, so its completion is *achieved* (a lower bound on the optimum, as
:func:`swarm.analysis.bounds.upper_bound` is an upper one); the ``hindsight`` row
(:mod:`swarm.algorithms.hindsight`) replays it in a real run.

How (docs/bounds.md, "The hindsight optimum"):

* small instances (few agents, tasks and epochs): the exact optimum of
  :func:`swarm.analysis.exact.exact_optimum`, when its search fits in ``EXACT_STATES`` states;
* otherwise a rollout planner with large-neighbourhood search (LNS). Each epoch's
  decision is a mixed-integer program solved by HiGHS (:func:`scipy.optimize.milp`): the
  (UAV, worker, task) and (UAV, vehicle, charge point) triples, each agent and task in at
  most one, the most tasks first. Unlike the myopic planner (``oracle``) the triples also
  hold the agents that become free or come online within a look-ahead ``horizon`` (at the
  epoch start after their task ends, or their first decision), so that agents free now go
  where a partner will be; only the agents free now commit. The first schedules are the
  myopic planner's (replicated exactly: the hindsight row is never below it) and the
  look-ahead policy's; then each LNS move destroys the incumbent from a random epoch on
  and repairs it by a rollout with randomly drawn look-ahead, time weight, noise and
  staging, kept if it completes more (the world decides: every candidate is a real
  replay). The moves are seeded (``swarm.rng``, purpose ``hindsight``) and counted, not
  timed, so a plan is reproducible; the wall-clock ``time_limit_s`` only stops a search
  early (the plan says so).
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix

from swarm import rng
from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Algorithm, Params
from swarm.agent.views import Kind
from swarm.algorithms import oracle
from swarm.algorithms.common import beacon_of
from swarm.algorithms.hindsight import PLANNER_VERSION
from swarm.analysis.bounds import build_model
from swarm.analysis.exact import SearchTooLarge, clone, exact_optimum
from swarm.analysis.shipped import read_shipped
from swarm.limits import epoch_times
from swarm.world import EpochClock, World, WorldSetup
from swarm.world.engine import AgentSpec, PointSpec, Status

#: the planner's version (the row's ``planner_version`` parameter: in every run key)
HINDSIGHT_VERSION = PLANNER_VERSION
#: the exact search is tried below this many agents x tasks x epochs, up to this many states
EXACT_SIZE, EXACT_STATES = 400, 30_000
EPS = 1e-6
#: partners kept per (UAV, task) and per (worker, task) in an epoch's program
PARTNERS = 4

#: (epoch, agent id, action kind, point id) of every commit that is not *stay*
PlanEntry = tuple[int, int, int, int]
Commits = list[dict[int, Action]]  # per epoch: agent id -> action (every online agent)


@dataclass(frozen=True)
class Knobs:
    """One repair policy: the myopic planner, or the look-ahead one with its settings."""

    myopic: bool = False
    horizon: float = 20.0  # minutes of look-ahead for agents that become free later
    alpha: float = 0.0  # weight of the finish time against one task (per hour)
    noise: float = 0.0  # relative noise on the triples' values
    stage: bool = True  # unassigned free workers walk to open tasks
    salt: int = 0  # the noise's draw
    path_horizon: float = 0.0  # > 0: the path policy, planning this many minutes ahead
    replan: int = 1  # the path policy replans every this many epochs
    fill: bool = True  # the path policy: agents with no planned task take look-ahead commits


@dataclass
class Plan:
    """A schedule, what it completes (replayed in the real world) and how it was found."""

    entries: tuple[PlanEntry, ...]
    tasks: int
    weight: float
    method: str  # "exact" or "lns"
    moves: int = 0  # LNS moves tried
    improved: int = 0  # of those, kept
    seconds: float = 0.0
    stopped_early: bool = False  # the wall-clock limit ended the search
    start: str = ""  # the first schedule the search improved on
    history: list[tuple[int, int]] = field(default_factory=list)  # (move, tasks) when improved
    #: path programs stopped by their safety time limit (PATH_SECONDS) instead of their
    #: node count: where not 0, the plan depends on the machine's speed
    capped: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {"tasks": self.tasks, "weight": self.weight, "method": self.method,
                "moves": self.moves, "improved": self.improved, "seconds": self.seconds,
                "stopped_early": self.stopped_early, "start": self.start,
                "history": self.history, "capped": self.capped, "version": HINDSIGHT_VERSION,
                "entries": [list(e) for e in self.entries]}


def entries_of(commits: Commits) -> tuple[PlanEntry, ...]:
    return tuple((e, a, int(act.kind), int(act.point)) for e, c in enumerate(commits)
                 for a, act in sorted(c.items()) if act.kind != ActionKind.STAY)


def replay_entries(setup: WorldSetup, entries: tuple[PlanEntry, ...], *, limit_time: float,
                   interval: float) -> World:
    """A fresh world driven as a run of the ``hindsight`` row drives it: at each epoch
    start every online agent commits its entry, or *stay*."""
    plan = {(e, a): Action(ActionKind(k), p) for e, a, k, p in entries}
    world = World(setup, limit_time=limit_time)
    for e, _t in EpochClock(world, epoch_times(interval, limit_time)):
        world.apply({int(world.ids[i]): plan.get((e, int(world.ids[i])), Action.stay())
                     for i in world.online_indices()})
    return world


# ------------------------------------------------------------------ policies
def _myopic(world: World, e: int, limit_time: float) -> dict[int, Action]:
    """The ``oracle`` row's commits at this epoch, exactly as its agents make them."""
    online = world.online_indices()
    views = [v for v in world.views(e, online, sense_all=True) if not v.me.busy]
    if not views:
        return {}
    v0 = views[0]
    pb = oracle.Problem(t=v0.t_min, agents=tuple(sorted((beacon_of(v.me) for v in views),
                                                        key=lambda b: b.id)),
                        tasks=tuple(sorted(v0.tasks, key=lambda p: p.id)),
                        charges=tuple(sorted(v0.charges, key=lambda p: p.id)),
                        limit_time=limit_time)
    sol = oracle.solve(pb, oracle.OracleParams().time_limit_s)
    return {v.me.id: sol.action(v.me.id) for v in views}


def _next_commit(world: World, i: int, t: float,
                 nxt: list[float]) -> tuple[float, float, float, float] | None:
    """When and where online agent ``i`` can next commit, with the energy it will have:
    (minute, x, y, energy). Free now: now, where it is. Executing a task: at the first
    epoch start after the task ends (``nxt``: the epoch starts after now), at the task,
    a UAV with the task's cost spent. None otherwise (charging, or no epoch start left)."""
    x, y, energy = float(world.x[i]), float(world.y[i]), float(world.energy[i])
    if not world.busy(i):
        return t, x, y, energy
    if world.status[i] != Status.TASKING:
        return None
    k = world.tgt[i]
    pair = world.task_exec[k]
    if pair is None:
        return None
    end = world.work_start[i] + float(world.tcost[k]) / float(world.speed[pair[0]])
    later = [tt for tt in nxt if tt > end + 1e-9]
    if not later:
        return None
    if world.kind[i] == int(Kind.UAV):
        energy = max(0.0, energy - float(world.tcost[k]))
    return later[0], float(world.tx[k]), float(world.ty[k]), energy


def _lookahead(world: World, e: int, times: list[float], limit_time: float, knobs: Knobs,
               seed: int) -> dict[int, Action]:
    """One epoch's decision with the agents that become free within the horizon."""
    t = world.now
    n = len(world.specs)
    avail = np.full(n, np.inf)
    px, py = np.array(world.x, dtype=float), np.array(world.y, dtype=float)
    energy = np.array(world.energy, dtype=float)
    now = np.zeros(n, dtype=bool)
    nxt = [tt for tt in times if tt > t + EPS]
    open_t = world.open_tasks()
    for i in range(n):
        if world.stranded[i] or world.speed[i] <= 0:
            continue
        if world.online[i]:
            nf = _next_commit(world, i, t, nxt)
            if nf is not None:
                avail[i], px[i], py[i], energy[i] = nf
                now[i] = not world.busy(i)
        elif world.uptime[i] > t:
            first = [tt for tt in nxt if world.uptime[i] <= tt + EPS and tt < world.downtime[i]]
            if first:
                avail[i] = first[0]
    end = np.minimum(world.downtime, limit_time)
    ok_a = np.isfinite(avail) & (avail <= t + knobs.horizon + EPS) & (avail < end)
    uav = np.flatnonzero(ok_a & (world.kind == Kind.UAV))
    wrk = np.flatnonzero(ok_a & (world.kind == Kind.WORKER))
    veh = np.flatnonzero(ok_a & (world.kind == Kind.VEHICLE) & (world.rate > 0))
    tasks = np.flatnonzero(open_t)
    cols: list[tuple[int, int, int, int, float]] = []  # (kind, uav, partner, point, value)
    if len(uav) and len(wrk) and len(tasks):
        du = np.hypot(px[uav][:, None] - world.tx[tasks][None, :],
                      py[uav][:, None] - world.ty[tasks][None, :])
        dw = np.hypot(px[wrk][:, None] - world.tx[tasks][None, :],
                      py[wrk][:, None] - world.ty[tasks][None, :])
        su, sw = world.speed[uav], world.speed[wrk]
        arr_u = avail[uav][:, None] + du / su[:, None]
        arr_w = avail[wrk][:, None] + dw / sw[:, None]
        dur = world.tcost[tasks][None, :] / su[:, None]
        fin = np.maximum(arr_u[:, None, :], arr_w[None, :, :]) + dur[:, None, :]
        ok = fin <= np.minimum(end[uav][:, None, None], end[wrk][None, :, None]) - EPS
        ok &= (energy[uav][:, None] + EPS >= du + world.tcost[tasks][None, :])[:, None, :]
        ok &= (now[uav][:, None, None] | now[wrk][None, :, None])
        # keep, per (UAV, task) and per (worker, task), the partners that finish first: the
        # program stays small (HiGHS time is most of a rollout) and loses little
        f_ok = np.where(ok, fin, np.inf)
        rank_w = np.argsort(np.argsort(f_ok, axis=1, kind="stable"), axis=1, kind="stable")
        rank_u = np.argsort(np.argsort(f_ok, axis=0, kind="stable"), axis=0, kind="stable")
        ok &= (rank_w < PARTNERS) | (rank_u < PARTNERS)
        a, b, c = np.nonzero(ok)
        val = 1.0 - knobs.alpha * (fin[a, b, c] - t) / 60.0
        val -= 1e-3 * (fin[a, b, c] - t) / max(limit_time, 1.0)  # earlier first (ties)
        if knobs.noise > 0:
            z = rng.uniform_array(seed, "hindsight-noise", knobs.salt, e,
                                  np.arange(len(a), dtype=np.int64))
            val = val * (1.0 + knobs.noise * (z - 0.5))
        cols += [(0, int(uav[x]), int(wrk[y]), int(tasks[z]), float(v))
                 for x, y, z, v in zip(a, b, c, val, strict=True) if v > 0]
    if len(uav) and len(veh) and len(world.cx):
        du = np.hypot(px[uav][:, None] - world.cx[None, :], py[uav][:, None] - world.cy[None, :])
        dv = np.hypot(px[veh][:, None] - world.cx[None, :], py[veh][:, None] - world.cy[None, :])
        deficit = world.full[uav] - energy[uav]
        st = np.maximum((avail[uav][:, None] + du / world.speed[uav][:, None])[:, None, :],
                        (avail[veh][:, None] + dv / world.speed[veh][:, None])[None, :, :])
        ok = ((du <= energy[uav][:, None] + EPS)[:, None, :] & (deficit > 1e-6)[:, None, None]
              & (st < np.minimum(end[uav][:, None, None], end[veh][None, :, None]) - EPS)
              & (now[uav][:, None, None] | now[veh][None, :, None]))
        a, b, c = np.nonzero(ok)
        beta = 0.5 / (float(world.full[uav].sum()) + 1.0)
        cols += [(1, int(uav[x]), int(veh[y]), int(z), float(beta * deficit[x]
                                                              - 1e-4 * (st[x, y, z] - t) / 60.0))
                 for x, y, z in zip(a, b, c, strict=True)]
    commits: dict[int, Action] = {}
    taken_tasks: set[int] = set()
    if cols:
        m = len(cols)
        rows_a = np.array([r[1] for r in cols] + [r[2] for r in cols])
        rows_t = np.array([n + r[3] for r in cols if r[0] == 0], dtype=np.int64)
        ri = np.concatenate([rows_a, rows_t])
        ci = np.concatenate([np.arange(m), np.arange(m),
                             np.array([j for j, r in enumerate(cols) if r[0] == 0], dtype=np.int64)])
        amat = coo_matrix((np.ones(len(ri)), (ri, ci)), shape=(n + len(world.tx), m)).tocsr()
        res = milp(-np.array([r[4] for r in cols]), integrality=np.ones(m), bounds=Bounds(0, 1),
                   constraints=LinearConstraint(amat, -np.inf, 1),
                   options={"time_limit": 10.0, "mip_rel_gap": 1e-4})
        if res.x is not None:
            for j in np.flatnonzero(res.x > 0.5):
                kind, u, p, k, _ = cols[j]
                act = (Action.task(int(world.task_ids[k])) if kind == 0
                       else Action.charge(int(world.charge_ids[k])))
                if kind == 0:
                    taken_tasks.add(k)
                for i in (u, p):
                    if now[i]:
                        commits[int(world.ids[i])] = act
    if knobs.stage:  # free workers no triple took walk to the nearest open task left
        free = [int(i) for i in np.flatnonzero(now & (world.kind == Kind.WORKER))
                if int(world.ids[i]) not in commits]
        left = [k for k in tasks if k not in taken_tasks]
        ustar = float(world.speed[world.kind == Kind.UAV].max(initial=1.0))
        for i in free:
            if not left:
                break
            d = np.hypot(world.tx[left] - px[i], world.ty[left] - py[i])
            okk = t + d / world.speed[i] + world.tcost[left] / ustar < end[i] - EPS
            if okk.any():
                best = int(np.argmin(np.where(okk, d, np.inf)))
                commits[int(world.ids[i])] = Action.task(int(world.task_ids[left[best]]))
                left.pop(best)
    return {int(world.ids[i]): commits.get(int(world.ids[i]), Action.stay())
            for i in world.online_indices() if not world.busy(i)}


# ------------------------------------------------------------------ path plans
#: a window's program is built only up to this size by :func:`path_size` (an over-estimate
#: of its arcs; else the window shrinks): Random_10 at one hour is 130,000-180,000 (its
#: programs 19,000-25,000 columns), Random_1 at LimitTime 120 1.6 million
PATH_SIZE = 300_000
#: branch-and-bound nodes per window's program (counted, not timed: reproducible)
PATH_NODES = 30
#: seconds per window's program, a safety stop only (a plan that hit it says so)
PATH_SECONDS = 300.0
#: the path policy plans again from the state reached every this many epochs
PATH_REPLAN = 3


def _state_setup(world: World, times: list[float], limit_time: float,
                 horizon: float) -> tuple[WorldSetup, list[int], float]:
    """The rest of the run from now as a setup of its own, with time counted from now: every
    agent where it will next be free (after the task it executes, at the task), with the
    energy it will have, from when it can next commit; the open tasks. Returns the setup,
    the world's index of each of its tasks, and its LimitTime (``horizon`` from now at most).
    """
    t = world.now
    nxt = [tt for tt in times if tt > t + EPS]
    specs: list[AgentSpec] = []
    for i, sp in enumerate(world.specs):
        if world.stranded[i] or world.speed[i] <= 0:
            continue
        if world.online[i]:
            nf = _next_commit(world, i, t, nxt)
            if nf is None and world.status[i] == Status.CHARGING and nxt:
                # free again at an epoch start at the earliest
                nf = (nxt[0], float(world.x[i]), float(world.y[i]), float(world.energy[i]))
            if nf is None:
                continue
            avail, x, y, energy = nf
        elif world.uptime[i] > t:
            avail = float(world.uptime[i])
            x, y, energy = float(world.x[i]), float(world.y[i]), float(world.energy[i])
        else:
            continue
        down = min(float(world.downtime[i]), limit_time)
        if avail >= down:
            continue
        specs.append(AgentSpec(sp.id, sp.kind, x, y, sp.speed, sp.radius, max(0.0, avail - t),
                               down - t, sp.full_power, energy, sp.charge_rate))
    open_k = [int(k) for k in np.flatnonzero(world.open_tasks())]
    tasks = tuple(PointSpec(n, float(world.tx[k]), float(world.ty[k]), float(world.tcost[k]),
                            float(world.setup.tasks[k].weight)) for n, k in enumerate(open_k))
    sub = WorldSetup(world.setup.width, world.setup.height, tuple(specs), tasks,
                     world.setup.charges)
    return sub, open_k, min(limit_time, t + horizon) - t


def path_size(setup: WorldSetup, limit_time: float, interval: float) -> int:
    """About how many arc columns the paths-in-time program of ``setup`` has with every arc
    explicit: per agent, its tasks squared times its slots (the grid alone is cheap to build)."""
    m = build_model(setup, limit_time, interval, paths=False)
    if not len(m.grid):
        return 0
    t_rep, k_rep, _ = m.grid
    size = 0
    for side in (0, 1):
        agent = m.triple_ids[t_rep, side]
        for a in np.unique(agent):
            sel = agent == a
            n_tasks = len(np.unique(m.triple_ids[t_rep[sel], 2]))
            size += n_tasks * n_tasks * (int(k_rep[sel].max()) - int(k_rep[sel].min()) + 1)
    return size


@dataclass
class _PathState:
    """The agents' planned tasks (world task indices, in order) and how the plans went."""

    items: dict[int, list[int]] = field(default_factory=dict)
    capped: int = 0  # programs the safety time limit stopped


def _path_window(world: World, times: list[float], limit_time: float, interval: float,
                 horizon: float, state: _PathState) -> None:
    """Plan the next ``horizon`` minutes by the paths-in-time program (the bound's, every
    arc explicit, solved with every column but the charged energies integral): each
    agent's tasks in the order of their finish slots."""
    sub, open_k, lt = _state_setup(world, times, limit_time, horizon)
    state.items = {}
    if lt <= 0 or not sub.tasks:
        return
    size = path_size(sub, lt, interval)
    while size > PATH_SIZE and lt > 2 * interval:
        lt = max(2 * interval, lt / 2)
        size = path_size(sub, lt, interval)
    if size > PATH_SIZE:
        return
    # every arc explicit (no hub): the plan's trips are the real distances
    m = build_model(sub, lt, interval, paths=True, path_nearest=len(sub.tasks))
    if m.n_triples == 0 or not len(m.grid):
        return
    t_rep, k_rep, zc = m.grid
    integ = np.ones(len(m.c), dtype=np.int64)
    integ[(m.hi > 1 + 1e-9) & np.isfinite(m.hi)] = 0  # charged energies
    res = milp(-m.c, constraints=LinearConstraint(m.a, m.lb, m.ub), bounds=Bounds(m.lo, m.hi),
               integrality=integ, options={"time_limit": PATH_SECONDS, "node_limit": PATH_NODES,
                                           "mip_rel_gap": 1e-6})
    if res.status == 1 and "ime limit" in str(res.message):
        state.capped += 1
    if res.x is None:
        return
    plan: dict[int, list[tuple[int, int]]] = {}
    for t_, k_, col in zip(t_rep, k_rep, zc, strict=True):
        if res.x[col] > 0.5:
            u, w, j = (int(v) for v in m.triple_ids[t_])
            for a in (u, w):
                plan.setdefault(a, []).append((int(k_), open_k[j]))
    state.items = {a: [k for _, k in sorted(v)] for a, v in plan.items()}


def _path_commits(world: World, e: int, times: list[float], limit_time: float,
                  interval: float, knobs: Knobs, seed: int,
                  state: _PathState) -> dict[int, Action]:
    """One epoch of the path policy: replan the window every ``knobs.replan`` epochs; each
    free agent heads for its next planned task still open; the agents with none (vehicles,
    UAVs to charge, workers to stage) take the look-ahead policy's commits, except for
    tasks the plan holds."""
    if e % max(1, knobs.replan) == 0:
        _path_window(world, times, limit_time, interval, knobs.path_horizon, state)
    open_t = world.open_tasks()
    planned_tasks = {k for v in state.items.values() for k in v if open_t[k]}
    commits: dict[int, Action] = {}
    for i in world.online_indices():
        if world.busy(i):
            continue
        aid = int(world.ids[i])
        todo = state.items.get(aid, [])
        while todo and not open_t[todo[0]]:
            todo.pop(0)
        if todo:
            commits[aid] = Action.task(int(world.task_ids[todo[0]]))
    fill = _lookahead(world, e, times, limit_time, knobs, seed) if knobs.fill else {}
    for aid, act in fill.items():
        if aid in commits:
            continue
        if act.kind == ActionKind.TASK and world.task_index[act.point] in planned_tasks:
            commits[aid] = Action.stay()
        else:
            commits[aid] = act
    return commits


# ------------------------------------------------------------------ rollouts
@dataclass
class _Roll:
    tasks: int
    weight: float
    commits: Commits
    worlds: list[World]  # the world at each epoch start, before its commits
    capped: int = 0  # path programs the safety time limit stopped


def _rollout(setup: WorldSetup, times: list[float], limit_time: float, knobs: Knobs, seed: int,
             base: _Roll | None = None, k0: int = 0) -> _Roll:
    if base is None or k0 == 0:
        world = World(setup, limit_time=limit_time)
        commits: Commits = []
        worlds: list[World] = []
        k0 = 0
    else:
        world = clone(base.worlds[k0])
        commits, worlds = list(base.commits[:k0]), list(base.worlds[:k0])
    paths = _PathState()
    interval = times[1] - times[0] if len(times) > 1 else limit_time
    for e, _t in EpochClock(world, times, start=k0):
        worlds.append(clone(world))
        if knobs.myopic:
            c = _myopic(world, e, limit_time)
        elif knobs.path_horizon > 0:
            c = _path_commits(world, e, times, limit_time, interval, knobs, seed, paths)
        else:
            c = _lookahead(world, e, times, limit_time, knobs, seed)
        commits.append(c)
        world.apply(c)
    return _Roll(world.counters.tasks_done, world.counters.weight_done, commits, worlds,
                 paths.capped)


def _better(a: _Roll, b: _Roll) -> bool:
    return a.tasks > b.tasks or (a.tasks == b.tasks and a.weight > b.weight + 1e-9)


def plan(setup: WorldSetup, *, limit_time: float, interval: float, seed: int = 0,
         moves: int = 8, time_limit_s: float = 900.0, exact: bool = True,
         progress: Callable[[str], None] | None = None) -> Plan:
    """The hindsight schedule of ``setup`` (see the module doc); ``seed`` draws the LNS
    moves, ``moves`` is their number, ``time_limit_s`` a wall-clock stop; ``exact`` False
    skips the exact search (to measure the rollout planner alone)."""
    t0 = time.perf_counter()
    times = epoch_times(interval, limit_time)
    say = progress or (lambda _m: None)
    if not times:
        return Plan((), 0, 0.0, "exact")
    if exact and len(setup.agents) * max(1, len(setup.tasks)) * len(times) <= EXACT_SIZE:
        try:
            ex = exact_optimum(setup, limit_time=limit_time, interval=interval,
                               max_states=EXACT_STATES)
        except SearchTooLarge:
            pass
        else:
            # the search applies *stay* to every online agent it lists no commit for: the
            # same rule as the row's replay
            entries = tuple((e, a, int(act.kind), int(act.point))
                            for e, ep in enumerate(ex.schedule) for a, act in sorted(ep))
            w = replay_entries(setup, entries, limit_time=limit_time, interval=interval)
            return Plan(entries, w.counters.tasks_done, w.counters.weight_done, "exact",
                        seconds=time.perf_counter() - t0)
    starts = {"myopic": Knobs(myopic=True), "look-ahead 0": Knobs(horizon=0.0),
              "look-ahead 20": Knobs(horizon=20.0), "look-ahead 40": Knobs(horizon=40.0)}
    if path_size(setup, limit_time, interval) <= PATH_SIZE:
        # the paths-in-time program over the rest of the run, solved again every
        # PATH_REPLAN epochs from the state reached (only where the whole run's program is
        # small: on Random_1 a rolling 30-minute window gained 1 task of 66 in 5 minutes)
        starts["paths"] = Knobs(horizon=20.0, path_horizon=limit_time, replan=PATH_REPLAN)
    best: _Roll | None = None
    start = ""
    capped = 0
    for name, kn in starts.items():
        r = _rollout(setup, times, limit_time, kn, seed)
        capped += r.capped
        say(f"start {name}: {r.tasks} tasks")
        if best is None or _better(r, best):
            best, start = r, name
    assert best is not None
    history: list[tuple[int, int]] = [(0, best.tasks)]
    improved = tried = 0
    stopped = False
    active = [e for e, c in enumerate(best.commits) if c] or [0]
    for mv in range(moves):
        if time.perf_counter() - t0 > time_limit_s:
            stopped = True
            break
        tried += 1

        def u(what: str, mv: int = mv) -> float:
            return rng.uniform(seed, "hindsight", mv, rng.purpose_code(what))

        k0 = active[min(len(active) - 1, int(u("epoch") * len(active)))]
        kn = Knobs(horizon=(0.0, 10.0, 20.0, 30.0, 45.0)[int(u("horizon") * 5)],
                   alpha=(0.0, 0.0, 0.1, 0.3)[int(u("alpha") * 4)],
                   noise=(0.0, 0.1, 0.3)[int(u("noise") * 3)], stage=u("stage") < 0.7,
                   salt=mv + 1)
        r = _rollout(setup, times, limit_time, kn, seed, best, k0)
        if _better(r, best):
            best = r
            improved += 1
            history.append((mv + 1, r.tasks))
            active = [e for e, c in enumerate(best.commits) if c] or [0]
            say(f"move {mv + 1}/{moves}: {r.tasks} tasks (from epoch {k0}, {kn})")
    entries = entries_of(best.commits)
    w = replay_entries(setup, entries, limit_time=limit_time, interval=interval)
    assert w.counters.tasks_done == best.tasks, "a plan must replay to what it was found with"
    return Plan(entries, best.tasks, best.weight, "lns", tried, improved,
                time.perf_counter() - t0, stopped, start, history, capped)


_PLANS: dict[str, Plan] = {}  # plans made in this process, by what they depend on
#: the plans that ship with the package (``swarm/data/hindsight.json``, by :func:`plan_key`):
#: the default scenario's grids, so that neither ``swarm bound`` nor the row plans them again
SHIPPED_FILE = "hindsight.json"


def _current_plan(entry: dict[str, Any]) -> bool:
    return bool(entry.get("version") == HINDSIGHT_VERSION)


def shipped_plans() -> dict[str, dict[str, Any]]:
    return read_shipped(SHIPPED_FILE, _current_plan)


def plan_of(doc: dict[str, Any]) -> Plan:
    """A :class:`Plan` from its :meth:`Plan.as_dict` document."""
    return Plan(tuple((int(e), int(a), int(k), int(p)) for e, a, k, p in doc["entries"]),
                int(doc["tasks"]), float(doc["weight"]), str(doc["method"]),
                int(doc.get("moves", 0)), int(doc.get("improved", 0)),
                float(doc.get("seconds", 0.0)), bool(doc.get("stopped_early", False)),
                str(doc.get("start", "")), [(int(a), int(b)) for a, b in doc.get("history", [])],
                int(doc.get("capped", 0)))


def plan_key(setup: WorldSetup, limit_time: float, interval: float, seed: int, moves: int) -> str:
    """What a plan depends on, hashed (``repr`` of the setup's floats is exact)."""
    text = repr((setup, float(limit_time), float(interval), int(seed), int(moves),
                 HINDSIGHT_VERSION))
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def planned(setup: WorldSetup, *, limit_time: float, interval: float, seed: int, moves: int,
            time_limit_s: float) -> Plan:
    """:func:`plan`, memoized in this process (a run key and its run plan once)."""
    key = plan_key(setup, limit_time, interval, seed, moves)
    if key not in _PLANS and key in shipped_plans():
        _PLANS[key] = plan_of(shipped_plans()[key])
    if key not in _PLANS:
        _PLANS[key] = plan(setup, limit_time=limit_time, interval=interval, seed=seed,
                           moves=moves, time_limit_s=time_limit_s)
    return _PLANS[key]


def planned_params(algo: type[Algorithm], params: Params, setup: WorldSetup, *,
                   limit_time: float, interval: float, seed: int) -> Params:
    """``params`` with the offline plan filled in, for an algorithm that plans offline
    (``plans_offline``, the ``hindsight`` row) and has none yet; else ``params``."""
    if not getattr(algo, "plans_offline", False) or getattr(params, "plan", None):
        return params
    p = planned(setup, limit_time=limit_time, interval=interval, seed=seed,
                moves=int(getattr(params, "moves", 8)),
                time_limit_s=float(getattr(params, "time_limit_s", 900.0)))
    return params.model_copy(update={"plan": p.entries})
