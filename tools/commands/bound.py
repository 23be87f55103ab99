"""`swarm bound`: the sound upper bound on completion of a scenario and, beside it, the
hindsight optimum: the interval that holds the best any schedule can do (docs/bounds.md).
The solving and the caches are :mod:`tools.bounds.cache`."""

from __future__ import annotations

import argparse
import json
import sys
import time

from swarm.runtime.run import DEFAULT_SCENARIO, RunSpec
from tools.commands import options


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    b = sub.add_parser("bound", help="sound upper bound on completion (LP/MILP relaxation)")
    b.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                   help=f"scenario file, generator or builder name (default {DEFAULT_SCENARIO})")
    b.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    b.add_argument("--scenario-seed", type=int, default=None,
                   help="instance of a generated scenario (default: --seed)")
    options.mission_time(b)
    options.radius(b, "; the bound holds for every radius")
    b.add_argument("--routes", action="store_true",
                   help="route arcs instead of per-task trip bounds (larger, never looser)")
    b.add_argument("--no-epochs", dest="epochs", action="store_false",
                   help="leave out the decision-grid rows (faster, looser; default: with them)")
    b.add_argument("--no-paths", dest="paths", action="store_false",
                   help="leave out each agent's path in time (faster, looser; default: with "
                        "them where the program stays small)")
    b.add_argument("--time-limit", type=float, default=None,
                   help="seconds for the integral solve; past it the LP or dual bound is used "
                        "(default 20; given, the bound is solved even where it ships)")
    b.add_argument("--solve", action="store_true",
                   help="solve the bound even where it ships with the package (the default "
                        "scenario's and the quick set's settings)")
    b.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    b.add_argument("--no-hindsight", dest="hindsight", action="store_false",
                   help="leave out the hindsight optimum (an achieved schedule, planned offline "
                        "with everything known; shipped for the default scenario's grids)")
    b.set_defaults(func=_bound)


def _bound(a: argparse.Namespace) -> int:
    from scenarios.resolve import resolve_run
    from swarm.limits import MAX_SOLVE_S
    from tools.bounds.cache import bound_of, hindsight_of, shipped_bound

    if a.time_limit is not None and not 0 < a.time_limit <= MAX_SOLVE_S:  # (NaN too)
        raise ValueError(f"--time-limit must be > 0 and at most {MAX_SOLVE_S:g} seconds, "
                         f"got {a.time_limit}")
    run = resolve_run(RunSpec(scenario=a.scenario, seed=a.seed, scenario_seed=a.scenario_seed,
                              limit_time=a.limit_time, interval=a.interval, radius=a.radius))
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        print(f"swarm bound: {time.perf_counter() - t0:6.1f} s  {msg}", file=sys.stderr,
              flush=True)

    doc = None
    if not (a.solve or a.routes or not a.epochs or not a.paths or a.time_limit is not None):
        doc = shipped_bound(run)
        if doc is not None and not a.quiet:
            say("bound: shipped with the package (solved once at this formulation; --solve "
                "solves it again)")
    if doc is None:
        doc = bound_of(run, routes=a.routes, epochs=a.epochs, paths=a.paths,
                       time_limit_s=20.0 if a.time_limit is None else a.time_limit,
                       progress=None if a.quiet else say)
    if a.hindsight:
        doc.update(hindsight_of(run, doc, progress=None if a.quiet else say))
    print(json.dumps(doc, indent=1))
    return 0
