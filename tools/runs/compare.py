"""Grids of runs (algorithms × scenarios × settings × seeds) in parallel processes.

Every run writes its own ``result.json`` atomically under ``DIR/runs/...`` as soon
as it finishes, so an interrupted grid loses nothing and a re-run resumes: runs
whose result already exists *with the same run key* are read back, not repeated. The
run key (``ResolvedRun.run_key``) hashes everything that determines a run, so a rerun with
other settings into the same folder runs again instead of reusing old results. ``runs.csv`` (one row
per run) and ``summary.csv`` (mean and 95 % confidence interval per algorithm,
scenario and setting: Student t for times and counts, a bootstrap interval ``_lo`` ..
``_hi`` inside [0, 1] for rates, :func:`rate_interval`) are written atomically at the
end; rows that an earlier grid wrote into the same folder are kept, so folders accumulate.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import shutil
import sys
import tempfile
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.resolve import resolve_run
from swarm.infra.atomic_files import atomic_write_text, check_folder, hold_folder
from swarm.infra.processes import Workers
from swarm.limits import MAX_ID
from swarm.measures import names, run_value
from swarm.runtime.run import GRID_TRANSPORT, ResolvedRun, RunSpec
from tools.runs.single import answers_all_failed, run_once, write_results

#: the columns of a grid's ``runs.csv``: the cell, every registry measure that is a CSV
#: column (swarm.measures, in its order), the bound and the llm row's figures
RUN_COLUMNS = ("algorithm", "scenario", "setting", "seed", *names(csv=True), "upper_bound",
               "host_load_per_core", "llm_requests", "llm_invalid", "llm_invalid_kinds", "llm_answer_s_p50",
               "llm_answer_s_p99", "llm_tokens")
SUMMARY_METRICS = ("completion_rate", "weighted_completion_rate", "epoch_wall_s_mean",
                   "agent_wall_s_p99", "critical_s_p50", "critical_s_p99", "cpu_s_total",
                   "rounds_mean", "frames_sent", "mean_moving_distance_km",
                   "coupling_strength", "charging_events", "deadline_cuts", "collision_share",
                   "airtime_busiest_s", "negotiation_min_per_agent", "upper_bound",
                   "llm_requests", "llm_invalid", "llm_answer_s_p50", "llm_answer_s_p99")


@dataclass(frozen=True)
class Cell:
    """One run of a grid: an algorithm on a scenario with settings, at one seed."""

    algorithm: str
    scenario: str
    seed: int
    setting: str = "default"  # label of the overrides, e.g. "interval=10"
    overrides: tuple[tuple[str, Any], ...] = ()

    def spec(self, transport: str) -> RunSpec:
        kw = dict(self.overrides)
        for k in ("algo_params", "radio"):
            if isinstance(kw.get(k), str):  # (JSON text: what keeps a cell hashable)
                kw[k] = json.loads(kw[k])
        params = kw.pop("algo_params", {})
        return RunSpec(scenario=self.scenario, algorithm=self.algorithm, seed=self.seed,
                       transport=transport, algo_params=dict(params), **kw)

    def folder(self, root: Path) -> Path:
        safe = self.setting.replace("/", "_").replace("=", "-").replace(",", "_")
        return root / "runs" / self.scenario.replace("/", "_") / safe / self.algorithm / (
            f"seed{self.seed}")


#: a grid has at most this many runs (and a seed list this many seeds): checked before
#: anything is allocated, so a typo such as ``--seeds 0-1000000000`` is an error, not a
#: machine out of memory
MAX_GRID_RUNS = 100_000


def radio_cells(radios: Sequence[str | Mapping[str, Any]] | None
                ) -> list[tuple[str, tuple[tuple[str, Any], ...]]]:
    """The grid's radio dimension: for each radio (a shipped profile's name, or a profile
    document), its setting label and its cell override; one unlabelled entry when no
    radio is asked for (each scenario's own radio)."""
    if not radios:
        return [("", ())]
    out: list[tuple[str, tuple[tuple[str, Any], ...]]] = []
    for r in radios:
        prof: str | dict[str, Any]
        if isinstance(r, str):
            name, prof = r, r
        elif isinstance(r, Mapping) and isinstance(r.get("name"), str):
            name, prof = str(r["name"]), dict(r)
        else:
            raise ValueError(f"a radio is a profile's name or a profile document with a "
                             f"name, got {r!r:.60}")
        out.append((f"radio={name}", (("radio", json.dumps({"profile": prof},
                                                           sort_keys=True)),)))
    distinct([label for label, _ in out], "radios")
    return out


def distinct(names: Sequence[str], what: str) -> list[str]:
    """``names`` (a grid's algorithms, scenarios or radios) as given, or the one-line error
    naming one given twice: each would be run again under the same folder, and counted
    again in the summary's mean and confidence interval as if it were another sample."""
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise ValueError(f"{what}: {n!r} is given twice")
        seen.add(n)
    return list(names)


def parse_seeds(text: str) -> list[int]:
    """``0-4`` -> [0, 1, 2, 3, 4]; ``0,3,7`` -> [0, 3, 7]."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                if hi - lo + 1 + len(seeds) > MAX_GRID_RUNS:
                    raise OverflowError(hi - lo + 1 + len(seeds))
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except OverflowError as err:
            raise ValueError(f"seeds {text!r}: {err.args[0]} seeds, more than the limit of "
                             f"{MAX_GRID_RUNS} runs of a grid") from None
        except ValueError:
            raise ValueError(f"seeds {text!r}: expected e.g. '0-4' or '0,2,5'") from None
        if len(seeds) > MAX_GRID_RUNS:
            raise ValueError(f"seeds {text!r}: more than the limit of {MAX_GRID_RUNS} runs of "
                             f"a grid")
    if not seeds or min(seeds) < 0:
        raise ValueError(f"seeds {text!r}: need at least one seed, all >= 0")
    if max(seeds) > MAX_ID:
        raise ValueError(f"seeds {text!r}: {max(seeds)} is more than the largest seed, "
                         f"{MAX_ID}")
    return sorted(set(seeds))


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def capped_jobs(jobs: int | None, cells: int, *, warn: bool = True) -> int:
    """Worker processes for ``cells`` runs: ``jobs`` (default: one per usable core), never
    more than the cells, and never more than the usable cores -- a grid's runs are CPU
    bound, so more processes only share the cores and take memory (``--jobs 10000``
    started up to one interpreter per cell): capped with a warning (``warn`` False: the
    caller has warned, or will)."""
    cores = usable_cores()
    if warn and jobs is not None and jobs > cores:
        print(f"warning: --jobs {jobs} is more than the {cores} cores this process may use; "
              f"running {min(cores, max(cells, 1))} worker process(es)", file=sys.stderr)
    return max(1, min(jobs or cores, cores, max(cells, 1)))


def row_of(cell: Cell, r: dict[str, Any]) -> dict[str, Any]:
    """The ``runs.csv`` row of a cell's result document."""
    return {"algorithm": cell.algorithm, "scenario": cell.scenario, "setting": cell.setting,
            "seed": cell.seed, **{k: _value(r, k) for k in names(csv=True)},
            "host_load_per_core": r.get("host_load_per_core"),  # (older results: none)
            **llm_columns(r["decision"].get("llm"))}


def _value(r: dict[str, Any], name: str) -> Any:
    v = run_value(r, name)
    if v is None:  # a result from an older version: read again (run again) on a resume
        raise KeyError(name)
    return v


def llm_columns(llm: dict[str, Any] | None) -> dict[str, Any]:
    """The llm row's figures as runs.csv columns (None for the other rows)."""
    if not llm:
        return dict.fromkeys(("llm_requests", "llm_invalid", "llm_invalid_kinds",
                              "llm_answer_s_p50", "llm_answer_s_p99", "llm_tokens"))
    inv = llm.get("invalid", {})
    return {"llm_requests": llm["requests"], "llm_invalid": sum(inv.values()),
            "llm_invalid_kinds": " ".join(f"{k}={v}" for k, v in sorted(inv.items())),
            "llm_answer_s_p50": llm["answer_s_p50"], "llm_answer_s_p99": llm["answer_s_p99"],
            "llm_tokens": llm["tokens"]}


def _resolved(cell: Cell, transport: str) -> ResolvedRun | str:
    """The cell's resolved run (its scenario read and resolved here, once: the worker runs
    this very document, so a file changed meanwhile cannot split a run from its key), or
    why it cannot be resolved (the cell then fails with that message)."""
    try:
        return resolve_run(cell.spec(transport))
    except Exception as err:
        return str(err)


def _execute(cell: Cell, root: str, run: ResolvedRun | str) -> dict[str, Any]:
    """Run one cell and write its folder (in a grid worker, or here with one job): its
    ``runs.csv`` row. A SIGTERM (the grid interrupted) unwinds the run: its runtime closes
    and its files are written whole or not at all."""
    if isinstance(run, str):  # the cell did not resolve: a failed row with the reason
        raise ValueError(run)
    def keep(result: dict[str, Any]) -> None:  # (signals held: whole, and never lost)
        result["run_key"] = run.run_key
        write_results(result, cell.folder(Path(root)))

    result = run_once(run, on_complete=keep)
    if (why := answers_all_failed(result)) is not None:  # ran on the fallback alone
        raise AgentErrors(why)
    if result["agent_errors"]:  # kept for inspection, but not a row: its figures mislead
        raise AgentErrors(f"{result['agent_errors']} agent errors ({result['invalid_commits']} "
                          f"invalid commits, {result['phase_timeouts']} phase timeouts); see "
                          f"`swarm run` of this cell for the first traceback")
    return row_of(cell, result)


class AgentErrors(RuntimeError):
    """A run finished, but some of its agents raised: a failed row of a grid."""


@dataclass
class GridOutcome:
    rows: list[dict[str, Any]] = field(default_factory=list)
    failures: list[tuple[Cell, str]] = field(default_factory=list)
    resumed: int = 0  # finished before this call (in this grid, or copied: ``reused``)
    reused: int = 0  # of those, copied from another grid's identical run
    bounds_solved: int = 0  # settings whose bound this call solved (the rest were cached)
    bound_s: float = 0.0  # wall seconds spent solving them
    bounds_missing: int = 0  # settings left without a bound (``--bound cached``/``off``)


def _finished(folder: Path, key: str | None) -> dict[str, Any] | None:
    """The result in ``folder`` if it is the run ``key`` names, else None."""
    f = folder / "result.json"
    if key is None or not f.is_file():
        return None
    try:
        done = json.loads(f.read_text())
        if not isinstance(done, dict) or done.get("run_key") != key:
            return None
        # an interrupted run, or one whose agents raised, is run again (a result written
        # before results had a status is a finished run: only those were written)
        complete = done.get("status", "complete") == "complete"
        return done if complete and not done.get("agent_errors") else None
    except (OSError, json.JSONDecodeError):
        return None  # a result from an older format or a damaged file: run it again


def result_index(roots: Iterable[Path]) -> dict[str, Path]:
    """run key -> folder of every finished run under ``roots`` (``*/runs/**/result.json``
    of earlier grids): the runs another grid can reuse instead of running them again."""
    index: dict[str, Path] = {}
    for root in roots:
        for f in sorted(root.glob("runs/**/result.json")):
            try:
                key = json.loads(f.read_text()).get("run_key")
            except (OSError, json.JSONDecodeError, AttributeError):
                continue
            if isinstance(key, str):
                index.setdefault(key, f.parent)
    return index


def _adopt(src: Path, dst: Path) -> None:
    """Copy a finished run's folder into this grid: into a fresh temporary folder first,
    then renamed into place, so an interrupted copy leaves no half-written run."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", dir=dst.parent))
    try:
        for f in src.iterdir():
            if f.is_file():
                shutil.copyfile(f, tmp / f.name)
        if dst.exists():
            shutil.rmtree(dst)
        tmp.rename(dst)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def check_jobs(jobs: int | None) -> None:
    """``--jobs`` given as less than one: the one-line error, before any process starts."""
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int)):
        raise ValueError(f"--jobs must be a whole number of processes, got {jobs!r:.40}")
    if jobs is not None and jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {jobs} (leave it out for one per "
                         f"core)")


def run_grid(cells: Sequence[Cell], out: Path, *, jobs: int | None = None,
             transport: str = GRID_TRANSPORT, progress: bool = True, desc: str = "runs",
             reuse: Mapping[str, Path] | None = None, bound: str = "solve",
             unresolved_is_bad_input: bool = False, pool: Workers | None = None) -> GridOutcome:
    """Run every cell (resuming finished ones) and write ``runs.csv`` and ``summary.csv``.

    ``unresolved_is_bad_input``: when no cell resolves, raise the first cell's reason as a
    ValueError before anything runs (the command line's ``swarm compare``: its options
    are wrong); otherwise such cells are failed rows (the API says so in its own words).

    ``bound`` says where the ``upper_bound`` column comes from
    (:data:`tools.bounds.cache.BOUND_MODES`: ``solve`` solves only what no cache has).

    ``reuse`` maps run keys to folders of runs finished elsewhere (:func:`result_index`):
    a cell whose key is there is copied, not run again (the same key is the same run:
    the same schedule digest; its timings are that run's).

    ``pool``: worker processes to run the cells in, started by the caller and left open
    (``swarm experiment all`` runs every group in one pool, so each group does not start
    and import its workers again); without it, a pool of ``jobs`` is started here and
    ended when the grid ends."""
    if not cells:
        raise ValueError("the grid is empty: no algorithm, scenario or seed to run (check "
                         "--algos, --scenarios and --seeds)")
    if len(cells) > MAX_GRID_RUNS:
        raise ValueError(f"the grid has {len(cells)} runs, more than the limit of "
                         f"{MAX_GRID_RUNS}")
    check_jobs(jobs)
    check_folder(out)
    seen: set[tuple[str, str, str, int]] = set()
    for c in cells:  # (one run twice: one folder, and one sample counted twice)
        if (ident := (c.algorithm, c.scenario, c.setting, c.seed)) in seen:
            raise ValueError(f"the grid has one run twice: {c.algorithm} on {c.scenario} "
                             f"[{c.setting}] seed {c.seed}")
        seen.add(ident)
    out.mkdir(parents=True, exist_ok=True)
    # two grids writing one folder would each write runs.csv from the rows it read when it
    # started, and the later one would drop the other's rows
    with hold_folder(out, f"{out}: another grid (a swarm compare or experiment) is running "
                          f"there; wait for it to end, or give another --out"):
        return _run_grid(cells, out, jobs=jobs, transport=transport, progress=progress,
                         desc=desc, reuse=reuse, bound=bound,
                         unresolved_is_bad_input=unresolved_is_bad_input, pool=pool)


def _run_grid(cells: Sequence[Cell], out: Path, *, jobs: int | None, transport: str,
              progress: bool, desc: str, reuse: Mapping[str, Path] | None, bound: str,
              unresolved_is_bad_input: bool, pool: Workers | None) -> GridOutcome:
    """:func:`run_grid` once its arguments are checked and ``out`` is held."""
    earlier_rows = _earlier_rows(out / "runs.csv")  # a damaged file stops the grid here
    outcome = GridOutcome()
    todo: list[Cell] = []
    runs: dict[Cell, ResolvedRun | str] = {}
    for c in cells:
        runs[c] = _resolved(c, transport)
    if unresolved_is_bad_input and all(isinstance(r, str) for r in runs.values()):
        # no cell resolves: the grid's own options are wrong (a seed, the mission, a radius,
        # a parameter, every scenario), not one scenario: bad input, said before anything runs
        raise ValueError(next(iter(runs.values())))
    for c in cells:
        run = runs[c]
        key = None if isinstance(run, str) else run.run_key
        done = _finished(c.folder(out), key)
        if done is None and key is not None and reuse and key in reuse:
            src = reuse[key]
            if src.resolve() != c.folder(out).resolve() and _finished(src, key) is not None:
                _adopt(src, c.folder(out))
                done = _finished(c.folder(out), key)
                outcome.reused += done is not None
        if done is not None:
            try:
                outcome.rows.append(row_of(c, done))
                outcome.resumed += 1
                continue
            except (KeyError, TypeError, AttributeError):
                pass  # a result from an older format: run it again
        todo.append(c)
    # the bounds may be many when runs are not (a caller with its own pool has warned)
    bound_jobs = capped_jobs(jobs, len(cells), warn=pool is None)
    jobs = max(1, min(bound_jobs, len(todo)))
    from tqdm import tqdm

    bar = tqdm(total=len(cells), initial=outcome.resumed, desc=desc, unit="run",
               disable=not progress, dynamic_ncols=True)
    # a Ctrl-C or SIGTERM stops the runs in flight (they unwind, writing nothing half) and
    # keeps every finished one (swarm.infra.processes)
    try:
        # (a caller's pool is left open: only one started here is ended here)
        with contextlib.nullcontext(pool) if pool is not None else grid_pool(jobs) as workers:
            for c, row, failed in workers.map(_execute, ((c, (c, str(out), runs[c]))
                                                         for c in todo)):
                if failed is None:
                    outcome.rows.append(row)
                else:  # one bad run must not lose the others
                    outcome.failures.append((c, failed))
                bar.update()
    finally:
        bar.close()  # (its line ends before an interrupt's one line)
    order = {(c.algorithm, c.scenario, c.setting, c.seed): k for k, c in enumerate(cells)}
    outcome.rows.sort(key=lambda r: order.get(
        (r["algorithm"], r["scenario"], r["setting"], r["seed"]), len(order)))
    # the sound bound of each run's setting (docs/bounds.md), solved once and cached
    from tools.bounds.cache import attach_bounds

    # (a row is only ever made from a cell that resolved)
    row_runs = [runs[cells[order[(r["algorithm"], r["scenario"], r["setting"], r["seed"])]]]
                for r in outcome.rows]
    bst = attach_bounds(outcome.rows, [r for r in row_runs if isinstance(r, ResolvedRun)],
                        out, jobs=bound_jobs, progress=progress, mode=bound)
    outcome.bounds_solved, outcome.bound_s, outcome.bounds_missing = (
        bst.solved, bst.seconds, bst.missing)
    # rows of earlier grids into the same folder stay: a rerun with another grid adds to
    # runs.csv instead of shrinking it (this grid's rows replace their own earlier ones)
    mine = set(order)
    earlier = [r for r in earlier_rows
               if (r["algorithm"], r["scenario"], r["setting"], int(r["seed"])) not in mine]
    all_rows = earlier + outcome.rows
    write_csv(out / "runs.csv", RUN_COLUMNS, all_rows)
    summary = summarize(all_rows)
    write_csv(out / "summary.csv", tuple(summary[0]) if summary else ("algorithm",), summary)
    return outcome


def grid_pool(jobs: int) -> Workers:
    """The worker processes of a grid's runs (a context manager: :class:`Workers`)."""
    return Workers(jobs, name="swarm-grid")


def _earlier_rows(path: Path) -> list[dict[str, Any]]:
    """The rows an earlier grid wrote into ``path`` (``runs.csv``), read strictly: a file
    cut short or damaged is an error naming its line (before the grid runs), never rows
    padded with empty fields that would then be written back as figures."""
    if not path.is_file():
        return []
    try:
        rows = read_table(path, ("algorithm", "scenario", "setting", "seed"))
    except ValueError as err:
        raise ValueError(f"{err}; the runs below {path.parent / 'runs'} are kept: move "
                         f"{path.name} away and run again to rewrite it") from None
    return [dict(r) for r in rows if r["seed"].isdigit()]


def ci95(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student t)."""
    n = len(values)
    m = sum(values) / n
    if n < 2:
        return m, 0.0
    from scipy import stats  # (imported where the interval is computed: a quarter second)

    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    return m, float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)


#: metrics that are rates (a share in [0, 1]): their interval is a bootstrap one, clipped
RATE_METRICS = ("completion_rate", "weighted_completion_rate")


def rate_interval(values: Sequence[float], *, resamples: int = 2000) -> tuple[float, float, float]:
    """Mean of rates and its 95 % percentile-bootstrap interval over the runs.

    Every bootstrap mean lies between the smallest and the largest value, so the interval
    never leaves [0, 1] for rates (a Student-t interval does: 0.9 and 1.0 give 0.95 ± 0.64).
    The resampling is seeded by nothing but the values, so the same runs always give the
    same interval. One run: the interval is the value itself (say "n = 1", not "± 0")."""
    n = len(values)
    arr = np.asarray(values, dtype=np.float64)
    m = float(arr.mean())
    if n < 2:
        return m, m, m
    rng = np.random.default_rng(int.from_bytes(hashlib.sha256(arr.tobytes()).digest()[:8], "big"))
    means = arr[rng.integers(0, n, size=(resamples, n))].mean(axis=1)
    lo, hi = np.quantile(means, [0.025, 0.975])
    return m, max(0.0, min(float(lo), m)), min(1.0, max(float(hi), m))


def summarize(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    order: list[tuple[str, str, str]] = []
    for r in rows:
        k = (r["algorithm"], r["scenario"], r["setting"])
        if k not in groups:
            order.append(k)
        groups[k].append(r)
    out = []
    for k in order:
        g = groups[k]
        row: dict[str, Any] = {"algorithm": k[0], "scenario": k[1], "setting": k[2],
                               "radio": g[0].get("radio"), "runs": len(g)}
        for m in SUMMARY_METRICS:
            if any(x.get(m) in (None, "") for x in g):  # e.g. a setting without its bound
                row[f"{m}_mean"] = row[f"{m}_ci95"] = None
                if m in RATE_METRICS:
                    row[f"{m}_lo"] = row[f"{m}_hi"] = None
                continue
            vals = [float(x[m]) for x in g]
            if m in RATE_METRICS:  # a rate: a bootstrap interval inside [0, 1], no ± half-width
                mean, lo, hi = rate_interval(vals)
                row[f"{m}_mean"], row[f"{m}_ci95"] = mean, None
                row[f"{m}_lo"], row[f"{m}_hi"] = lo, hi
                continue
            mean, half = ci95(vals)
            row[f"{m}_mean"], row[f"{m}_ci95"] = mean, half
        out.append(row)
    return out


def write_csv(path: Path, columns: Sequence[str], rows: Sequence[dict[str, Any]]) -> Path:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return atomic_write_text(path, buf.getvalue())


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def read_table(path: Path, need: Sequence[str] = ()) -> list[dict[str, str]]:
    """A CSV file this tool wrote (``runs.csv``, ``summary.csv``), read strictly: every
    row has every column, and the file ends with a whole line; ValueError naming the file
    and the line otherwise (a file cut short, or not one of ours)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    text = data.decode("utf-8", "replace")
    if text and not text.endswith("\n"):
        raise ValueError(f"{path}: cut short (line {text.count(chr(10)) + 1} does not end)")
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        raise ValueError(f"{path}: empty (no header)")
    missing = [c for c in need if c not in header]
    if missing:
        raise ValueError(f"{path}: line 1: no column {', '.join(missing)}")
    rows = []
    for n, row in enumerate(reader, start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}: line {n}: {len(row)} fields, expected {len(header)} "
                             f"(a damaged file)")
        rows.append(dict(zip(header, row, strict=True)))
    return rows
