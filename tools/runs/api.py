"""The Python API: what ``import swarm`` gives a notebook user.

``swarm/__init__.py`` forwards its public names here lazily (PEP 562), so that
``import swarm.agent ...`` in spawned agent hosts stays light and the layers keep
importing one way (``tools -> scenarios -> swarm``) at import time.

Scenarios are objects (:class:`Scenario`) or names/paths wherever one is taken:
``swarm.run(swarm.generate("random_3", seed=2))`` works as well as
``swarm.run("random_3", scenario_seed=2)``.
"""

from __future__ import annotations

import json
import sys
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scenarios.generate import generate as _generate
from scenarios.model import Scenario, save_scenario
from scenarios.model import load_scenario as _load
from scenarios.resolve import resolve_run, scenario_picker
from swarm.algorithms import get_algorithm, registered
from swarm.measures import BY_NAME, HEALTH, MEASURES
from swarm.runtime.run import DEFAULT_SCENARIO, GRID_TRANSPORT, RUN_TRANSPORT, RunSpec
from swarm.simulation import ProgressFn
from tools.outputs.result_schema import KIND_NAMES, STATUS_NAMES, RunResult
from tools.runs.single import answers_all_failed, run_folder_held, run_once, write_results

ScenarioLike = str | Path | Scenario

__all__ = ["Comparison", "Result", "Scenario", "algorithms", "build", "compare", "generate",
           "import_points", "load_scenario", "run", "scenario", "view"]


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    return _load(path)


def generate(name: str = DEFAULT_SCENARIO, seed: int = 0) -> Scenario:
    """A Table-1 scenario (``random_1`` ... ``random_27``), instance ``seed``."""
    return _generate(name, seed)


def build(name: str, seed: int = 0, data_dir: str | Path | None = None) -> Scenario:
    """A real-world scenario (``bicycle``, ``taxi``, ``ridehail``, ``napa``) from the data
    shipped in the package (or ``data_dir``); what the build did is in ``.meta``."""
    from scenarios.builders import build as _build  # (the importer, and pyproj, only here)

    return _build(name, seed, Path(data_dir) if data_dir is not None else None).scenario


def import_points(path: str | Path, *, seed: int = 0, charges: str | Path | None = None,
                  charges_lat: str | None = None, charges_lon: str | None = None,
                  charges_id: str | None = None, fmt: str = "auto", lat: str | None = None,
                  lon: str | None = None, time: str | None = None, weight: str | None = None,
                  header_row: bool | None = None, trajectory_column: str | None = None,
                  demand: str = "ends", order: str = "lonlat", sample_s: float | None = None,
                  **spec: Any) -> Scenario:
    """A scenario from your own data (CSV, GeoJSON or trajectories), as
    ``swarm scenario import`` makes it. ``spec`` takes :class:`ImportSpec`'s fields
    (``cell_km``, ``tasks``, ``charges_k`` for its ``charges``, ``agents``, ``box``,
    ``window_km``, ``name``, ...). Warnings (an area too large) are in
    ``.meta["import"]["warnings"]``."""
    from scenarios.importer import ImportSpec, import_file

    p = Path(path)
    if "charges_k" in spec:
        spec["charges"] = spec.pop("charges_k")
    spec.setdefault("name", p.stem)
    spec.setdefault("meta", {"imported_from": str(p)})
    res = import_file(p, fmt=fmt, lat=lat, lon=lon, time=time, weight=weight,
                      header_row=header_row, trajectory_column=trajectory_column,
                      demand=demand, order=order, sample_s=sample_s, charges=charges,
                      charges_lat=charges_lat, charges_lon=charges_lon, charges_id=charges_id,
                      seed=seed, spec=ImportSpec(**spec))
    return res.scenario


def scenario(spec: ScenarioLike = DEFAULT_SCENARIO, seed: int = 0) -> Scenario:
    """Any scenario reference (object, generator or builder name, file) as an object."""
    return scenario_picker(spec)(seed)


def algorithms() -> dict[str, Any]:
    """The registered algorithms (built-in and plugins) by name."""
    return dict(registered())


