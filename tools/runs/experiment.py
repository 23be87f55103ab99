"""The paper's experiment groups (Table 2) and analyses, as grids over :mod:`tools.runs.compare`.

An experiment is data: panels of settings (x label, scenario, run overrides) × the
comparison algorithms × seeds. Each group writes ``DIR/GROUP/runs.csv``,
``summary.csv`` and ``GROUP.png`` (plotted by :mod:`tools.outputs.result_figures`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm.learn import learning_available

if TYPE_CHECKING:  # (the groups are data the command line reads at once; running them
    # imports the grid)
    from swarm.infra.processes import Workers
    from tools.runs.compare import Cell, GridOutcome

#: the four datasets of groups 1, 2 and 6 and of the analyses (real-world builders + Random_1)
DATASETS: tuple[str, ...] = ("bicycle", "taxi", "ridehail", "random_1")

#: the comparison rows, in the order the plots list them (those registered are used); the
#: learning rows only where the ``[learn]`` extra is installed
COMPARISON: tuple[str, ...] = ("greedy-paper", "kwta-paper", "greedy", "kwta", "hoas-raln",
                               "hoas-paln", "hoas-mgm", "cbba", "grape", "oracle", "hindsight") + (
    ("madl", "qmix") if learning_available() else ())
QUICK_ALGOS: tuple[str, ...] = ("greedy", "hoas-raln", "hoas-paln")
#: ``--quick`` without ``--scenarios``: the default datasets but taxi, whose runs were
#: half of the quick set's time (its 223,000 triples; it stays in the full set)
QUICK_DATASETS: tuple[str, ...] = tuple(d for d in DATASETS if d != "taxi")

#: ``experiment radios`` (docs/channel-runs.md): every decentralized row under every radio,
#: decisions taking their time in the world
RADIO_ROWS: tuple[str, ...] = ("hoas-paln", "hoas-raln", "cbba", "grape", "hoas-mgm", "kwta",
                               "greedy")
RADIOS: tuple[str, ...] = ("ideal", "wifi", "wifi-10mhz", "lora-sf7", "lora-sf12",
                           "wifi-bursty")
#: wifi with Gilbert-Elliott bursts: 10 % mean loss in bursts of 5 frames (the chain steps
#: once a phase, and a link carries one frame a phase)
BURSTY = {"name": "wifi-bursty", "bursts": {"mean_loss": 0.1, "mean_burst": 5.0},
          "description": "wifi (802.11a at 6 Mbps, see its profile) with a Gilbert-Elliott "
                         "chain on every link: 10 % mean loss in bursts of 5 frames"}


def radio_setting(name: str) -> dict[str, Any]:
    """A run's ``radio`` setting for one of :data:`RADIOS` (a shipped profile's name, or
    the bursty wifi as a profile document)."""
    if name == "wifi-bursty":
        from swarm.radio.channel.profiles import shipped_document

        return {"profile": shipped_document("wifi") | BURSTY}
    return {"profile": name}


@dataclass(frozen=True)
class Point:
    x: str  # the x-axis label, e.g. "10" or "40x40"
    scenario: str
    overrides: tuple[tuple[str, Any], ...] = ()
    label: str | None = None  # the setting's name when the overrides are not one

    @property
    def setting(self) -> str:
        if self.label is not None:
            return self.label
        return ",".join(f"{k}={v}" for k, v in self.overrides) or "default"


@dataclass(frozen=True)
class Panel:
    title: str
    xlabel: str
    points: tuple[Point, ...]


@dataclass(frozen=True)
class Group:
    name: str
    title: str
    panels: tuple[Panel, ...]
    algorithms: tuple[str, ...] = COMPARISON
    kind: str = "lines"  # lines | coupling | bars | radios


def _over(datasets: Sequence[str], key: str, values: Sequence[Any], xlabel: str) -> tuple[Panel, ...]:
    return tuple(Panel(d, xlabel, tuple(Point(f"{v:g}" if isinstance(v, float) else str(v), d,
                                              ((key, v),)) for v in values)) for d in datasets)


def _scen(title: str, xlabel: str, pairs: Sequence[tuple[str, str]]) -> Panel:
    return Panel(title, xlabel, tuple(Point(x, s) for x, s in pairs))


#: the groups' names, in order, known without building them (the radios group reads a radio
#: profile, which the command line's help must not pay for)
GROUP_NAMES: tuple[str, ...] = ("interval", "limit", "scale", "agents", "cost-power", "radius",
                                "coupling", "paln-vs-raln", "dim-reduction", "radios")


def groups(datasets: Sequence[str] = DATASETS) -> dict[str, Group]:
    """Table 2's groups (1)-(6) and the three analyses of Section 5.6."""
    return {g.name: g for g in (
        Group("interval", "(1) Interval", _over(datasets, "interval", [5.0, 10.0, 15.0],
                                                "Interval (min)")),
        Group("limit", "(2) LimitTime", _over(datasets, "limit_time", [120.0, 180.0, 240.0],
                                              "LimitTime (min)")),
        Group("scale", "(3) Area, tasks, charges, online time", (
            _scen("area", "area (km)", [("20x20", "random_2"), ("30x30", "random_1"),
                                        ("40x40", "random_3")]),
            _scen("tasks", "task points", [("60", "random_4"), ("80", "random_1"),
                                           ("100", "random_5")]),
            _scen("charges", "charge points", [("15", "random_6"), ("20", "random_1"),
                                               ("25", "random_7")]),
            _scen("online", "online time (min)", [("40", "random_8"), ("60", "random_1"),
                                                  ("80", "random_9")]))),
        Group("agents", "(4) Agent numbers", (
            _scen("all agents", "(workers, UAVs, vehicles)", [
                ("(30,20,10)", "random_10"), ("(50,30,20)", "random_1"),
                ("(70,40,30)", "random_11")]),
            _scen("workers", "workers", [("30", "random_12"), ("50", "random_1"),
                                         ("70", "random_13")]),
            _scen("UAVs", "UAVs", [("20", "random_14"), ("30", "random_1"), ("40", "random_15")]),
            _scen("vehicles", "vehicles", [("10", "random_16"), ("20", "random_1"),
                                           ("30", "random_17")]))),
        Group("cost-power", "(5) Task cost and charging power", (
            _scen("task cost", "T_costPow (km)", [("2", "random_18"), ("3", "random_1"),
                                                  ("4", "random_19")]),
            _scen("task cost range", "T_costPow (km)", [
                ("[2,3]", "random_20"), ("[3,4]", "random_21"), ("[4,5]", "random_22")]),
            _scen("charging power", "V_chargePow (km/min)", [
                ("8", "random_23"), ("10", "random_1"), ("12", "random_24")]),
            _scen("charging power range", "V_chargePow (km/min)", [
                ("[6,8]", "random_25"), ("[8,10]", "random_26"), ("[10,12]", "random_27")]))),
        Group("radius", "(6) Radius", _over(datasets, "radius", [6.0, 8.0, 10.0], "Radius (km)")),
        Group("coupling", "Coupling strength vs completion; local vs global Nash",
              _over(datasets, "radius", [4.0, 6.0, 8.0, 10.0, 12.0],
                    "coupling strength (share, Eq. 26)"),
              algorithms=("hoas-paln", "global-nash"), kind="coupling"),
        Group("paln-vs-raln", "HoAs-RALN vs HoAs-PALN", tuple(
            Panel(d, "", (Point(d, d),)) for d in datasets),
            algorithms=("hoas-raln", "hoas-paln"), kind="bars"),
        Group("dim-reduction", "Decision time with (3-D) and without (5-D) dimension reduction",
              tuple(Panel(d, "", (Point(d, d),)) for d in datasets),
              algorithms=("hoas-paln", "hoas-5d"), kind="bars"),
        Group("radios", "Which algorithm survives which radio (decision time in the world)",
              tuple(Panel(r, "decision latency (critical path, epoch median)",
                          (Point(r, "random_1", (("radio", json.dumps(radio_setting(r),
                                                                     sort_keys=True)),
                                                 ("decision_time", "world")),
                                 label=f"radio={r}"),)) for r in RADIOS),
              algorithms=(*RADIO_ROWS, "llm"), kind="radios"),
    )}


