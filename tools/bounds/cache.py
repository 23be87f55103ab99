"""Bounds and hindsight values as a library: one setting's (:func:`bound_of`,
:func:`hindsight_of`, what ``swarm bound`` prints) and a grid's cached ones, for the
``upper_bound`` column of ``swarm compare`` / ``swarm experiment`` (docs/bounds.md): one
bound per (scenario, scenario seed, LimitTime, Interval) -- it does not depend on the
radius --, kept in ``DIR/bounds.json`` so that a resumed grid does not solve them again,
beside the table that ships with the package.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from scenarios.builders import BUILDER_NAMES
from scenarios.convert import world_setup
from scenarios.generate import GENERATOR_NAMES
from scenarios.model import Scenario
from swarm.algorithms import get_algorithm
from swarm.algorithms.hindsight import HindsightParams
from swarm.analysis.bounds import BOUND_VERSION, upper_bound
from swarm.analysis.hindsight import plan_key, planned, planned_params, shipped_plans
from swarm.analysis.shipped import read_shipped
from swarm.infra.atomic_files import atomic_write_text
from swarm.infra.processes import Workers
from swarm.runtime.run import ResolvedRun, resolve_params
from swarm.runtime.spec import HostSpec, cell_km_of
from swarm.simulation import RunConfig, simulate_in_memory
from swarm.world import WorldSetup

#: seconds of integral solve per grid setting; past it the solver's dual bound (or the LP)
#: is used, which is still a bound
GRID_TIME_LIMIT_S = 5.0

#: bounds solved in this process, shared by the grids it runs (``swarm experiment all``)
_MEMO: dict[str, dict[str, Any]] = {}

#: what ``--bound`` of ``swarm compare`` / ``swarm experiment`` may do: ``solve`` (the
#: default) takes every bound it has (the grid's ``bounds.json``, the shipped table, this
#: process's) and solves only the settings still missing; ``cached`` never solves (a
#: missing setting gets an empty cell); ``off`` leaves the column empty
BOUND_MODES = ("solve", "cached", "off")

#: the shipped table: bounds of the shipped scenarios' default grids, solved once (keys
#: as in a grid's ``bounds.json``, so they carry the formulation's version)
SHIPPED_FILE = "bounds.json"


def shipped_bounds() -> dict[str, dict[str, Any]]:
    """The bounds that ship with the package (``swarm/data/bounds.json``), by key."""
    return read_shipped(SHIPPED_FILE, _solved)


def _solved(entry: dict[str, Any]) -> bool:
    return entry.get("upper_bound") is not None


def bound_of(run: ResolvedRun, *, routes: bool = False, epochs: bool = True,
             paths: bool = True, time_limit_s: float = 20.0,
             progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The bound document of one setting (what ``swarm bound`` prints)."""
    return _bound_doc(run.setup, run.scenario_name, run.scenario_seed, run.spec.radius,
                      run.config, routes=routes, epochs=epochs, paths=paths,
                      time_limit_s=time_limit_s, progress=progress)