@dataclass
class Result:
    """One finished run: the validated ``result.json`` document, the trajectory and the
    scenario it ran on. Attribute access reaches the document's fields
    (``r.completion_rate``, ``r.decision.rounds_mean``, ``r.schedule_digest``, ...)."""

    document: RunResult
    trajectory: list[dict[str, Any]]
    scenario: Scenario
    out: Path | None = None
    _raw: dict[str, Any] = field(default_factory=dict, repr=False)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name in ("document", "trajectory", "scenario", "out"):
            raise AttributeError(name)
        return getattr(self.document, name)

    @property
    def completion_rate(self) -> float:
        """Completed tasks / all tasks."""
        return self.document.completion_rate

    @property
    def epochs(self) -> list[dict[str, Any]]:
        """The per-epoch table as rows (``pandas.DataFrame(r.epochs)`` takes it)."""
        return [e.model_dump() for e in self.document.epochs]

    def to_dict(self) -> dict[str, Any]:
        """The ``result.json`` document as a dict."""
        return self.document.model_dump(mode="json")

    def to_json(self, indent: int | None = 1) -> str:
        """The ``result.json`` document as JSON text."""
        return json.dumps(self.to_dict(), indent=indent)

    def save(self, out: str | Path) -> Path:
        """Write ``result.json``, ``trajectory.csv`` and ``scenario.json`` into ``out``."""
        with run_folder_held(Path(out)):  # (not while a run writes it)
            rpath, _ = write_results(self._raw, Path(out))
        self.out = Path(out)
        return rpath

    def __repr__(self) -> str:
        d = self.document
        return (f"Result({d.algorithm} on {d.scenario} seed {d.seed}: completion "
                f"{d.completion_rate:.1%}, {len(d.epochs)} epochs)")


def _result(raw: dict[str, Any], out: Path | None) -> Result:
    traj = [{"t_min": t, "agent": a, "kind": KIND_NAMES[k], "x": x, "y": y, "energy": e,
             "online": bool(on), "status": STATUS_NAMES[int(st)], "target": tg}
            for t, a, k, x, y, e, on, st, tg in raw.get("_trajectory", [])]
    doc = RunResult.model_validate({k: v for k, v in raw.items() if not k.startswith("_")})
    return Result(doc, traj, Scenario.model_validate_json(raw["_run"].scenario_json), out, raw)


def run(scenario: ScenarioLike = DEFAULT_SCENARIO, algo: str = "hoas-paln", seed: int = 0, *,
        transport: str = RUN_TRANSPORT, scenario_seed: int | None = None, interval: float = 5.0,
        limit_time: float = 180.0, radius: float | None = None,
        params: dict[str, Any] | None = None, radio: str | dict[str, Any] | None = None,
        processes: int = 0, out: str | Path | None = None, progress: bool = False,
        **options: Any) -> Result:
    """Run one scenario with one algorithm; as ``swarm run`` (Zenoh messaging by
    default; ``transport="memory"`` for the lockstep in-memory runtime).

    ``params`` are the algorithm's parameters (``swarm.algorithms()[algo].params_type``);
    ``radio`` a radio profile's name (``"wifi"``, ``"lora-sf7"``: ``swarm channel
    profiles``), a profile document, or a :class:`swarm.radio.RadioConfig`'s fields
    (``{"profile": "wifi", "loss": 0.1}``); ``out`` a folder to write the result files
    into (default: none written). Other :class:`RunSpec` fields (``max_phases``,
    ``decision_time``, ``decision_deadline_s``, ``time_scale``, ``listen``, ...) pass as
    keywords."""
    spec = RunSpec(scenario=scenario, algorithm=algo, seed=seed, scenario_seed=scenario_seed,
                   interval=interval, limit_time=limit_time, radius=radius,
                   algo_params=dict(params or {}), radio=radio_config(radio),
                   transport=transport, processes=processes, **options)
    progress_fn: ProgressFn | None = None
    if progress:
        from tools.runs.single import print_epoch

        progress_fn = print_epoch
    raw = run_once(resolve_run(spec), progress=progress_fn)
    if raw["agent_errors"]:  # shown, not only counted (their tracebacks were logged)
        said = ", ".join(f"{raw[k]} {BY_NAME[k].summary}" for k in HEALTH)
        print(f"swarm.run: warning: {said}", file=sys.stderr)
    if (failed := answers_all_failed(raw)) is not None:  # `swarm run` exits 3 on it
        print(f"swarm.run: warning: {failed}", file=sys.stderr)
    res = _result(raw, None)
    if out is not None:
        res.save(out)
    return res