@dataclass
class ExperimentRun:
    """What one group did: its grid's outcome, the panels it skipped (title, why)."""

    group: Group
    out: Path
    outcome: GridOutcome
    algorithms: tuple[str, ...] = field(default=())
    skipped: list[tuple[str, str]] = field(default_factory=list)
    plot: Path | None = None


def available_panels(group: Group) -> tuple[Group, list[tuple[str, str]]]:
    """The group without the panels whose scenario input cannot be had, and those skipped."""
    from scenarios.resolve import unavailable

    keep: list[Panel] = []
    skipped: list[tuple[str, str]] = []
    for panel in group.panels:
        why = next((w for p in panel.points if (w := unavailable(p.scenario))), None)
        if why is None:
            keep.append(panel)
        else:
            skipped.append((panel.title, why))
    return replace(group, panels=tuple(keep)), skipped


def group_rows(group: Group, *, quick: bool = False, algorithms: Sequence[str] | None = None,
               algo_params: dict[str, dict[str, Any]] | None = None,
               whole_set: bool = False) -> tuple[str, ...]:
    """The rows a group runs: ``algorithms`` if given; else its own (with ``quick``, a line
    group's core rows only, and the radios group's too when it runs in the whole quick set,
    ``whole_set``: its seven rows under six radios would take as long as the other groups
    together); the radios group has the llm row only with an endpoint."""
    if algorithms:
        return tuple(algorithms)
    core = ("lines", "radios") if whole_set else ("lines",)
    wanted = (tuple(a for a in group.algorithms if a in QUICK_ALGOS or group.kind not in core)
              if quick else group.algorithms)
    if group.kind == "radios" and "endpoint" not in (algo_params or {}).get("llm", {}):
        wanted = tuple(a for a in wanted if a != "llm")  # no model to ask
    return wanted


