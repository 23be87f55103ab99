"""What a learned policy sees: one observation builder for training (the PettingZoo
environment) and execution (the ``madl`` / ``qmix`` algorithms).

The observation of one agent is built from its :class:`EpochView` (with its charge
memory) and its neighbour table (the beacons the radio delivered), nothing else, as
fixed-size arrays:

* ``own`` (:data:`N_OWN`): kind, the side its action set is on, energy, time left in
  its online window, neighbours of each kind, how many candidates it has;
* ``cand`` (:data:`SLOTS` x :data:`N_CAND`): the :data:`K` nearest points of its action
  set P_i (:func:`swarm.algorithms.common.action_set`, which already applies
  constraints 6 and 7 and the online-window filter), then "stay" in the last slot; per
  slot the offset to the point, the nearest partner's distance and arrival time,
  partners near the point, same-kind rivals nearer to it, and what the point is worth;
* ``grid`` (:data:`CHANNELS` x :data:`GRID` x :data:`GRID`): an egocentric map of open
  tasks, charge points and free UAVs / workers / vehicles around the agent, from what it
  knows. With local knowledge that is what it senses and hears; with global knowledge
  (MADL, declared like the oracle's) the same map covers every point and agent in the
  window: the paper's "global distribution of tasks and charges".

The action mask marks the filled slots and "stay" (always allowed). The candidate
part is computed from the points and beacons within the agent's own radius in both
cases, so the actions stay local. Torch is imported only when a network is first used
(:mod:`swarm.algorithms.policy_net`); registering ``madl`` / ``qmix`` costs nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from swarm.agent.actions import Action, ActionKind
from swarm.agent.messages import Beacon
from swarm.agent.views import EpochView, Kind
from swarm.algorithms.common import action_set, dist

#: candidate points per agent (the nearest of P_i); slot K is "stay"
K = 8
SLOTS = K + 1
STAY = K
N_OWN = 12
N_CAND = 12
#: egocentric grid: GRID x GRID cells of CELL_KM, centred on the agent
GRID = 9
CELL_KM = 3.0
CHANNELS = 5
OBS_SIZE = N_OWN + SLOTS * N_CAND + CHANNELS * GRID * GRID
#: scales that keep the features near [0, 1] (minutes, km, counts)
_T_SCALE = 10.0
_WINDOW_SCALE = 60.0
_COUNT_SCALE = 10.0
_NONE_DIST = 2.0  # "no partner in range", in radii

_PARTNER = {(Kind.UAV, ActionKind.TASK): Kind.WORKER, (Kind.UAV, ActionKind.CHARGE): Kind.VEHICLE,
            (Kind.WORKER, ActionKind.TASK): Kind.UAV, (Kind.VEHICLE, ActionKind.CHARGE): Kind.UAV}


@dataclass(frozen=True)
class Observation:
    """One agent's observation and the actions its slots stand for."""

    vector: NDArray[np.float32]  # own | cand | grid, flattened (OBS_SIZE)
    mask: NDArray[np.int8]  # SLOTS: 1 = the slot may be chosen
    actions: tuple[Action, ...]  # SLOTS: the action each slot commits (stay where empty)

    def action(self, slot: int) -> Action:
        """The action of ``slot``; a masked or unknown slot means stay."""
        if 0 <= slot < SLOTS and self.mask[slot]:
            return self.actions[slot]
        return Action.stay()


def _within(view: EpochView, table: dict[int, Beacon]) -> tuple[EpochView, dict[int, Beacon]]:
    """The part of what the agent knows that lies within its own radius."""
    me, r = view.me, view.me.radius

    def near(x: float, y: float) -> bool:
        return math.hypot(me.x - x, me.y - y) <= r

    local = replace(view, tasks=tuple(p for p in view.tasks if near(p.x, p.y)),
                    charges=tuple(p for p in view.charges if near(p.x, p.y)),
                    known_charges=view.known_charges)
    return local, {k: b for k, b in table.items() if near(b.x, b.y)}


def empty_observation() -> Observation:
    """The observation of an agent that cannot decide (busy, offline): only "stay"."""
    mask = np.zeros(SLOTS, dtype=np.int8)
    mask[STAY] = 1
    return Observation(np.zeros(OBS_SIZE, dtype=np.float32), mask,
                       tuple(Action.stay() for _ in range(SLOTS)))


