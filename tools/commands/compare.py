"""`swarm compare`, `swarm experiment` and `swarm plot`."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm import limits
from swarm.infra.names import did_you_mean
from swarm.runtime.run import DEFAULT_SCENARIO, GRID_TRANSPORT, TRANSPORTS
from tools.commands import options
from tools.commands.run import add_plugin_option
from tools.runs.experiment import DATASETS, GROUP_NAMES, groups

if TYPE_CHECKING:  # (the rest is imported by the commands that use it)
    from tools.runs.compare import Cell, GridOutcome


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser("compare", help="algorithms x scenarios x seeds, in parallel processes",
                       description="Run every algorithm on every scenario at every seed (memory "
                                   "transport by default); write runs.csv and summary.csv into "
                                   "--out. Runs already in --out are read back, not repeated, and "
                                   "rows of earlier grids there are kept.")
    c.add_argument("--algos", required=True,
                   help="comma-separated algorithm names (each once: a name given twice, "
                        "here or in --scenarios or --radios, is an error)")
    c.add_argument("--scenarios", "--scenario", dest="scenarios", default=DEFAULT_SCENARIO,
                   metavar="LIST",
                   help="comma-separated scenario files, generator or builder names")
    c.add_argument("--seeds", default="0-4",
                   help="e.g. 0-4 or 0,2,7 (a set: 0-4,3 is 0-4; default 0-4)")
    c.add_argument("--out", type=Path, required=True, help="folder of the grid's results")
    c.add_argument("--jobs", type=int, default=None, help="parallel processes (default: cores)")
    options.mission_time(c, grid=True)
    options.radius(c)
    c.add_argument("--param", type=options.algo_name_value, action="append", default=[],
                   metavar="ALGO.NAME=VALUE",
                   help="a parameter of one algorithm's rows, e.g. llm.endpoint=URL or "
                        "hoas-paln.tau=2 (repeatable; default: each algorithm's defaults, "
                        "see `swarm algos`)")
    c.add_argument("--radios", default=None, metavar="LIST",
                   help="comma-separated radio profiles (swarm channel profiles): every run "
                        "under each (default: each scenario's radio)")
    options.decision_timing(c, grid=True)
    c.add_argument("--transport", default=GRID_TRANSPORT, choices=TRANSPORTS,
                   help="memory (lockstep, fast) or zenoh (real messaging)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    _bound_option(c)
    add_plugin_option(c)
    c.set_defaults(func=_compare)

    names = ", ".join(["all", *GROUP_NAMES])
    e = sub.add_parser("experiment", help=f"the paper's experiment groups: {names}",
                       description="Rerun one of the paper's experiment groups (Table 2) or "
                                   "analyses, or all of them: a grid per group under --out, its "
                                   "CSVs and its figure. Panels whose data cannot be had are "
                                   "skipped with a message; the exit code is 1 if any run failed.")
    e.add_argument("group", metavar="GROUP", help=names)
    e.add_argument("--quick", action="store_true",
                   help="1 seed, the core rows (greedy, hoas-raln, hoas-paln) and, unless "
                        "--scenarios says otherwise, the datasets but taxi; the bounds of its "
                        "settings ship with the package, so none is solved")
    e.add_argument("--seeds", default=None, help="seeds (default: 0-4; with --quick: 0)")
    e.add_argument("--algos", default=None,
                   help="comma-separated algorithms instead of the group's rows (default: the "
                        "group's)")
    e.add_argument("--scenarios", "--scenario", "--datasets", dest="datasets",
                   default=",".join(DATASETS), metavar="LIST",
                   help="scenarios of groups interval/limit/radius and of the analyses")
    e.add_argument("--limit-time", type=float, default=None,
                   help="shorten every run (not the limit group's own settings; default: "
                        "each group's)")
    e.add_argument("--out", type=Path, default=Path("runs/experiments"),
                   help="folder of the groups' results")
    e.add_argument("--jobs", type=int, default=None,
                   help="parallel processes (default: cores)")
    e.add_argument("--param", type=options.algo_name_value, action="append", default=[],
                   metavar="ALGO.NAME=VALUE",
                   help="a parameter of one algorithm's rows (repeatable; default: each "
                        "algorithm's defaults); the radios group has the llm row when "
                        "llm.endpoint is given (with llm.model)")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    _bound_option(e)
    add_plugin_option(e)
    e.set_defaults(func=_experiment)

    r = sub.add_parser("report", help="markdown table of a compare directory (docs/results.md)")
    r.add_argument("run_dir", type=Path, help="a compare folder (with runs.csv)")
    r.add_argument("--command", default=None,
                   help="the command that made it, for the header (default: the commands "
                        "`swarm compare` recorded in the folder's commands.txt, or one that "
                        "makes the same rows)")
    r.add_argument("--out", type=Path, default=None, help="file (default: print)")
    r.set_defaults(func=_report_cmd)

    p = sub.add_parser("plot", help="pictures of finished runs")
    ps = p.add_subparsers(dest="pcmd", required=True)
    t = ps.add_parser("trajectory", help="agents' paths, task and charge points of one run")
    t.add_argument("run_dir", type=Path, help="one run's folder (swarm run --out)")
    t.add_argument("--out", type=Path, default=None, help="PNG (default RUN_DIR/trajectory.png)")
    t.set_defaults(func=_plot_trajectory)
    o = ps.add_parser("completion", help="completion over simulated time, mean and 95 %% CI "
                                         "per algorithm",
                      description="Task completion over simulated time, a panel per "
                                  "scenario: for each algorithm (or each folder, with --label), "
                                  "the mean over its runs (seeds) with a 95 %% percentile "
                                  "bootstrap band where a line has 3 runs or more, each run "
                                  "drawn thin below that. Runs of different settings are never "
                                  "one line unless --pool asks for it.")
    o.add_argument("run_dirs", type=Path, nargs="+", metavar="DIR",
                   help="run folders and/or compare/experiment folders")
    o.add_argument("--out", type=Path, required=True, help="PNG file to write")
    o.add_argument("--label", action="append", default=None, metavar="NAME",
                   help="a line's name, once per DIR in the same order: each folder becomes "
                        "its own line (e.g. --label memory --label zenoh), even when both "
                        "ran the same algorithm (default: one line per algorithm)")
    o.add_argument("--pool", action="store_true",
                   help="pool runs of different settings (or scenarios) into one line per "
                        "algorithm, on purpose (default: a panel per scenario, and an error "
                        "naming the difference where one line would mix settings)")
    o.set_defaults(func=_plot_completion)


def _bound_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bound", choices=options.Choices("tools.bounds.cache", "BOUND_MODES"),
                   default="cached", metavar="{solve,cached,off}",
                   help="the upper_bound column: cached (default: the bounds cached in the "
                        "folder or shipped with the package; never solve, a missing setting "
                        "stays empty and is counted), solve (also solve the settings missing: "
                        "seconds to minutes each, docs/bounds.md), off (no bound)")


def _split(text: str, option: str) -> list[str]:
    """A comma-separated option's names; one given twice is an error naming the option."""
    from tools.runs.compare import distinct

    return distinct([x.strip() for x in text.split(",") if x.strip()], option)