def _bound_doc(setup: WorldSetup, name: str, scenario_seed: int, radius: float | None,
               config: RunConfig, *, routes: bool = False, epochs: bool = True,
               paths: bool = True, time_limit_s: float = 20.0,
               progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    t0 = time.perf_counter()
    b = upper_bound(setup, limit_time=config.limit_time, interval=config.interval,
                    time_limit_s=time_limit_s, routes=routes, epochs=epochs, paths=paths,
                    progress=progress)
    return {"scenario": name, "scenario_seed": scenario_seed, "radius": radius,
            "routes": routes, "epochs": epochs, "paths": paths, **b.as_dict(),
            "wall_s": time.perf_counter() - t0}


def shipped_bound(run: ResolvedRun) -> dict[str, Any] | None:
    """The shipped bound document of a setting (``swarm bound`` without options prints it),
    or None where none ships at this formulation."""
    doc = shipped_bounds().get(bound_key(run))
    return None if doc is None else {**doc, "radius": run.spec.radius, "shipped": True}


def hindsight_of(run: ResolvedRun, bound: dict[str, Any], *,
                 progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The hindsight optimum of a setting (the ``hindsight`` row's plan for the run's seed)
    beside its bound: the interval that holds the optimum, and whether the bound is proven
    tight (the plan reaches it)."""
    setup, config, seed = run.setup, run.config, run.spec.seed
    params = HindsightParams()
    key = plan_key(setup, config.limit_time, config.interval, seed, params.moves)
    if progress is not None:
        progress("hindsight: " + ("shipped plan" if key in shipped_plans() else
                                  "planning (exact search on small instances, else rollouts "
                                  "and large-neighbourhood search, HiGHS per epoch) ..."))
    t0 = time.perf_counter()
    p = planned(setup, limit_time=config.limit_time, interval=config.interval, seed=seed,
                moves=params.moves, time_limit_s=params.time_limit_s)
    n = bound["n_tasks"]
    rate = p.tasks / n if n else 0.0
    if progress is not None:
        progress(f"hindsight: {p.tasks} tasks achieved ({p.method}, {time.perf_counter() - t0:.1f} s)")
    return {"hindsight": rate, "hindsight_tasks": p.tasks,
            "hindsight_plan": {k: v for k, v in p.as_dict().items() if k != "entries"},
            "optimum_in": [rate, bound["upper_bound"]],
            "proven_tight": p.tasks >= bound["upper_bound_tasks"]}


def bound_key(run: ResolvedRun) -> str:
    """The key of a run's setting in the bound tables: the scenario, the scenario seed,
    LimitTime, Interval and the formulation's version. The scenario is its name where the
    name alone fixes the instance (a generator or builder: the shipped table's keys), and
    otherwise its content (a file or a document: the SHA-256 of the world it sets up), so
    a file that changes is another setting and never keeps the bound of what it held
    before. No radius: the bound holds for every radius (the world accepts any point), so
    one solve serves every radius of a setting."""
    scen = run.spec.scenario
    named = isinstance(scen, str) and scen.lower() in (*GENERATOR_NAMES, *BUILDER_NAMES)
    name = str(scen) if named else f"sha256:{world_digest(run.scenario_json)}"
    return json.dumps([name, run.scenario_seed, run.config.limit_time, run.config.interval,
                       BOUND_VERSION])


def world_digest(scenario_json: str) -> str:
    """SHA-256 of what a scenario document sets up for the bound: the area, the points
    and the agents without their radii (its name, meta and radio change no bound)."""
    doc = json.loads(scenario_json)
    world = {"area": [doc["width"], doc["height"]], "tasks": doc["tasks"],
             "charges": doc["charges"],
             "agents": {k: [{f: v for f, v in a.items() if f != "radius"} for a in doc[k]]
                        for k in ("uavs", "workers", "vehicles")}}
    text = json.dumps(world, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def read_bounds(path: Path) -> dict[str, Any]:
    """A grid's ``bounds.json`` (empty when missing or unreadable: solved again)."""
    try:
        cache = json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, json.JSONDecodeError):
        return {}
    return cache if isinstance(cache, dict) else {}


def _solve(scenario_json: str, scenario_seed: int, limit_time: float,
           interval: float) -> dict[str, Any]:
    """The bound document of one grid setting (in a solver process, or here with one
    job): from the resolved scenario document, never its name, so a solver solves what
    the grid resolved."""
    scenario = Scenario.model_validate_json(scenario_json)
    config = RunConfig(interval=interval, limit_time=limit_time)
    return _bound_doc(world_setup(scenario), scenario.name, scenario_seed, radius=None,
                      config=config, time_limit_s=GRID_TIME_LIMIT_S)


@dataclass
class BoundStats:
    """What attaching the bounds cost: settings solved here, their seconds, and the
    settings left without a bound (``--bound cached`` or a failed solve)."""

    solved: int = 0
    seconds: float = 0.0
    missing: int = 0


def attach_bounds(rows: Sequence[dict[str, Any]], runs: Sequence[ResolvedRun], out: Path, *,
                  jobs: int = 1, progress: bool = False, mode: str = "solve") -> BoundStats:
    """Set each row's ``upper_bound`` (fraction of tasks) from the bound of its run's setting.

    ``runs[i]`` is the run of ``rows[i]``. Bounds are cached in ``out/bounds.json``
    (written after each solve, so an interrupted grid keeps the ones it has), taken from
    the shipped table (:func:`shipped_bounds`) or from this process's earlier grids; with
    ``mode`` ``solve`` the settings still missing are solved in ``jobs`` processes, with
    ``cached`` they stay empty, and ``off`` attaches nothing. A setting whose bound cannot
    be computed gets an empty cell and a warning (and is tried again on the next resume).
    """
    if mode not in BOUND_MODES:
        raise ValueError(f"--bound {mode!r}: valid: {', '.join(BOUND_MODES)}")
    stats = BoundStats()
    if mode == "off":
        for row in rows:
            row["upper_bound"] = None
        return stats
    cache_path = out / "bounds.json"
    cache = read_bounds(cache_path)
    shipped = shipped_bounds()
    todo: dict[str, ResolvedRun] = {}
    dirty = False
    for run in runs:
        k = bound_key(run)
        if cache.get(k, {}).get("upper_bound") is not None:
            _MEMO.setdefault(k, cache[k])  # for later grids of this process
        elif k in _MEMO:
            cache[k] = _MEMO[k]  # solved for another grid in this process
            dirty = True
        elif k in shipped:
            cache[k] = _MEMO[k] = shipped[k]  # solved once, shipped with the package
            dirty = True
        elif mode == "solve":
            todo.setdefault(k, run)

    def done(k: str, doc: dict[str, Any] | None, failed: str | None) -> None:
        if doc is not None:
            stats.solved += 1
            cache[k] = _MEMO[k] = doc
            atomic_write_text(cache_path, json.dumps(cache, indent=1) + "\n")
        else:  # the grid's runs stay usable without their bound; a resume tries again
            print(f"swarm: warning: no bound for {k}: {failed}", file=sys.stderr)

    t0 = time.perf_counter()
    bar = tqdm(total=len(todo), desc="bounds", unit="setting",
               disable=not progress or not todo, dynamic_ncols=True)
    calls = ((k, (run.scenario_json, run.scenario_seed, run.config.limit_time,
                  run.config.interval)) for k, run in todo.items())
    # a solve sits in HiGHS for up to a minute and cannot be interrupted from inside: on
    # Ctrl-C or SIGTERM its process is killed outright (it writes nothing)
    try:
        with Workers(max(1, min(jobs, len(todo))), name="swarm-bound", on_sigterm="exit",
                     on_interrupt="kill") as pool:
            for k, doc, failed in pool.map(_solve, calls):
                done(k, doc, failed)
                bar.update()
    finally:
        bar.close()
    stats.seconds = time.perf_counter() - t0 if todo else 0.0
    if dirty:
        atomic_write_text(cache_path, json.dumps(cache, indent=1) + "\n")
    missing: set[str] = set()
    for row, run in zip(rows, runs, strict=True):
        k = bound_key(run)
        row["upper_bound"] = cache.get(k, {}).get("upper_bound")
        if row["upper_bound"] is None:
            missing.add(k)
    stats.missing = len(missing)
    return stats


def method_tasks(setup: WorldSetup, name: str, limit: float, interval: float) -> int:
    """Tasks a registered method completes on ``setup`` (memory runtime, seed 0)."""
    algo = get_algorithm(name)
    params = planned_params(algo, resolve_params(name, {}, limit), setup, limit_time=limit,
                            interval=interval, seed=0)
    world, _ = simulate_in_memory(setup, HostSpec(algo, params, 0, cell_km=cell_km_of(setup.agents)),
                                  RunConfig(interval=interval, limit_time=limit))
    return world.counters.tasks_done

