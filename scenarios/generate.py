"""Generated scenarios Random_1 ... Random_27 (paper Table 1, Section 5.4).

Each row fixes the area, task and charge counts, online time, agent numbers
(workers, UAVs, vehicles), task cost and charging power; a range ``(a, b)``
means each task (or vehicle) draws its value uniformly from ``[a, b]``.
Positions are uniform over the area. Online windows follow docs/spec.md §1:
``uptime ~ U[0, span - online]``, ``downtime = uptime + online``.

Physical parameters the paper does not give live in :mod:`scenarios.defaults`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenarios import defaults
from scenarios.model import (
    ChargePoint,
    Scenario,
    ScenarioError,
    TaskPoint,
    Uav,
    Vehicle,
    Worker,
)
from swarm.rng import generator

Range = float | tuple[float, float]


@dataclass(frozen=True)
class GeneratorRow:
    """One row of Table 1."""

    width: int
    height: int
    tasks: int
    charges: int
    online_min: float
    workers: int
    uavs: int
    vehicles: int
    task_cost: Range = 3.0
    charge_rate: Range = 10.0


_D = {"width": 30, "height": 30, "tasks": 80, "charges": 20, "online_min": 60.0,
      "workers": 50, "uavs": 30, "vehicles": 20}


def _row(**changes: object) -> GeneratorRow:
    return GeneratorRow(**{**_D, **changes})  # type: ignore[arg-type]


TABLE_1: dict[str, GeneratorRow] = {
    "random_1": _row(),
    "random_2": _row(width=20, height=20),
    "random_3": _row(width=40, height=40),
    "random_4": _row(tasks=60),
    "random_5": _row(tasks=100),
    "random_6": _row(charges=15),
    "random_7": _row(charges=25),
    "random_8": _row(online_min=40.0),
    "random_9": _row(online_min=80.0),
    "random_10": _row(workers=30, uavs=20, vehicles=10),
    "random_11": _row(workers=70, uavs=40, vehicles=30),
    "random_12": _row(workers=30),
    "random_13": _row(workers=70),
    "random_14": _row(uavs=20),
    "random_15": _row(uavs=40),
    "random_16": _row(vehicles=10),
    "random_17": _row(vehicles=30),
    "random_18": _row(task_cost=2.0),
    "random_19": _row(task_cost=4.0),
    "random_20": _row(task_cost=(2.0, 3.0)),
    "random_21": _row(task_cost=(3.0, 4.0)),
    "random_22": _row(task_cost=(4.0, 5.0)),
    "random_23": _row(charge_rate=8.0),
    "random_24": _row(charge_rate=12.0),
    "random_25": _row(charge_rate=(6.0, 8.0)),
    "random_26": _row(charge_rate=(8.0, 10.0)),
    "random_27": _row(charge_rate=(10.0, 12.0)),
}

GENERATOR_NAMES: tuple[str, ...] = tuple(TABLE_1)


def _draw(rng: np.random.Generator, value: Range, n: int) -> list[float]:
    if isinstance(value, tuple):
        return [float(v) for v in rng.uniform(value[0], value[1], n)]
    return [float(value)] * n


MAX_SCALE = 2000.0  # 160,000 agents: more does not fit a run on one machine


def scaled(row: GeneratorRow, k: float) -> GeneratorRow:
    """``row`` with ``k`` times the agents, tasks and charge points on an area ``k`` times
    larger (each side times sqrt(k)): the same densities, so the same per-agent load."""
    if not (k > 0 and k <= MAX_SCALE):
        raise ValueError(f"scale must be in (0, {MAX_SCALE:g}], got {k}")
    side = math.sqrt(k)

    def n(v: int) -> int:
        return max(1, round(v * k)) if v else 0

    return GeneratorRow(width=max(1, round(row.width * side)),
                        height=max(1, round(row.height * side)), tasks=n(row.tasks),
                        charges=n(row.charges), online_min=row.online_min,
                        workers=n(row.workers), uavs=n(row.uavs), vehicles=n(row.vehicles),
                        task_cost=row.task_cost, charge_rate=row.charge_rate)


def generate(name: str, seed: int, scale: float = 1.0) -> Scenario:
    """The instance ``seed`` of generator ``name`` (``random_1`` ... ``random_27``), at
    ``scale`` times its agents, tasks and charge points on ``scale`` times the area."""
    if not isinstance(name, str):
        raise ScenarioError(f"a generator is a name (random_1 ... random_27), got "
                            f"{type(name).__name__} {name!r:.40}")
    key = name.lower()
    if key not in TABLE_1:
        raise ScenarioError(f"unknown generator {name!r}; valid: {', '.join(GENERATOR_NAMES)}")
    if seed < 0:
        raise ValueError(f"scenario seed must be >= 0, got {seed}")
    row = TABLE_1[key] if scale == 1 else scaled(TABLE_1[key], scale)
    label = key if scale == 1 else f"{key}-x{scale:g}"
    return generate_row(row, seed, label, GENERATOR_NAMES.index(key) + 1, generator_name=key,
                        extra_meta={"scale": scale} if scale != 1 else {})


def generate_row(row: GeneratorRow, seed: int, label: str, index: int, *,
                 generator_name: str | None = None,
                 extra_meta: dict[str, object] | None = None) -> Scenario:
    """Instance ``seed`` of a Table-1-style ``row`` named ``label`` (``index`` keys the
    draws). For rows the table does not have, e.g. other agent numbers."""
    rng = generator(seed, "scenario", index)
    w, h = float(row.width), float(row.height)

    def positions(n: int) -> np.ndarray:
        return np.column_stack([rng.uniform(0, w, n), rng.uniform(0, h, n)])

    def windows(n: int) -> list[tuple[float, float]]:
        up = rng.uniform(0, defaults.SPAN_MIN - row.online_min, n)
        return [(float(u), float(u) + row.online_min) for u in up]

    tasks_xy = positions(row.tasks)
    costs = _draw(rng, row.task_cost, row.tasks)
    tasks = [TaskPoint(id=i, x=float(x), y=float(y), cost=c)
             for i, ((x, y), c) in enumerate(zip(tasks_xy, costs, strict=True))]
    charges = [ChargePoint(id=i, x=float(x), y=float(y))
               for i, (x, y) in enumerate(positions(row.charges))]

    next_id = 0
    uavs = []
    for (x, y), (up, down) in zip(positions(row.uavs), windows(row.uavs), strict=True):
        uavs.append(Uav(id=next_id, x=float(x), y=float(y), speed=defaults.UAV_SPEED,
                        radius=defaults.RADIUS, uptime=up, downtime=down,
                        full_power=defaults.FULL_POWER, power=defaults.FULL_POWER))
        next_id += 1
    workers = []
    for (x, y), (up, down) in zip(positions(row.workers), windows(row.workers), strict=True):
        workers.append(Worker(id=next_id, x=float(x), y=float(y), speed=defaults.WORKER_SPEED,
                              radius=defaults.RADIUS, uptime=up, downtime=down))
        next_id += 1
    vehicles = []
    rates = _draw(rng, row.charge_rate, row.vehicles)
    for (x, y), (up, down), rate in zip(positions(row.vehicles), windows(row.vehicles), rates,
                                        strict=True):
        vehicles.append(Vehicle(id=next_id, x=float(x), y=float(y), speed=defaults.VEHICLE_SPEED,
                                radius=defaults.RADIUS, uptime=up, downtime=down,
                                charge_rate=rate))
        next_id += 1

    return Scenario(
        name=f"{label}-s{seed}", width=w, height=h, uavs=uavs, workers=workers,
        vehicles=vehicles, tasks=tasks, charges=charges,
        meta={"generator": generator_name or label, "scenario_seed": seed, "table_1": row.__dict__
              | {"task_cost": row.task_cost, "charge_rate": row.charge_rate}}
        | (extra_meta or {}),
    )
