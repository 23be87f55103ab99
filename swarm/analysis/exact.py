"""The exact optimum of a small instance: every schedule, replayed in the real world.

A schedule is what the world accepts: at each epoch start ``k * interval`` every
online agent that is free (neither executing nor charging, not stranded) commits
*stay*, a task point (UAVs, workers) or a charge point (UAVs, vehicles). This
module enumerates every such commit of every free agent at every epoch, applies it
to a copy of :class:`swarm.world.World` and advances the copy to the next epoch
start, so the semantics are exactly the world's (partial moves, FCFS queues,
aborts at downtime, the LimitTime cut). It is a depth-first search with
memoization: two branches that reach the same world state at the same epoch
start have the same best future, so it is computed once.

Only commits that can change the world are branched on (exact reductions):

* busy, offline and stranded agents' commits are ignored by the world: one branch;
* a worker's charge commit and a vehicle's task commit are invalid, i.e. *stay*;
* a commit naming a task already done means *stay*, unless it is the agent's
  current target (then it is the same as keeping the target, also a branch).

The search stops early only where that is exact: when a branch completes every
task that is still open, no other branch can do better.

It is exponential in agents × epochs: use it on instances of a few agents, a few
tasks and a few epochs (:func:`random_small_setup` makes such instances).
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from swarm import rng
from swarm.agent.actions import Action, ActionKind
from swarm.agent.views import Kind
from swarm.limits import epoch_times
from swarm.world import AgentSpec, EpochClock, PointSpec, World, WorldSetup
from swarm.world.engine import Status, WorldCounters

Schedule = tuple[tuple[tuple[int, Action], ...], ...]  # per epoch: (agent id, action) commits


class SearchTooLarge(RuntimeError):
    """The instance needs more world states than the search was allowed."""


@dataclass(frozen=True)
class Exact:
    """The optimum, one schedule that reaches it and what the search cost."""

    tasks: int
    weight: float
    schedule: Schedule
    states: int  # distinct world states expanded
    branches: int  # joint commits simulated


def clone(world: World) -> World:
    """An independent copy of ``world`` (faster than ``deepcopy``; setup data is shared)."""
    c = copy.copy(world)
    d = c.__dict__
    for k, v in world.__dict__.items():
        if isinstance(v, list):
            d[k] = [set(x) if isinstance(x, set) else x for x in v]
        elif isinstance(v, np.ndarray):
            d[k] = v.copy()
        elif isinstance(v, WorldCounters):
            d[k] = replace(v, completion_times=list(v.completion_times))
        elif isinstance(v, dict | set):
            d[k] = copy.copy(v)
    return c


def _r(v: float) -> float:
    return round(float(v), 7)


def state_key(world: World) -> tuple[Any, ...]:
    """Everything the world's future depends on at an epoch start (not its counters).

    Pending events are determined by these: an arrival by position, target and
    speed; a completion by the work start, the cost and the UAV's speed; a
    charge's end by the work start, the energy and the rate; windows are fixed.
    """
    agents = tuple(
        (_r(world.x[i]), _r(world.y[i]), _r(world.energy[i]), int(world.status[i]),
         world.online[i], world.stranded[i], int(world.tgt_kind[i]), world.tgt[i],
         world.partner[i],
         _r(world.work_start[i]) if world.status[i] in (Status.TASKING, Status.CHARGING) else 0.0,
         _r(world.arrived_at[i]) if world.status[i] == Status.WAITING else 0.0)
        for i in range(len(world.specs)))
    return (_r(world.now), agents, tuple(bool(b) for b in world.task_done),
            tuple(world.task_exec))


def _options(world: World, i: int) -> list[Action]:
    """The commits of agent ``i`` that can lead to different worlds (see the module doc)."""
    if not world.online[i] or world.busy(i) or world.stranded[i]:
        return [Action.stay()]
    kind = int(world.kind[i])
    out = [Action.stay()]
    cur_kind, cur = world.tgt_kind[i], world.tgt[i]
    if kind != Kind.VEHICLE:
        for k in range(len(world.task_ids)):
            if not world.task_done[k] or (cur_kind == ActionKind.TASK and cur == k):
                out.append(Action.task(int(world.task_ids[k])))
    if kind != Kind.WORKER:
        for k in range(len(world.charge_ids)):
            out.append(Action.charge(int(world.charge_ids[k])))
    return out


def exact_optimum(setup: WorldSetup, *, limit_time: float, interval: float,
                  max_states: int = 200_000) -> Exact:
    """The most tasks any schedule completes (ties: the first found), by exhaustive replay.

    Raises :class:`SearchTooLarge` past ``max_states`` distinct world states.
    """
    times = epoch_times(interval, limit_time)
    memo: dict[tuple[Any, ...], tuple[int, float, Schedule]] = {}
    stats = {"branches": 0}

    def best(world: World, e: int) -> tuple[int, float, Schedule]:
        """(tasks, weight, schedule) of the best future of ``world`` at epoch ``e``'s start."""
        key = state_key(world)
        hit = memo.get(key)
        if hit is not None:
            return hit
        if len(memo) >= max_states:
            raise SearchTooLarge(f"more than {max_states} world states")
        nxt = times[e + 1] if e + 1 < len(times) else limit_time
        cap = int((~world.task_done).sum())
        ids = [int(world.ids[i]) for i in range(len(world.specs))]
        opts = [_options(world, i) for i in range(len(world.specs))]
        top: tuple[int, float, Schedule] = (-1, 0.0, ())
        d0, w0 = world.counters.tasks_done, world.counters.weight_done
        for joint in itertools.product(*opts):
            stats["branches"] += 1
            child = clone(world)
            commits = {a: act for a, act in zip(ids, joint, strict=True)
                       if act.kind != ActionKind.STAY or world.online[world.index_of[a]]}
            child.apply(commits)
            child.advance(nxt)
            gain = child.counters.tasks_done - d0
            wgain = child.counters.weight_done - w0
            if e + 1 < len(times):
                f_tasks, f_w, f_sched = best(child, e + 1)
            else:
                f_tasks, f_w, f_sched = 0, 0.0, ()
            cand = (gain + f_tasks, wgain + f_w,
                    (tuple((a, act) for a, act in zip(ids, joint, strict=True)
                           if act.kind != ActionKind.STAY), *f_sched))
            if cand[0] > top[0] or (cand[0] == top[0] and cand[1] > top[1] + 1e-12):
                top = cand
            if top[0] >= cap:  # every open task done: nothing can do better
                break
        memo[key] = top
        return top

    world = World(setup, limit_time=limit_time)
    if not times:
        return Exact(0, 0.0, (), 0, 0)
    world.advance(times[0])
    tasks, weight, sched = best(world, 0)
    return Exact(tasks, weight, sched, len(memo), stats["branches"])