def radio_config(radio: str | dict[str, Any] | None) -> dict[str, Any]:
    """A run's radio setting from what ``swarm.run`` takes: a profile's name, a profile
    document (it has a ``kind``), or RadioConfig fields."""
    if radio is None:
        return {}
    if isinstance(radio, str):
        return {"profile": radio}
    if isinstance(radio, dict) and "kind" in radio and "name" in radio:
        return {"profile": dict(radio)}
    if isinstance(radio, dict):
        return dict(radio)
    raise ValueError(f"radio: a profile's name, a profile document or RadioConfig fields, "
                     f"got {type(radio).__name__}")


#: the columns of ``runs.csv`` and ``summary.csv`` that are text
TEXT_COLUMNS = frozenset({"algorithm", "scenario", "setting", "llm_invalid_kinds",
                          "schedule_digest", "radio"})
#: the columns that are whole numbers (the seed, run counts, the host counts, tasks and
#: charges); every other column is a ``float`` (a summary's means, intervals and rates)
INT_COLUMNS = frozenset({"seed", "runs", "tasks_completed", "tasks_total", "stranded_uavs",
                         "charging_events", "llm_requests", "llm_invalid", "llm_tokens",
                         *(m.name for m in MEASURES if m.csv and m.source == "host")})


def typed_rows(rows: Iterable[dict[str, str]]) -> list[dict[str, Any]]:
    """CSV rows with their numbers as numbers: ``int`` in the :data:`INT_COLUMNS`,
    ``float`` in the others, ``None`` for an empty cell (a bound not solved, an interval
    not defined); the :data:`TEXT_COLUMNS` stay text."""
    out = []
    for r in rows:
        row: dict[str, Any] = {}
        for k, v in r.items():
            if k in TEXT_COLUMNS:
                row[k] = v
            elif v == "":
                row[k] = None
            else:
                try:
                    row[k] = int(v) if k in INT_COLUMNS else float(v)
                except ValueError:
                    row[k] = v  # a column this version does not know: kept as written
        out.append(row)
    return out


@dataclass
class Comparison:
    """A finished grid: one row per run and the summary (mean and 95 % CI per algorithm,
    scenario and setting), both as rows of typed values (numbers are ``int`` or
    ``float``, an empty cell ``None``) that ``pandas.DataFrame`` takes as they are
    (:attr:`rows_frame`, :attr:`summary_frame`); failures as (run, why)."""

    out: Path
    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    failures: list[tuple[str, str]]

    def plot(self, metric: str = "completion_rate", by: str = "radio") -> Any:
        """A matplotlib figure of ``metric`` (a ``runs.csv`` column: ``completion_rate``,
        ``critical_s_p50``, ...) per value of the column ``by`` (``radio``, ``scenario``,
        ``setting``), one bar per algorithm: the mean over seeds with its 95 % interval
        where there are three seeds or more."""
        from tools.outputs.result_figures import comparison_figure

        return comparison_figure(self.rows, metric, by)

    @property
    def rows_frame(self) -> Any:
        """:attr:`rows` as a ``pandas.DataFrame`` (needs pandas)."""
        return _frame(self.rows)

    @property
    def summary_frame(self) -> Any:
        """:attr:`summary` as a ``pandas.DataFrame`` (needs pandas)."""
        return _frame(self.summary)

    def __repr__(self) -> str:
        return (f"Comparison({len(self.rows)} runs, {len(self.failures)} failed, "
                f"out={str(self.out)!r})")


def _frame(rows: list[dict[str, Any]]) -> Any:
    try:
        import pandas as pd  # type: ignore[import-untyped]
    except ImportError:
        raise ImportError("a DataFrame needs pandas (pip install pandas); the rows "
                          "themselves are plain dicts of typed values") from None
    return pd.DataFrame(rows)


def _seeds(seeds: int | Iterable[int] | str) -> list[int]:
    from tools.runs.compare import MAX_GRID_RUNS, parse_seeds

    if isinstance(seeds, str):
        return parse_seeds(seeds)
    if isinstance(seeds, bool):
        raise TypeError(f"seeds: a count, a list of seeds or a text such as '0-4', got {seeds}")
    if isinstance(seeds, int):
        if not 1 <= seeds <= MAX_GRID_RUNS:
            raise ValueError(f"seeds: a count from 1 to {MAX_GRID_RUNS} (or a list, or "
                             f"'0-4'), got {seeds}")
        return list(range(seeds))
    try:
        listed = list(seeds)
    except TypeError:
        raise TypeError(f"seeds: a count, a list of seeds or a text such as '0-4', got "
                        f"{type(seeds).__name__}") from None
    if bad := [s for s in listed if not isinstance(s, int) or isinstance(s, bool)]:
        raise TypeError(f"seeds: each seed is an integer, got {bad[0]!r:.40}")
    if len(listed) > MAX_GRID_RUNS:
        raise ValueError(f"seeds: {len(listed)} seeds, more than the limit of {MAX_GRID_RUNS} "
                         f"runs of a grid")
    return sorted(set(listed))


