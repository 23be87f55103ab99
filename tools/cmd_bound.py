"""`swarm bound`: the sound upper bound on completion of a scenario (docs/bounds.md).

Also the cached bound of a grid's settings, for the ``upper_bound`` column of
``swarm compare`` / ``swarm experiment``: one bound per (scenario, scenario seed,
LimitTime, Interval) -- it does not depend on the radius --, kept in
``DIR/bounds.json`` so that a resumed grid does not solve them again.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from tqdm import tqdm

from scenarios.convert import world_setup
from scenarios.model import Scenario
from swarm.algorithms import get_algorithm
from swarm.atomic import atomic_write_text
from swarm.bounds import BOUND_VERSION, upper_bound
from swarm.children import stop_resource_tracker
from swarm.radio import RadioConfig
from swarm.runtime.memory import MemoryRuntime
from swarm.simulation import RunConfig, simulate
from swarm.world import WorldSetup
from tools.runner import DEFAULT_SCENARIO, RunSpec, resolve_params, resolve_scenario

#: seconds of integral solve per grid setting; past it the solver's dual bound (or the LP)
#: is used, which is still a bound
GRID_TIME_LIMIT_S = 5.0

#: bounds solved in this process, shared by the grids it runs (``swarm experiment all``)
_MEMO: dict[str, dict[str, Any]] = {}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    b = sub.add_parser("bound", help="sound upper bound on completion (LP/MILP relaxation)")
    b.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                   help=f"scenario file, generator or builder name (default {DEFAULT_SCENARIO})")
    b.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    b.add_argument("--scenario-seed", type=int, default=None,
                   help="instance of a generated scenario (default: --seed)")
    b.add_argument("--limit-time", type=float, default=180.0, help="mission length, minutes")
    b.add_argument("--interval", type=float, default=5.0, help="minutes between decisions")
    b.add_argument("--radius", type=float, default=None,
                   help="every agent's radius, km (default: the scenario's; the bound holds "
                        "for every radius)")
    b.add_argument("--routes", action="store_true",
                   help="route arcs instead of per-task trip bounds (larger, never looser)")
    b.add_argument("--no-epochs", dest="epochs", action="store_false",
                   help="leave out the decision-grid rows (faster, looser; default: with them)")
    b.add_argument("--time-limit", type=float, default=20.0,
                   help="seconds for the integral solve; past it the LP or dual bound is used")
    b.set_defaults(func=_bound)


def bound_of(scenario: str | Path | Scenario, scenario_seed: int, limit_time: float, interval: float,
             radius: float | None, *, routes: bool = False, epochs: bool = True,
             time_limit_s: float = 20.0) -> dict[str, Any]:
    """The bound document of one setting (what ``swarm bound`` prints)."""
    if scenario_seed < 0:
        raise ValueError(f"seed must be >= 0, got {scenario_seed}")
    scen = resolve_scenario(scenario, scenario_seed)
    if radius is not None:
        scen = scen.with_radius(radius)
    t0 = time.perf_counter()
    b = upper_bound(world_setup(scen), limit_time=limit_time, interval=interval,
                    time_limit_s=time_limit_s, routes=routes, epochs=epochs)
    return {"scenario": scen.name, "scenario_seed": scenario_seed, "radius": radius,
            "routes": routes, "epochs": epochs, **b.as_dict(),
            "wall_s": time.perf_counter() - t0}


def _bound(a: argparse.Namespace) -> int:
    sseed = a.seed if a.scenario_seed is None else a.scenario_seed
    doc = bound_of(a.scenario, sseed, a.limit_time, a.interval, a.radius, routes=a.routes,
                   epochs=a.epochs, time_limit_s=a.time_limit)
    print(json.dumps(doc, indent=1))
    return 0


def _key(spec: RunSpec) -> str:
    # no radius: the bound holds for every radius (the world accepts any point), so one
    # solve serves every radius of a setting
    sseed = spec.seed if spec.scenario_seed is None else spec.scenario_seed
    scen = spec.scenario
    name = (scen.model_dump_json() if isinstance(scen, Scenario) else str(scen))
    return json.dumps([name, sseed, spec.limit_time, spec.interval, BOUND_VERSION])


def _solve_setting(spec: RunSpec) -> dict[str, Any]:
    sseed = spec.seed if spec.scenario_seed is None else spec.scenario_seed
    return bound_of(spec.scenario, sseed, spec.limit_time, spec.interval, None,
                    time_limit_s=GRID_TIME_LIMIT_S)


def attach_bounds(rows: Sequence[dict[str, Any]], specs: Sequence[RunSpec], out: Path, *,
                  jobs: int = 1, progress: bool = False) -> None:
    """Set each row's ``upper_bound`` (fraction of tasks) from the bound of its run's setting.

    ``specs[i]`` is the run of ``rows[i]``. Bounds are cached in ``out/bounds.json``
    (written after each solve, so an interrupted grid keeps the ones it has); the
    settings still missing are solved in ``jobs`` processes. A setting whose bound cannot
    be computed gets an empty cell and a warning (and is tried again on the next resume).
    """
    cache_path = out / "bounds.json"
    try:
        cache: dict[str, Any] = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    except json.JSONDecodeError:
        cache = {}
    if not isinstance(cache, dict):
        cache = {}
    todo: dict[str, RunSpec] = {}
    for spec in specs:
        k = _key(spec)
        if cache.get(k, {}).get("upper_bound") is None:
            if k in _MEMO:
                cache[k] = _MEMO[k]  # solved for another grid in this process
            else:
                todo.setdefault(k, spec)

    def done(k: str, doc: dict[str, Any] | None, err: BaseException | None) -> None:
        if doc is not None:
            cache[k] = _MEMO[k] = doc
            atomic_write_text(cache_path, json.dumps(cache, indent=1) + "\n")
        else:  # the grid's runs stay usable without their bound; a resume tries again
            print(f"swarm: warning: no bound for {k}: {type(err).__name__}: {err}",
                  file=sys.stderr)

    bar = tqdm(total=len(todo), desc="bounds", unit="setting",
               disable=not progress or not todo, dynamic_ncols=True)
    if jobs <= 1 or len(todo) <= 1:
        for k, spec in todo.items():
            try:
                done(k, _solve_setting(spec), None)
            except Exception as err:
                done(k, None, err)
            bar.update()
    else:
        from tools.compare import _worker_init  # workers leave Ctrl-C to this process

        with ProcessPoolExecutor(max_workers=min(jobs, len(todo)),
                                 mp_context=mp.get_context("spawn"),
                                 initializer=_worker_init) as pool:
            futs = {pool.submit(_solve_setting, spec): k for k, spec in todo.items()}
            try:
                for fut in as_completed(futs):
                    try:
                        done(futs[fut], fut.result(), None)
                    except Exception as err:
                        done(futs[fut], None, err)
                    bar.update()
            except BaseException:  # Ctrl-C: keep what was solved, drop the rest
                for fut in futs:
                    fut.cancel()
                for proc in list(getattr(pool, "_processes", {}).values()):
                    with contextlib.suppress(ProcessLookupError):
                        proc.terminate()
                raise
            finally:
                stop_resource_tracker()
    bar.close()
    if not todo and any(_key(sp) in _MEMO for sp in specs):
        atomic_write_text(cache_path, json.dumps(cache, indent=1) + "\n")
    for row, spec in zip(rows, specs, strict=True):
        row["upper_bound"] = cache.get(_key(spec), {}).get("upper_bound")


def method_tasks(setup: WorldSetup, name: str, limit: float, interval: float) -> int:
    """Tasks a registered method completes on ``setup`` (memory runtime, seed 0)."""
    algo = get_algorithm(name)
    params = resolve_params(RunSpec(algorithm=name, limit_time=limit, interval=interval))
    runtime = MemoryRuntime(algo, params, 0, [a.id for a in setup.agents], RadioConfig(),
                            cell_km=max(a.radius for a in setup.agents))
    try:
        world, _ = simulate(setup, RunConfig(interval=interval, limit_time=limit), runtime)
    finally:
        runtime.close()
    return world.counters.tasks_done