def _compare(a: argparse.Namespace) -> int:
    from swarm.algorithms import get_algorithm
    from tools.outputs.tables import record_command
    from tools.runs.compare import Cell, parse_seeds, radio_cells, run_grid

    algos = _split(a.algos, "--algos")
    for name in algos:
        get_algorithm(name)  # unknown names: a clear error listing the valid ones
    seeds = parse_seeds(a.seeds)
    check_mission(a.limit_time, a.interval, a.radius)  # the grid's own numbers, up front
    overrides = tuple((k, v) for k, v in (("limit_time", a.limit_time), ("interval", a.interval),
                                          ("radius", a.radius)) if v is not None)
    label = ",".join(f"{k}={v:g}" for k, v in overrides)
    timing = tuple((k, v) for k, v in (("decision_time", a.decision_time),
                                       ("decision_deadline_s", a.decision_deadline_s),
                                       ("time_scale", a.time_scale)) if v is not None)
    label = ",".join(x for x in (label, *(f"{k}={v}" for k, v in timing
                                          if k != "time_scale")) if x)
    of_algo = _algo_params(a.param, algos)
    cells = [Cell(al, sc, s, ",".join(x for x in (label, rlabel) if x) or "default",
                  overrides + timing + rov + of_algo.get(al, ()))
             for rlabel, rov in radio_cells(_split(a.radios, "--radios") if a.radios else None)
             for sc in _split(a.scenarios, "--scenarios") for al in algos for s in seeds]
    outcome = run_grid(cells, a.out, jobs=a.jobs, transport=a.transport, progress=not a.quiet,
                       bound=a.bound, unresolved_is_bad_input=True)
    record_command(a.out, shlex.join(["swarm", *a.argv]))  # for `swarm report`'s header
    _report(outcome.failures, len(cells), outcome.resumed, a.out)
    _report_bounds(outcome, a.bound)
    return 1 if outcome.failures else 0


def check_mission(limit_time: float | None, interval: float | None,
                  radius: float | None) -> None:
    """A grid's --limit-time, --interval and --radius, checked before any cell runs: every
    cell would fail on them alike."""
    from swarm.simulation import RunConfig

    try:
        RunConfig(interval=options.INTERVAL_MIN if interval is None else interval,
                  limit_time=options.LIMIT_TIME_MIN if limit_time is None else limit_time)
    except ValueError as err:
        raise ValueError(f"--limit-time / --interval: {err}") from None
    if radius is not None and not 0 < radius <= limits.MAX_KM:  # (NaN too)
        raise ValueError(f"--radius must be > 0 km and at most {limits.MAX_KM:g} km, got "
                         f"{radius}")