def compare(algos: Sequence[str], scenarios: ScenarioLike | Sequence[ScenarioLike] = DEFAULT_SCENARIO,
            seeds: int | Iterable[int] | str = 5, *, out: str | Path | None = None,
            jobs: int | None = None, transport: str = GRID_TRANSPORT, limit_time: float | None = None,
            interval: float | None = None, radius: float | None = None,
            radios: Sequence[str | dict[str, Any]] | None = None,
            decision_time: str | None = None, decision_deadline_s: float | str | None = None,
            progress: bool = False, bound: str = "cached") -> Comparison:
    """Every algorithm on every scenario at every seed (``seeds``: a count, a list or
    ``"0-4"``), in parallel processes, as ``swarm compare`` (memory transport by
    default), and under every radio of ``radios`` (profile names or documents; the rows'
    ``radio`` column names it). Results go to ``out`` (default: a new temporary folder);
    runs already there are read back, not repeated. ``bound``: where the ``upper_bound``
    column comes from, as ``--bound``: ``"cached"`` (cached or shipped bounds only),
    ``"solve"`` (solve the missing settings too), ``"off"``."""
    from tools.runs.compare import Cell, check_jobs, distinct, radio_cells, read_csv, run_grid

    algos = distinct(list(algos), "algos")
    for name in algos:  # an unknown name (or not a name): one error, before any run
        get_algorithm(name)
    seed_list = _seeds(seeds)  # (checked before a temporary folder is made for the grid)
    check_jobs(jobs)
    root = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="swarm-compare-"))
    if isinstance(scenarios, (str, Path, Scenario)):
        scenarios = [scenarios]
    names: list[str] = []
    for sc in scenarios:
        if isinstance(sc, Scenario):  # spawned workers read it back from a file
            names.append(str(save_scenario(sc, root / "scenarios" / f"{sc.name}.json")))
        else:
            names.append(str(sc))
    names = distinct(names, "scenarios")  # (two scenarios of one name: one file)
    overrides = tuple((k, v) for k, v in (("limit_time", limit_time), ("interval", interval),
                                          ("radius", radius)) if v is not None)
    label = ",".join(f"{k}={v:g}" for k, v in overrides)
    timing = tuple((k, v) for k, v in (("decision_time", decision_time),
                                       ("decision_deadline_s", decision_deadline_s))
                   if v is not None)
    label = ",".join(x for x in (label, *(f"{k}={v}" for k, v in timing)) if x)
    cells = [Cell(a, s, seed, ",".join(x for x in (label, rlabel) if x) or "default",
                  overrides + timing + rov)
             for rlabel, rov in radio_cells(radios) for s in names for a in algos
             for seed in seed_list]
    outcome = run_grid(cells, root, jobs=jobs, transport=transport, progress=progress,
                       bound=bound)
    fails = [(f"{c.algorithm} on {c.scenario} [{c.setting}] seed {c.seed}", why)
             for c, why in outcome.failures]
    if fails and not outcome.rows:
        raise RuntimeError(f"every run of the comparison failed ({len(fails)}); the first, "
                           f"{fails[0][0]}: {fails[0][1]}")
    for run, why in fails:  # shown, not only counted: the reason is what the user needs
        print(f"swarm.compare: failed: {run}: {why}", file=sys.stderr)
    return Comparison(root, typed_rows(read_csv(root / "runs.csv")),
                      typed_rows(read_csv(root / "summary.csv")), fails)


def view(run: Result | str | Path, out: str | Path | None = None) -> Path:
    """Write the replay page of a run (a :class:`Result` saved or not, or a run folder)."""
    from tools.viewer.replay import write_viewer

    if isinstance(run, Result):
        if run.out is None:
            run.save(Path(tempfile.mkdtemp(prefix="swarm-run-")))
        assert run.out is not None
        folder = run.out
    else:
        folder = Path(run)
    return write_viewer(folder, Path(out) if out is not None else folder / "replay.html")