def replay(setup: WorldSetup, schedule: Schedule, *, limit_time: float,
           interval: float) -> World:
    """A fresh world driven by ``schedule`` (epoch by epoch), advanced to LimitTime."""
    times = epoch_times(interval, limit_time)
    world = World(setup, limit_time=limit_time)
    for e, _t in EpochClock(world, times):
        if e < len(schedule):
            world.apply(dict(schedule[e]))
    return world


def random_small_setup(seed: int, *, uavs: int = 1, workers: int = 1, vehicles: int = 0,
                       tasks: int = 2, charges: int = 1, size: float = 5.0,
                       limit_time: float = 30.0, full_power: float = 12.0) -> WorldSetup:
    """A small random instance for exact comparisons (draws keyed by ``seed``).

    Agents get windows that overlap the mission only partly, UAVs a small range
    (so energy and charging matter), tasks costs of 1-4 km.
    """
    def u(purpose: str, *ids: int) -> float:
        return rng.uniform(seed, f"small-{purpose}", *ids)

    agents: list[AgentSpec] = []
    kinds = [Kind.UAV] * uavs + [Kind.WORKER] * workers + [Kind.VEHICLE] * vehicles
    speed = {Kind.UAV: 1.0, Kind.WORKER: 0.3, Kind.VEHICLE: 0.5}
    for i, kind in enumerate(kinds):
        up = round(u("up", i) * limit_time * 0.3, 1)
        down = round(up + limit_time * (0.5 + 0.7 * u("online", i)), 1)
        is_uav = kind == Kind.UAV
        full = full_power if is_uav else 0.0
        agents.append(AgentSpec(
            id=i, kind=kind, x=round(u("x", i) * size, 2), y=round(u("y", i) * size, 2),
            speed=speed[kind], radius=size * 2, uptime=up, downtime=down, full_power=full,
            power=round(full * (0.4 + 0.6 * u("power", i)), 2) if is_uav else 0.0,
            charge_rate=4.0 if kind == Kind.VEHICLE else 0.0))
    tp = tuple(PointSpec(k, round(u("tx", k) * size, 2), round(u("ty", k) * size, 2),
                         cost=float(1 + int(u("cost", k) * 4)),
                         weight=float(1 + int(u("w", k) * 3))) for k in range(tasks))
    cp = tuple(PointSpec(k, round(u("cx", k) * size, 2), round(u("cy", k) * size, 2))
               for k in range(charges))
    return WorldSetup(width=size, height=size, agents=tuple(agents), tasks=tp, charges=cp)