def cells_of(group: Group, algorithms: Sequence[str], seeds: Sequence[int],
             limit_time: float | None = None,
             algo_params: dict[str, dict[str, Any]] | None = None) -> list[Cell]:
    from tools.runs.compare import Cell

    cells: list[Cell] = []
    seen: set[tuple[str, str, str, int]] = set()
    for panel in group.panels:
        for p in panel.points:
            ov = p.overrides
            if limit_time is not None and "limit_time" not in dict(ov):
                ov = (*ov, ("limit_time", limit_time))
            for a in algorithms:
                mine = (algo_params or {}).get(a)
                aov = (*ov, ("algo_params", json.dumps(mine, sort_keys=True))) if mine else ov
                for s in seeds:
                    key = (a, p.scenario, p.setting, s)
                    if key not in seen:
                        seen.add(key)
                        cells.append(Cell(a, p.scenario, s, p.setting, aov))
    return cells


def run_experiment(name: str, out: Path, *, seeds: Sequence[int], quick: bool = False,
                   algorithms: Sequence[str] | None = None, datasets: Sequence[str] = DATASETS,
                   limit_time: float | None = None, jobs: int | None = None,
                   progress: bool = True, bound: str = "solve",
                   algo_params: dict[str, dict[str, Any]] | None = None,
                   whole_set: bool = False, pool: Workers | None = None) -> ExperimentRun:
    """Run one group (or analysis) and write its CSVs; :func:`plot_experiment` draws it.

    ``algo_params``: parameters of one algorithm's rows (``--param ALGO.NAME=VALUE``); the
    radios group has the ``llm`` row only when its endpoint is given there. ``whole_set``:
    the group runs as part of ``experiment all`` (:func:`group_rows`). ``pool``: the
    worker processes to run its cells in, left open (:func:`tools.runs.compare.run_grid`).

    Panels whose input cannot be had (a real data set missing) are skipped and listed
    in :attr:`ExperimentRun.skipped`; runs that fail are in ``outcome.failures``."""
    from swarm.algorithms import names as algorithm_names
    from tools.runs.compare import GridOutcome, result_index, run_grid

    if quick and tuple(datasets) == DATASETS:
        datasets = QUICK_DATASETS
    table = groups(datasets)
    if name not in table:
        from swarm.infra.names import did_you_mean

        raise ValueError(f"unknown experiment {name!r}{did_you_mean(name, table)}; valid: "
                         f"all, {', '.join(table)}")
    group, skipped = available_panels(table[name])
    known = algorithm_names()
    wanted = group_rows(group, quick=quick, algorithms=algorithms, algo_params=algo_params,
                        whole_set=whole_set)
    missing = [a for a in wanted if a not in known]
    if algorithms and missing:
        from swarm.infra.names import did_you_mean

        hints = "".join(did_you_mean(m, known) for m in missing)
        raise ValueError(f"unknown algorithm(s) {', '.join(missing)}{hints}; valid: "
                         f"{', '.join(known)}")
    algos = tuple(a for a in wanted if a in known)
    if not algos:
        raise ValueError(f"experiment {name!r}: none of {', '.join(wanted)} is registered")
    gdir = out / name
    cells = cells_of(group, algos, seeds, limit_time, algo_params)
    # groups share settings (Random_1 at the defaults is in most of them): a run another
    # group under ``out`` has finished with the same key is copied, not run again
    others = [d for d in sorted(out.iterdir()) if d.is_dir() and d.name != name] if (
        cells and out.is_dir()) else []
    reuse = result_index(others)
    _share_bounds(others, gdir)
    outcome = run_grid(cells, gdir, jobs=jobs, progress=progress, desc=name,
                       reuse=reuse, bound=bound, pool=pool) if cells else GridOutcome()
    return ExperimentRun(group, gdir, outcome, algos, skipped)