def observe(view: EpochView, table: dict[int, Beacon], *, assumed_charge_rate: float = 10.0,
            nominal_uav_speed: float = 1.0) -> Observation:
    """The observation of the agent of ``view`` with neighbour table ``table``."""
    me, now = view.me, view.t_min
    local, near = _within(view, table)
    aset, _mode = action_set(local, near, assumed_charge_rate, nominal_uav_speed)
    pts = {p.id: p for p in (local.tasks if aset.side == ActionKind.TASK else local.charges)}
    order = sorted(zip(aset.distances, aset.points, strict=True))[:K]
    r = me.radius if me.radius > 0 else 1.0

    own = np.zeros(N_OWN, dtype=np.float64)
    own[int(me.kind)] = 1.0
    own[3 + int(aset.side)] = 1.0
    if me.kind == Kind.UAV and me.full_power > 0:
        own[6] = me.power / me.full_power
    own[7] = min(max(me.downtime - now, 0.0), 4 * _WINDOW_SCALE) / _WINDOW_SCALE
    for b in near.values():
        own[8 + b.kind] += 1.0 / _COUNT_SCALE
    own[11] = len(order) / K

    cand = np.zeros((SLOTS, N_CAND), dtype=np.float64)
    actions: list[Action] = []
    mask = np.zeros(SLOTS, dtype=np.int8)
    partner_kind = _PARTNER.get((me.kind, aset.side))
    partners = [b for b in near.values() if b.kind == partner_kind]
    rivals = [b for b in near.values() if b.kind == me.kind]
    for slot, (d, pid) in enumerate(order):
        p = pts[pid]
        row = cand[slot]
        row[0] = 1.0
        row[2] = d / r
        row[3], row[4] = (p.x - me.x) / r, (p.y - me.y) / r
        row[5] = d / me.speed / _T_SCALE
        pd = sorted((dist(b.x, b.y, p.x, p.y), b.speed, b.id) for b in partners)
        if pd:
            row[6] = pd[0][0] / r
            row[7] = pd[0][0] / pd[0][1] / _T_SCALE
        else:
            row[6], row[7] = _NONE_DIST, _NONE_DIST
        row[8] = sum(1 for q in pd if q[0] <= r) / 5.0
        row[9] = sum(1 for b in rivals if dist(b.x, b.y, p.x, p.y) < d) / 5.0
        if aset.side == ActionKind.TASK:
            row[10] = p.cost / 5.0
            if me.kind == Kind.UAV and me.full_power > 0:
                back = min((dist(p.x, p.y, c.x, c.y) for c in view.known_charges), default=0.0)
                row[11] = (me.power - d - p.cost - back) / me.full_power
        elif me.kind == Kind.UAV:
            row[10] = (me.full_power - me.power) / me.full_power if me.full_power > 0 else 0.0
        else:  # a vehicle: the largest deficit among the UAVs near the point
            row[10] = max(((b.full_power - b.power) / b.full_power for b in partners
                           if b.full_power > 0 and dist(b.x, b.y, p.x, p.y) <= r), default=0.0)
        mask[slot] = 1
        actions.append(Action(aset.side, pid))
    actions.extend(Action.stay() for _ in range(SLOTS - len(actions)))
    cand[STAY, 1] = 1.0
    cand[STAY, 0] = 1.0
    mask[STAY] = 1

    grid = np.zeros((CHANNELS, GRID, GRID), dtype=np.float64)
    half = GRID * CELL_KM / 2.0
    chan = [0] * len(view.tasks) + [1] * len(view.charges) + [2 + b.kind for b in table.values()]
    if chan:
        xy = np.array([(p.x, p.y) for p in view.tasks] + [(p.x, p.y) for p in view.charges]
                      + [(b.x, b.y) for b in table.values()], dtype=np.float64)
        i = np.floor((xy[:, 0] - me.x + half) / CELL_KM).astype(np.int64)
        j = np.floor((xy[:, 1] - me.y + half) / CELL_KM).astype(np.int64)
        inside = (i >= 0) & (i < GRID) & (j >= 0) & (j < GRID)
        np.add.at(grid, (np.asarray(chan, dtype=np.int64)[inside], i[inside], j[inside]), 1.0 / 3.0)
    vec = np.concatenate([own, cand.ravel(), grid.ravel()]).astype(np.float32)
    return Observation(vec, mask, tuple(actions))