def _algo_params(given: list[tuple[str, str, Any]], algos: list[str]
                 ) -> dict[str, tuple[tuple[str, Any], ...]]:
    """``--param ALGO.NAME=VALUE`` by algorithm, as a cell's ``algo_params`` override (JSON
    text: a cell is hashable), each algorithm's set checked before anything runs."""
    from swarm.agent.registry import make_params
    from swarm.algorithms import get_algorithm

    by: dict[str, dict[str, Any]] = {}
    for algo, name, value in given:
        if algo not in algos:
            raise ValueError(f"--param {algo}.{name}: {algo} is not one of --algos "
                             f"({', '.join(algos)})")
        by.setdefault(algo, {})[name] = value
    for algo, params in by.items():
        make_params(get_algorithm(algo), params)  # an unknown or bad value: one line, now
    return {algo: (("algo_params", json.dumps(params, sort_keys=True)),)
            for algo, params in by.items()}


def _report(failures: list[tuple[Cell, str]], total: int, resumed: int, out: Path,
            reused: int = 0) -> None:
    copied = f", {reused} of them copied from another group's identical run" if reused else ""
    print(f"{total - len(failures)}/{total} runs ({resumed} resumed{copied}) -> "
          f"{out / 'runs.csv'}, "
          f"{out / 'summary.csv'}")
    for cell, msg in failures:
        print(f"  failed: {cell.algorithm} on {cell.scenario} [{cell.setting}] seed {cell.seed}: "
              f"{msg}", file=sys.stderr)


def _report_bounds(outcome: GridOutcome, mode: str) -> None:
    if mode == "off":
        print("  bounds: off (no upper_bound column)")
        return
    print(f"  bounds: {outcome.bounds_solved} setting(s) solved in {outcome.bound_s:.1f} s, "
          "the rest cached or shipped"
          + (f"; {outcome.bounds_missing} setting(s) without a bound (--bound solve solves them)"
             if outcome.bounds_missing else ""))


def _experiment(a: argparse.Namespace) -> int:
    from swarm.agent.registry import make_params
    from swarm.algorithms import get_algorithm
    from swarm.infra.atomic_files import check_folder
    from tools.runs.compare import MAX_GRID_RUNS, capped_jobs, check_jobs, grid_pool, parse_seeds
    from tools.runs.experiment import plot_experiment, run_experiment, write_group_markdown

    names = list(groups()) if a.group == "all" else [a.group]
    if a.group != "all" and a.group not in groups():
        hint = did_you_mean(a.group, ["all", *groups()])
        raise ValueError(f"unknown experiment {a.group!r}{hint}; valid: all, "
                         f"{', '.join(groups())}")
    seeds = parse_seeds(a.seeds or ("0" if a.quick else "0-4"))
    given: dict[str, dict[str, Any]] = {}
    for algo, pname, value in a.param:
        given.setdefault(algo, {})[pname] = value
    for algo, params in given.items():
        make_params(get_algorithm(algo), params)  # an unknown or bad value: one line, now
    check_jobs(a.jobs)
    check_folder(a.out)
    failed = skipped = 0
    # one pool of workers for every group (started as the first group needs them): a
    # group's workers would otherwise start and import everything again, group by group
    with grid_pool(capped_jobs(a.jobs, MAX_GRID_RUNS)) as pool:  # (warns once, here)
        for name in names:
            run = run_experiment(name, a.out, seeds=seeds, quick=a.quick,
                                 algorithms=_split(a.algos, "--algos") if a.algos else None,
                                 datasets=_split(a.datasets, "--scenarios"), limit_time=a.limit_time,
                                 jobs=a.jobs, progress=not a.quiet, bound=a.bound, algo_params=given,
                                 whole_set=a.group == "all", pool=pool)
            for title, why in run.skipped:
                print(f"  skipped panel {name}/{title}: {why}", file=sys.stderr)
            skipped += len(run.skipped)
            total = len(run.outcome.rows) + len(run.outcome.failures)
            # failures first: a figure must never hide that some of its runs are missing
            _report(run.outcome.failures, total, run.outcome.resumed, run.out,
                    run.outcome.reused)
            _report_bounds(run.outcome, a.bound)
            failed += len(run.outcome.failures)
            if (png := plot_experiment(run)) is not None:
                print(f"wrote {png}")
            if (md := write_group_markdown(name, run.out)) is not None:
                print(f"wrote {md}")
    if failed or skipped:
        print(f"swarm experiment: {failed} run(s) failed, {skipped} panel(s) skipped",
              file=sys.stderr)
    return 1 if failed else 0


def _report_cmd(a: argparse.Namespace) -> int:
    from tools.outputs.tables import markdown
    from tools.runs.experiment import COMPARISON
    from tools.runs.single import emit_text

    emit_text(markdown(a.run_dir, a.command, COMPARISON) + "\n", a.out)
    return 0


def _plot_trajectory(a: argparse.Namespace) -> int:
    from tools.outputs.result_figures import plot_trajectory

    out = plot_trajectory(a.run_dir, a.out or a.run_dir / "trajectory.png")
    print(f"wrote {out}")
    return 0


def _plot_completion(a: argparse.Namespace) -> int:
    from tools.outputs.result_figures import plot_completion

    print(f"wrote {plot_completion(a.run_dirs, a.out, a.label, pool=a.pool)}")
    return 0
