"""The tables that ship with the package, solved once (docs/bounds.md): the bounds of the
shipped scenarios' default grids (``swarm/data/bounds.json``) and the hindsight plans of
the default scenario's settings (``swarm/data/hindsight.json``).

    python -m tools.bounds.ship            # solve the bounds missing from the table
    python -m tools.bounds.ship hindsight  # plan the hindsight settings missing
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from scenarios.resolve import resolve_run
from swarm.algorithms.hindsight import HindsightParams
from swarm.analysis.hindsight import plan_key, planned
from swarm.infra.atomic_files import atomic_write_text
from swarm.runtime.run import DEFAULT_SCENARIO, ResolvedRun, RunSpec
from tools.bounds.cache import SHIPPED_FILE, bound_key, bound_of, read_bounds

#: seconds for the integral solve of a shipped setting whose program has the paths in time
#: (Random_10 at one hour: HiGHS proves the optimum of the relaxation in about 150 s)
PATH_TIME_LIMIT_S = 300.0


def shipped_runs() -> list[ResolvedRun]:
    """The settings whose bounds ship (:func:`shipped_bounds`): every setting of
    ``swarm experiment all --quick`` (seed 0; the real data sets that are there), and the
    default scenario at seeds 0-4 at LimitTime 180 and 120 with Random_10 at 60 (the
    settings of docs/results.md and of a default ``swarm compare``)."""
    from tools.runs.experiment import QUICK_ALGOS, available_panels, cells_of, groups

    specs: list[RunSpec] = []
    for g in groups().values():
        group, _ = available_panels(g)
        specs += [c.spec("memory") for c in cells_of(group, QUICK_ALGOS[:1], [0])]
    for seed in range(5):
        specs += [RunSpec(scenario=DEFAULT_SCENARIO, seed=seed, limit_time=lt)
                  for lt in (180.0, 120.0)]
        specs.append(RunSpec(scenario="random_10", seed=seed, limit_time=60.0))
    return [resolve_run(s) for s in specs]


def ship(path: Path, *, time_limit_s: float = 20.0) -> None:
    """Solve the shipped settings missing from ``path`` (one at a time, each written at
    once) and drop the entries no shipped setting has: ``python -m tools.bounds.ship``."""
    have = read_bounds(path)
    todo: dict[str, ResolvedRun] = {}
    for run in shipped_runs():
        todo.setdefault(bound_key(run), run)
    table = {k: have[k] for k in todo if k in have}
    for n, (k, run) in enumerate(todo.items(), 1):
        if k in table:
            continue
        t0 = time.perf_counter()
        table[k] = bound_of(run, time_limit_s=time_limit_s)
        if table[k].get("path_columns") and str(table[k]["milp_status"]).startswith("time"):
            # a small program with the paths in time: worth the longer solve once, here
            table[k] = bound_of(run, time_limit_s=PATH_TIME_LIMIT_S)
        atomic_write_text(path, json.dumps(dict(sorted(table.items())), indent=1) + "\n")
        print(f"{n}/{len(todo)} {k}: {table[k]['upper_bound']:.4f} "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)
    atomic_write_text(path, json.dumps(dict(sorted(table.items())), indent=1) + "\n")


def hindsight_runs() -> list[ResolvedRun]:
    """The settings whose hindsight plans ship: the default scenario at seeds 0-4 at
    LimitTime 180 and 120, Random_10 at 60 (docs/results.md)."""
    return [resolve_run(RunSpec(scenario=sc, seed=seed, limit_time=lt)) for sc, lt in
            ((DEFAULT_SCENARIO, 180.0), (DEFAULT_SCENARIO, 120.0), ("random_10", 60.0))
            for seed in range(5)]


def ship_hindsight(path: Path) -> None:
    """Plan the shipped hindsight settings missing from ``path`` (each written at once)."""
    from swarm.analysis.hindsight import HINDSIGHT_VERSION

    try:
        table = json.loads(path.read_text()) if path.is_file() else {}
    except json.JSONDecodeError:
        table = {}
    # plans of another planner version are never served again: drop them
    table = {k: v for k, v in table.items() if v.get("version") == HINDSIGHT_VERSION}
    params = HindsightParams()
    for n, run in enumerate(hindsight_runs(), 1):
        spec, setup = run.spec, run.setup
        key = plan_key(setup, spec.limit_time, spec.interval, spec.seed, params.moves)
        if table.get(key, {}).get("version") == HINDSIGHT_VERSION:
            continue
        p = planned(setup, limit_time=spec.limit_time, interval=spec.interval, seed=spec.seed,
                    moves=params.moves, time_limit_s=params.time_limit_s)
        table[key] = {"setting": [str(spec.scenario), spec.seed, spec.limit_time,
                                  spec.interval], **p.as_dict()}
        atomic_write_text(path, json.dumps(table, separators=(",", ":")) + "\n")
        print(f"{n}/15 {spec.scenario} seed {spec.seed} LT {spec.limit_time:g}: {p.tasks} tasks "
              f"({p.method}, start {p.start}, {p.improved}/{p.moves} moves kept, "
              f"{p.seconds:.0f} s)", flush=True)


if __name__ == "__main__":
    data = Path(__file__).resolve().parent.parent / "swarm" / "data"
    if sys.argv[1:] == ["hindsight"]:
        ship_hindsight(data / "hindsight.json")
    else:
        ship(data / SHIPPED_FILE)