def _share_bounds(others: Sequence[Path], gdir: Path) -> None:
    """Seed ``gdir/bounds.json`` with the bounds other groups under the same folder have
    solved (the same key is the same setting and formulation), so no setting is solved
    twice: Random_1 and the real data sets at their defaults are in most groups."""
    import json

    from swarm.infra.atomic_files import atomic_write_text
    from tools.bounds.cache import read_bounds

    path = gdir / "bounds.json"
    mine = read_bounds(path)
    added = 0
    for d in others:
        for k, v in read_bounds(d / "bounds.json").items():
            if k not in mine and isinstance(v, dict) and v.get("upper_bound") is not None:
                mine[k] = v
                added += 1
    if added:
        gdir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(mine, indent=1) + "\n")


def plot_experiment(run: ExperimentRun) -> Path | None:
    """Draw a finished group's figure from its rows (None when no run succeeded)."""
    if not run.outcome.rows:
        return None
    from tools.outputs.result_figures import plot_group

    run.plot = plot_group(run.group, run.outcome.rows, run.out / f"{run.group.name}.png")
    return run.plot


def write_group_markdown(name: str, gdir: Path) -> Path | None:
    """``gdir/NAME.md``: the group's tables (mean ± 95 % CI over seeds, the bound and the
    best row's gap to it) over every panel ``gdir/runs.csv`` has runs of; None when it
    has none."""
    from swarm.infra.atomic_files import atomic_write_text
    from tools.outputs.tables import group_markdown
    from tools.runs.compare import read_csv

    path = gdir / "runs.csv"
    rows = read_csv(path) if path.is_file() else []
    if not rows:
        return None
    scen = [d for d in DATASETS] + sorted({r["scenario"] for r in rows} - set(DATASETS))
    group = groups(scen)[name]
    seeds = sorted({int(r["seed"]) for r in rows})
    head = (f"{group.title}: {len(rows)} runs, seeds {', '.join(map(str, seeds))}; "
            "mean ± 95 % CI (Student t) over seeds; the upper bound is the mean over seeds "
            "of the sound bound of each run's setting.\n\n")
    return atomic_write_text(gdir / f"{name}.md", head + group_markdown(rows, group) + "\n")
