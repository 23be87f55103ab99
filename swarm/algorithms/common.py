"""Local reasoning shared by the methods that reduce the 5-D matching to two 3-D ones.

Everything here works on one agent's view and its neighbour table (the beacons
the radio delivered): constraints 6 and 7, the online-window filter, the UAV's
expected benefits R_task / R_charge (paper Eq. 6-19, docs/spec.md §4.2) and the action
sets P_i (docs/spec.md §4.3).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Annotated, Any

from pydantic import Field

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Algorithm, Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.views import EpochView, Kind, SelfState, SensedPoint

log = logging.getLogger(__name__)


def beacon_of(me: SelfState) -> Beacon:
    """The beacon of ``me``: each of :class:`Beacon`'s fields is ``me``'s field of that name
    (the kind as its number)."""
    values: list[Any] = [int(me.kind) if f == "kind" else getattr(me, f) for f in Beacon._fields]
    return Beacon(*values)


def neighbour_table(me_id: int, inbox: Iterable[Received]) -> dict[int, Beacon]:
    """Free neighbours by id, from the beacons delivered (busy agents take no part)."""
    table: dict[int, Beacon] = {}
    for r in inbox:
        m = r.msg
        if isinstance(m, Beacon) and m.id == r.sender and r.sender != me_id and not m.busy:
            table[r.sender] = m
    return table


def dist(ax: float, ay: float, bx: float, by: float) -> float:
    return math.hypot(ax - bx, ay - by)


class ChargeMemory:
    """Charge points this agent has sensed in earlier epochs (they do not move).

    Constraint 7 needs the nearest charge point to a task. An agent knows only
    what it senses and remembers (docs/spec.md §3), so the nearest point it remembers
    stands in: an upper bound on the true distance, hence conservative.
    """

    def __init__(self) -> None:
        self.known: dict[int, SensedPoint] = {}

    def extend(self, view: EpochView) -> EpochView:
        """Remember the charges in ``view``; return the view with ``known_charges`` filled."""
        for c in view.charges:
            self.known[c.id] = c
        return replace(view, known_charges=tuple(self.known[k] for k in sorted(self.known)))


def nearest_charge_distance(x: float, y: float, charges: Sequence[SensedPoint]) -> float:
    """Distance from (x, y) to the nearest of ``charges`` (inf if there are none)."""
    return min((dist(x, y, c.x, c.y) for c in charges), default=math.inf)


def task_feasible(me: SelfState, task: SensedPoint, charges: Sequence[SensedPoint],
                  now: float) -> bool:
    """Constraint 7 and the online window for a UAV choosing ``task``."""
    d = dist(me.x, me.y, task.x, task.y)
    back = nearest_charge_distance(task.x, task.y, charges)
    if d + task.cost + back > me.power + 1e-9:
        return False
    return now + d / me.speed + task.cost / me.speed <= me.downtime + 1e-9


def charge_feasible(me: SelfState, charge: SensedPoint, now: float) -> bool:
    """Constraint 6 and the online window for a UAV choosing ``charge``."""
    d = dist(me.x, me.y, charge.x, charge.y)
    return d <= me.power + 1e-9 and now + d / me.speed < me.downtime


def _nearest(points: Iterable[SensedPoint], x: float, y: float) -> SensedPoint | None:
    return min(points, key=lambda p: (dist(x, y, p.x, p.y), p.id), default=None)


def _nearest_partner(table: dict[int, Beacon], kind: Kind, x: float, y: float) -> Beacon | None:
    cands = [b for b in table.values() if b.kind == kind]
    return min(cands, key=lambda b: (dist(x, y, b.x, b.y), b.id), default=None)


@dataclass(frozen=True)
class ModeChoice:
    side: ActionKind  # TASK, CHARGE, or STAY when neither side is feasible
    r_task: float | None
    r_charge: float | None


def r_task(me: SelfState, task: SensedPoint, worker: Beacon | None, now: float) -> float:
    """Eq. 6-12: expected benefit of flying the nearest feasible task."""
    d = dist(me.x, me.y, task.x, task.y)
    u_time = d / me.speed  # Eq. 7
    w_time = dist(task.x, task.y, worker.x, worker.y) / worker.speed if worker else u_time  # Eq. 8
    task_time = max(u_time, w_time) + task.cost / me.speed  # Eq. 9
    left = me.downtime - now - task_time  # Eq. 10
    pow_sum = d + task.cost  # Eq. 6, 11
    return 1.0 - left / (me.downtime - me.uptime) * pow_sum / me.full_power  # Eq. 12


def r_charge(me: SelfState, charge: SensedPoint, vehicle: Beacon | None, now: float,
             assumed_rate: float) -> float:
    """Eq. 13-19: expected benefit of being charged at the nearest feasible charge point."""
    d = dist(me.x, me.y, charge.x, charge.y)
    u_time = d / me.speed  # Eq. 14
    if vehicle is not None:
        v_time = dist(charge.x, charge.y, vehicle.x, vehicle.y) / vehicle.speed  # Eq. 15
        rate = vehicle.charge_rate
    else:
        v_time, rate = u_time, assumed_rate
    charge_time = max(u_time, v_time) + (me.full_power - (me.power - d)) / rate  # Eq. 16
    left = me.downtime - now - charge_time  # Eq. 17
    gain = me.full_power - me.power  # Eq. 18
    return left / (me.downtime - me.uptime) * gain / me.full_power  # Eq. 19


def uav_mode(view: EpochView, table: dict[int, Beacon], assumed_rate: float) -> ModeChoice:
    """docs/spec.md §4.2: compare R_task and R_charge; infeasible sides drop out; ties go to the task."""
    me, now = view.me, view.t_min
    tasks = [t for t in view.tasks if task_feasible(me, t, view.known_charges, now)]
    charges = [c for c in view.charges if charge_feasible(me, c, now)]
    rt = rc = None
    t_opt = _nearest(tasks, me.x, me.y)
    if t_opt is not None:
        rt = r_task(me, t_opt, _nearest_partner(table, Kind.WORKER, t_opt.x, t_opt.y), now)
    c_opt = _nearest(charges, me.x, me.y)
    if c_opt is not None:
        rc = r_charge(me, c_opt, _nearest_partner(table, Kind.VEHICLE, c_opt.x, c_opt.y), now,
                      assumed_rate)
    if rt is None and rc is None:
        side = ActionKind.STAY
    elif rc is None or (rt is not None and rt >= rc):
        side = ActionKind.TASK
    else:
        side = ActionKind.CHARGE
    return ModeChoice(side, rt, rc)


def worker_task_ok(me: SelfState, task: SensedPoint, now: float, uav_speed: float) -> bool:
    """Online window of a worker: it can reach the task and stay through its execution."""
    d = dist(me.x, me.y, task.x, task.y)
    return now + d / me.speed + task.cost / uav_speed <= me.downtime + 1e-9


def reach_ok(me: SelfState, point: SensedPoint, now: float) -> bool:
    """Online window of a vehicle: it reaches the charge point before going offline."""
    return now + dist(me.x, me.y, point.x, point.y) / me.speed < me.downtime


@dataclass(frozen=True)
class ActionSet:
    """P_i: the side an agent plays on and the points it may choose, with distances."""

    side: ActionKind
    points: tuple[int, ...]
    distances: tuple[float, ...]

    def __len__(self) -> int:
        return len(self.points)


def action_set(view: EpochView, table: dict[int, Beacon], assumed_rate: float,
               nominal_uav_speed: float) -> tuple[ActionSet, ModeChoice | None]:
    """docs/spec.md §4.3: the action set of this agent (UAV mode by dimension reduction)."""
    me, now = view.me, view.t_min
    mode: ModeChoice | None = None
    if me.kind == Kind.UAV:
        mode = uav_mode(view, table, assumed_rate)
        if mode.side == ActionKind.TASK:
            pts = [t for t in view.tasks if task_feasible(me, t, view.known_charges, now)]
        elif mode.side == ActionKind.CHARGE:
            pts = [c for c in view.charges if charge_feasible(me, c, now)]
        else:
            pts = []
        side = mode.side
    elif me.kind == Kind.WORKER:
        uav_speed = max((b.speed for b in table.values() if b.kind == Kind.UAV),
                        default=nominal_uav_speed)
        pts = [t for t in view.tasks if worker_task_ok(me, t, now, uav_speed)]
        side = ActionKind.TASK
    else:
        pts = [c for c in view.charges if reach_ok(me, c, now)]
        side = ActionKind.CHARGE
    if not pts:
        return ActionSet(ActionKind.STAY, (), ()), mode
    pts.sort(key=lambda p: p.id)
    return ActionSet(side, tuple(p.id for p in pts),
                     tuple(dist(me.x, me.y, p.x, p.y) for p in pts)), mode


class ActionSetParams(Params):
    """The parameters of :func:`action_set`, shared by every method that builds P_i with it."""

    assumed_charge_rate: Annotated[float, Field(gt=0)] = Field(
        10.0, description="V_chargePow a UAV assumes when no vehicle is in range (Table 1)")
    nominal_uav_speed: Annotated[float, Field(gt=0)] = Field(
        1.0, description="UAV speed a worker assumes for a task's duration with no UAV in range")


class BeaconFirst(Algorithm):
    """The epoch skeleton of every method that opens an epoch with a beacon phase.

    Phase 0 remembers the sensed charge points and broadcasts the agent's beacon; a busy
    agent (executing or charging) commits stay at once and is silent afterwards: it takes
    no new decision (docs/spec.md §2) and is in nobody's neighbour table. Every later phase of a
    free agent goes to :meth:`step`, with ``self._phase`` already counting it (1 = the
    beacons are in). Subclasses set their per-epoch state in :meth:`reset`.
    """

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        super().__init__(agent_id, params, seed)
        self.memory = ChargeMemory()
        self._view: EpochView | None = None
        self._phase = 0
        self.rounds = 0
        self.committed: Action | None = None

    def on_epoch_start(self, view: EpochView) -> Step:
        view = self.memory.extend(view)
        self._view = view
        self._phase = 0
        self.rounds = 0
        self.committed = None
        self.hit_bound = False  # the epoch ended at the round cap (see settle)
        self.converged = False  # the epoch ended because the neighbourhood settled
        self.reset(view)
        if view.me.busy:
            self.committed = Action.stay()
            return Step(send=beacon_of(view.me), commit=self.committed, expect=frozenset())
        return Step(send=beacon_of(view.me))

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        view = self._view
        assert view is not None, "on_phase before on_epoch_start"
        self._phase += 1
        if view.me.busy:  # silent and deaf for the rest of the epoch: it stands
            return Step(expect=frozenset(), standing=1)
        return self.step(view, inbox)

    @property
    def epoch(self) -> int:
        return self._view.epoch if self._view is not None else -1

    def settle(self, quiet: bool, cap: int, action: Callable[[], Action],
               unit: str = "phases") -> Action | None:
        """The commit of a method that runs until its neighbourhood is quiet: ``action()``
        once ``quiet``, or when ``rounds`` reaches ``cap`` (flagged and logged); else None."""
        if quiet:
            self.converged = True
            return action()
        if self.rounds >= cap:
            self.hit_bound = True
            log.warning("%s agent %d: epoch %d hit max_rounds (%d %s) before settling",
                        self.name, self.agent_id, self.epoch, cap, unit)
            return action()
        return None

    def on_deadline(self) -> Action | None:
        """The decision deadline: commit :meth:`at_round_cap` (stay before the beacons are
        in: nothing is known yet), flagged as the round cap is (``hit_bound``)."""
        if self.committed is not None or self._view is None:
            return None
        act = self.at_round_cap() if self._phase >= 1 and not self._view.me.busy else None
        self.committed = act if act is not None else Action.stay()
        self.hit_bound = True
        return self.committed

    def at_round_cap(self) -> Action | None:
        """What this agent commits at its round cap, from its state after the phase it was
        last called in (at least phase 1: the beacons are in); None: stay."""
        return None

    def reset(self, view: EpochView) -> None:
        """Per-epoch state, before the beacon goes out (``view`` includes the memory)."""

    def step(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        """One phase of a free agent; ``self._phase`` is 1 when the beacons are in."""
        raise NotImplementedError
