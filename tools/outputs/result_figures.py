"""Pictures from result files (matplotlib, Agg): experiment groups, trajectories, completion.

Every figure has a title and says how many seeds it shows and how its intervals are
made; an algorithm has one colour in every figure (:func:`colour`), whatever else is
drawn beside it, and no algorithm is grey or black-dashed (the keys of line styles and of
the bound). Latency is drawn on a log axis, so that the critical path (milliseconds)
reads beside the emulator's wall time (up to seconds); a wall time that is one run's, or
was measured while the machine was busy, is drawn hollow and said to be so. Runs of
different settings are never pooled into one line unless asked (:class:`PoolingError`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from scenarios.model import ScenarioError
from swarm.infra.atomic_files import atomic_write_bytes
from swarm.runtime.run import CARRIAGE
from tools.outputs.runfolder import (
    check_labels,
    check_run_folder,
    need_folder,
    read_json_doc,
    read_result,
)
from tools.runs.compare import ci95, rate_interval

MARKERS = "osD^vP*Xh"

#: The built-in algorithms' colours (tab10), fixed so a method looks the same everywhere.
PALETTE: dict[str, str] = {
    "greedy": "#393b79", "kwta": "#8c564b", "hoas-raln": "#ff7f0e", "hoas-paln": "#1f77b4",
    "hoas-mgm": "#2ca02c", "cbba": "#9467bd", "grape": "#e377c2", "oracle": "#000000",
    "global-nash": "#d62728", "hoas-5d": "#17becf", "madl": "#bcbd22", "qmix": "#aec7e8",
}
_EXTRA = ("#98df8a", "#ff9896", "#c5b0d5", "#c49c94", "#f7b6d2", "#dbdb8d", "#9edae5",
          "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173")


def colour(algorithm: str) -> str:
    """The algorithm's colour: fixed for the built-in ones; for any other name a colour
    picked by a hash of the name (stable across figures, runs and machines)."""
    if algorithm in PALETTE:
        return PALETTE[algorithm]
    k = int.from_bytes(hashlib.sha256(algorithm.encode()).digest()[:4], "big")
    return _EXTRA[k % len(_EXTRA)]


def marker(algorithm: str) -> str:
    """A marker per algorithm, stable like :func:`colour`."""
    k = int.from_bytes(hashlib.sha256(algorithm.encode()).digest()[:4], "big")
    return MARKERS[k % len(MARKERS)]


#: the fewest runs behind a point that get a band or an error bar; below it every run is
#: drawn on its own (thin), since a 95 % interval of two values covers almost anything
BAND_MIN = 3


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _scenario_name(r: dict[str, Any]) -> str:
    """A run's scenario, without the ``-sN`` its generator adds for scenario seed N
    (``random_10-s1`` is Random_10 at seed 1: the same scenario, another seed)."""
    name = str(r["scenario"])
    sseed = (r.get("params") or {}).get("scenario_seed")
    suffix = f"-s{sseed}"
    return name[:-len(suffix)] if sseed is not None and name.endswith(suffix) else name


def count_note(rows: Sequence[dict[str, Any]]) -> str:
    """``1 scenario, 2 seeds``: what a figure's data are made of (seeds as distinct seed
    numbers, scenarios as distinct scenario names)."""
    scen = {_scenario_name(r) for r in rows}
    seeds = {str(r["seed"]) for r in rows}
    return f"{_plural(len(scen), 'scenario')}, {_plural(len(seeds), 'seed')}"


#: how the intervals are made, as the figures name them
INTERVAL_METHOD = ("95 % intervals: percentile bootstrap over runs for rates, "
                   "Student t for times and counts")


def _band_note(ns: Sequence[int], method: str = INTERVAL_METHOD) -> str:
    if ns and min(ns) >= BAND_MIN:
        return f"mean; {method}"
    if ns and max(ns) >= BAND_MIN:
        return f"mean; {method}, where n ≥ {BAND_MIN}; each run drawn below that"
    return f"mean and each run; no interval below n = {BAND_MIN}"


def _save(fig: Figure, out: Path) -> Path:
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    finally:
        plt.close(fig)
    return atomic_write_bytes(Path(out), buf.getvalue())


def _values(rows: Sequence[dict[str, Any]], metric: str) -> dict[tuple[str, str, str], list[float]]:
    acc: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for r in rows:
        if r.get(metric) not in (None, ""):
            acc[(r["algorithm"], r["scenario"], r["setting"])].append(float(r[metric]))
    return dict(acc)


def interval(values: Sequence[float], *, rate: bool) -> tuple[float, float, float] | None:
    """``(mean, lo, hi)`` of a point: a bootstrap interval inside [0, 1] for a rate, Student
    t clipped at 0 otherwise (every figure drawn is a time, a distance or a count);
    ``None`` below :data:`BAND_MIN` runs (the runs are drawn instead)."""
    if len(values) < BAND_MIN:
        return None
    if rate:
        return rate_interval(values)
    m, h = ci95(values)
    return m, max(0.0, m - h), m + h  # a time or a distance is never below 0


def _mean(values: Sequence[float]) -> float:
    return sum(values) / len(values)


def _legend(fig: Figure, axes: Any) -> None:
    """One legend for the whole figure, from every panel (the first may be empty)."""
    seen: dict[str, Any] = {}
    for ax in axes.flat:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="lower center",
                   bbox_to_anchor=(0.5, 0.97), ncol=min(len(seen), 4), frameon=False)


def _legend_labels(axes: Any) -> list[str]:
    return list(dict.fromkeys(label for ax in axes.flat
                              for label in ax.get_legend_handles_labels()[1]))


def _bound_of(rows: Sequence[dict[str, Any]], point: Any) -> float | None:
    """Mean over seeds of the ``upper_bound`` column at one point (None if absent)."""
    seen: dict[Any, float] = {}
    for r in rows:
        if r["scenario"] == point.scenario and r["setting"] == point.setting \
                and r.get("upper_bound") not in (None, ""):
            seen[r["seed"]] = float(r["upper_bound"])
    return sum(seen.values()) / len(seen) if seen else None


#: the latency panel's two series: what a real swarm would wait, and the emulator's clock
LATENCY_SERIES = (("critical_s_p50", "decision latency (critical path, epoch median)", "-", "o"),
                  ("epoch_wall_s_mean", "emulator wall time (epoch mean)", "--", "x"))
#: a wall time measured with the machine's load above this (per core) is marked as busy
BUSY_LOAD = 1.0
#: the smallest latency a log axis shows (a run with no decision has 0)
LOG_FLOOR_MS = 1e-3


def _series(ax: Any, xs: Sequence[Any], vals: Sequence[list[float]], *, rate: bool,
            scale: float, hollow: Sequence[bool] | None = None, floor: float = 0.0,
            **style: Any) -> None:
    """One line through the points' means, with an error bar where a point has n >= 3
    runs and every run's value as a small faint marker where it has fewer. ``hollow``:
    points drawn unfilled (a wall time that is noise: one run, or a busy machine)."""
    ys = [max(floor, _mean(v) * scale) for v in vals]
    ax.plot(xs, ys, **style)
    if hollow is not None and any(hollow):
        ax.plot([x for x, h in zip(xs, hollow, strict=True) if h],
                [y for y, h in zip(ys, hollow, strict=True) if h], linestyle="none",
                marker="o", ms=9, mfc="none", mec=style["color"], mew=1.2, zorder=4)
    for x, v in zip(xs, vals, strict=True):
        iv = interval(v, rate=rate)
        if iv is None:
            ax.plot([x] * len(v), [max(floor, y * scale) for y in v], linestyle="none",
                    marker=".", ms=4, alpha=0.45, color=style["color"])
        else:
            m, lo, hi = (max(floor, q * scale) for q in iv)
            ax.errorbar([x], [m], yerr=[[m - lo], [hi - m]], capsize=3, color=style["color"],
                        linestyle="none")


def _busy(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str], bool]:
    """Per (algorithm, scenario, setting): whether its wall times are noise: one run
    only, or a run measured while the machine's load per core was above :data:`BUSY_LOAD`."""
    acc: dict[tuple[str, str, str], list[float | None]] = defaultdict(list)
    for r in rows:
        v = r.get("host_load_per_core")
        acc[(r["algorithm"], r["scenario"], r["setting"])].append(
            None if v in (None, "") else float(v))
    return {k: len(v) < 2 or any(x is not None and x > BUSY_LOAD for x in v)
            for k, v in acc.items()}


def plot_group(group: Any, rows: Sequence[dict[str, Any]], out: Path) -> Path:
    """:func:`group_figure` as a PNG."""
    return _save(group_figure(group, rows), out)


def group_figure(group: Any, rows: Sequence[dict[str, Any]]) -> Figure:
    """One column per panel with data; rows: completion rate and the decision latency
    (the critical path, with the emulator's wall time as a second, dashed series)."""
    algos = [a for a in group.algorithms if any(r["algorithm"] == a for r in rows)]
    if group.kind == "bars":
        return _bars(group, rows, algos)
    if group.kind == "radios":
        return _radios(group, rows, algos)
    comp = _values(rows, "completion_rate")
    lat = {m: _values(rows, m) for m, *_ in LATENCY_SERIES}
    busy = _busy(rows)
    coup = _values(rows, "coupling_strength")
    panels = [pn for pn in group.panels
              if any((a, p.scenario, p.setting) in comp for a in algos for p in pn.points)]
    if not panels:
        raise ValueError(f"experiment {group.name}: no panel has a finished run to draw")
    n = len(panels)
    fig, axes = plt.subplots(2, n, figsize=(3.6 * n, 6.2), squeeze=False)
    for j, panel in enumerate(panels):
        for a in algos:
            keys = [key for p in panel.points if (key := (a, p.scenario, p.setting)) in comp]
            if not keys:
                continue
            if group.kind == "coupling":
                xs: list[Any] = [_mean(coup[k]) for k in keys]
            else:
                xs = [p.x for p in panel.points if (a, p.scenario, p.setting) in comp]
            col = colour(a)
            _series(axes[0][j], xs, [comp[k] for k in keys], rate=True, scale=1.0,
                    marker=marker(a), label=a, color=col)
            for metric, _label, ls, mk in LATENCY_SERIES:
                have = [(x, lat[metric][k], k) for x, k in zip(xs, keys, strict=True)
                        if k in lat[metric]]
                if have:
                    wall = metric == "epoch_wall_s_mean"
                    _series(axes[1][j], [x for x, _, _ in have], [v for _, v, _ in have],
                            rate=False, scale=1e3, marker=mk, linestyle=ls, color=col,
                            alpha=1.0 if ls == "-" else 0.7, floor=LOG_FLOOR_MS,
                            hollow=[busy.get(k, False) for *_, k in have] if wall else None)
        if group.kind == "lines":  # the sound upper bound of each setting (docs/bounds.md)
            bpts = [(p.x, b) for p in panel.points if (b := _bound_of(rows, p)) is not None]
            if bpts:  # on top of the points, so that a bound of 100 % stays visible
                axes[0][j].plot([x for x, _ in bpts], [b for _, b in bpts], color="k",
                                linestyle=(0, (5, 2)), lw=1.6, marker="_", ms=14, zorder=6,
                                label="upper bound (sound, docs/bounds.md)")
        axes[0][j].set_title(panel.title)
        axes[1][j].set_xlabel(panel.xlabel)
        axes[0][j].set_ylim(0, 1.06)
        axes[1][j].set_yscale("log")
        axes[0][j].grid(alpha=0.3)
        axes[1][j].grid(alpha=0.3, which="both")
    for _metric, label, ls, mk in LATENCY_SERIES:  # the line styles, in the shared legend
        axes[1][0].plot([], [], color="0.55", linestyle=ls, marker=mk, label=label)
    if any(busy.values()):
        axes[1][0].plot([], [], linestyle="none", marker="o", ms=9, mfc="none", mec="0.55",
                        label=f"hollow: wall time of n = 1, or with load > {BUSY_LOAD:g}/core "
                              f"(noise, not signal)")
    axes[0][0].set_ylabel("task completion rate (share of tasks)")
    axes[1][0].set_ylabel("per epoch (ms, log scale)")
    ns = [len(v) for v in comp.values()]
    rows_ = -(-len(_legend_labels(axes)) // 4)  # the legend's rows, above the panels
    fig.suptitle(f"{group.title}: {count_note(rows)}\n({_band_note(ns)})",
                 y=1.03 + 0.045 * rows_ + 0.04)
    _legend(fig, axes)
    return fig


def _bars(group: Any, rows: Sequence[dict[str, Any]], algos: list[str]) -> Figure:
    metrics = [("completion_rate", "task completion rate (share of tasks)", 1.0, True),
               ("agent_critical_s_p50", "decision latency: critical path,\n"
                                        "agent median (ms, log scale)", 1e3, False),
               ("mean_moving_distance_km", "moving distance per agent (km)", 1.0, False)]
    have = {(r["scenario"], r["setting"]) for r in rows}
    panels = [p.points[0] for p in group.panels if (p.points[0].scenario, p.points[0].setting)
              in have]
    # constrained layout keeps each y-label clear of its neighbour's tick labels
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.6 * len(metrics), 3.8), squeeze=False,
                             layout="constrained")
    width = 0.8 / max(1, len(algos))
    wall = _values(rows, "agent_wall_s_mean")
    busy = _busy(rows)
    ns: list[int] = []
    for m, (metric, label, scale, rate) in enumerate(metrics):
        st = _values(rows, metric)
        ax = axes[0][m]
        for k, a in enumerate(algos):
            for i, p in enumerate(panels):
                v = st.get((a, p.scenario, p.setting))
                if not v:
                    continue
                ns.append(len(v))
                x = i + k * width
                ax.bar([x], [_mean(v) * scale], width, color=colour(a),
                       label=a if i == 0 else None)
                iv = interval(v, rate=rate)
                if iv is None:  # every run on its own
                    ax.plot([x] * len(v), [y * scale for y in v], "k.", ms=3, alpha=0.6)
                else:
                    ax.errorbar([x], [iv[0] * scale], yerr=[[(iv[0] - iv[1]) * scale],
                                                            [(iv[2] - iv[0]) * scale]],
                                capsize=3, color="k", linestyle="none")
                w = wall.get((a, p.scenario, p.setting))
                if metric == "agent_critical_s_p50" and w:
                    noisy = busy.get((a, p.scenario, p.setting), False)
                    ax.plot([x], [_mean(w) * scale], marker="o" if noisy else "x",
                            mfc="none", color="0.25", linestyle="none",
                            label=("emulator wall time (agent mean)" if not noisy else
                                   f"emulator wall time, n = 1 or load > {BUSY_LOAD:g}/core "
                                   f"(noise)"))
        ax.set_xticks([i + width * (len(algos) - 1) / 2 for i in range(len(panels))],
                      [p.x for p in panels])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
        if metric == "completion_rate":
            ax.set_ylim(0, 1.06)
        if metric == "agent_critical_s_p50":  # ms of critical path beside s of wall time
            ax.set_yscale("log")
    # below the panels, outside them: a legend inside would cover bars
    seen: dict[str, Any] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    fig.legend(list(seen.values()), list(seen), loc="outside lower center",
               ncol=max(1, len(seen)), frameon=False)
    fig.suptitle(f"{group.title}: {count_note(rows)} ({_band_note(ns)})")
    return fig


def _radios(group: Any, rows: Sequence[dict[str, Any]], algos: list[str]) -> Figure:
    """One panel per radio: each algorithm a point at (decision latency, completion), the
    latency the critical path's epoch median on one log scale shared by every panel
    (milliseconds to seconds: the radios side by side), each with its 95 % interval in both
    directions where it has n >= 3 runs (every run drawn on its own below that)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    comp = _values(rows, "completion_rate")
    lat = _values(rows, "critical_s_p50")
    panels = [pn for pn in group.panels
              if any((a, pn.points[0].scenario, pn.points[0].setting) in comp for a in algos)]
    if not panels:
        raise ValueError(f"experiment {group.name}: no panel has a finished run to draw")
    cols = min(3, len(panels))
    nrow = -(-len(panels) // cols)
    fig, axes = plt.subplots(nrow, cols, figsize=(4.2 * cols, 3.6 * nrow), squeeze=False,
                             sharex=True, sharey=True, layout="constrained")
    ns: list[int] = []
    for j, panel in enumerate(panels):
        ax = axes[j // cols][j % cols]
        p = panel.points[0]
        for a in algos:
            k = (a, p.scenario, p.setting)
            if k not in comp or k not in lat:
                continue
            cv, lv = comp[k], lat[k]
            ns.append(len(cv))
            col, mk = colour(a), marker(a)
            ci, li = interval(cv, rate=True), interval(lv, rate=False)
            if ci is None or li is None:
                ax.plot(lv, cv, linestyle="none", marker=mk, color=col, alpha=0.5, ms=4)
                ax.plot([_mean(lv)], [_mean(cv)], linestyle="none", marker=mk, color=col,
                        label=a, ms=7)
            else:
                ax.errorbar([li[0]], [ci[0]], xerr=[[li[0] - li[1]], [li[2] - li[0]]],
                            yerr=[[ci[0] - ci[1]], [ci[2] - ci[0]]], marker=mk, color=col,
                            capsize=3, linestyle="none", label=a, ms=6)
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(LogLocator(base=10))
        ax.xaxis.set_major_formatter(FuncFormatter(_seconds_label))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.tick_params(axis="x", labelbottom=True)
        ax.set_title(panel.title)
        ax.set_xlabel(panel.xlabel)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    for j in range(len(panels), nrow * cols):
        axes[j // cols][j % cols].set_visible(False)
    for i in range(nrow):
        axes[i][0].set_ylabel("task completion rate")
    seen: dict[str, Any] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    fig.legend(list(seen.values()), list(seen), loc="outside lower center",
               ncol=max(1, min(len(seen), 8)), frameon=False)
    fig.suptitle(f"{group.title}: {count_note(rows)} ({_band_note(ns)})")
    return fig


def comparison_figure(rows: Sequence[dict[str, Any]], metric: str, by: str) -> Figure:
    """A comparison's ``metric`` per value of column ``by``, one bar per algorithm (mean
    over the runs, its 95 % interval where it has n >= 3, every run's value below that)."""
    if not rows:
        raise ValueError("the comparison has no finished run to draw")
    if by not in rows[0] or metric not in rows[0]:
        raise ValueError(f"no column {by if by not in rows[0] else metric!r} in the rows "
                         f"(columns: {', '.join(list(rows[0])[:12])}, ...)")
    algos = list(dict.fromkeys(str(r["algorithm"]) for r in rows))
    xs = list(dict.fromkeys(str(r[by]) for r in rows))
    rate = metric in ("completion_rate", "weighted_completion_rate", "collision_share")
    fig, ax = plt.subplots(figsize=(max(6.0, 0.6 * len(xs) * max(1, len(algos))), 3.8),
                           layout="constrained")
    width = 0.8 / max(1, len(algos))
    ns: list[int] = []
    for k, a in enumerate(algos):
        for i, x in enumerate(xs):
            v = [float(r[metric]) for r in rows if str(r["algorithm"]) == a
                 and str(r[by]) == x and r.get(metric) not in (None, "")]
            if not v:
                continue
            ns.append(len(v))
            pos = i + k * width
            ax.bar([pos], [_mean(v)], width, color=colour(a), label=a if i == 0 else None)
            iv = interval(v, rate=rate)
            if iv is None:
                ax.plot([pos] * len(v), v, "k.", ms=3, alpha=0.6)
            else:
                ax.errorbar([pos], [iv[0]], yerr=[[iv[0] - iv[1]], [iv[2] - iv[0]]], capsize=3,
                            color="k", linestyle="none")
    ax.set_xticks([i + width * (len(algos) - 1) / 2 for i in range(len(xs))], xs)
    ax.set_xlabel(by)
    ax.set_ylabel(metric)
    if rate:
        ax.set_ylim(0, 1.02)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(frameon=False, fontsize="small")
    ax.set_title(f"{metric} by {by}\n{count_note(rows)} ({_band_note(ns)})", fontsize="medium")
    return fig


def _seconds_label(v: float, _pos: Any) -> str:
    """A latency tick: ``1 ms``, ``100 ms``, ``10 s``."""
    if v >= 1.0:
        return f"{v:g} s"
    return f"{v * 1e3:g} ms"


KIND_STYLE = {"uav": ("tab:blue", "UAV"), "worker": ("tab:green", "worker"),
              "vehicle": ("tab:orange", "vehicle")}


def _run_folder(run_dir: Path, what: str) -> Path:
    """``run_dir`` if it holds one run's files; otherwise a clear error naming what it is."""
    need_folder(run_dir)
    if (run_dir / "result.json").is_file():
        return run_dir
    if (run_dir / "runs.csv").is_file() or (run_dir / "runs").is_dir():
        raise ScenarioError(f"{run_dir} is a compare/experiment folder; {what} needs one run's "
                            f"folder, e.g. one of {run_dir / 'runs'}/.../seed0")
    raise ScenarioError(f"{run_dir}: no result.json (not the folder of a finished run)")


def plot_trajectory(run_dir: Path, out: Path) -> Path:
    """Agents' paths, task points (completed filled) and charge points of one run (2-D Fig. 13)."""
    run_dir = _run_folder(run_dir, "plot trajectory")
    for name in ("scenario.json", "trajectory.csv"):
        if not (run_dir / name).is_file():
            raise ScenarioError(f"{run_dir}: no {name} (written by `swarm run`)")
    result = check_run_folder(run_dir)  # one run, whole: not a mix of two, nor cut short
    scen = read_json_doc(run_dir / "scenario.json", "scenario")
    done = set(result.get("tasks_done_ids", []))
    paths: dict[int, tuple[str, list[tuple[float, float]]]] = {}
    with (run_dir / "trajectory.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            if r["online"] in ("1", "true", "True"):
                aid = int(r["agent"])
                paths.setdefault(aid, (r["kind"], []))[1].append((float(r["x"]), float(r["y"])))
    fig, ax = plt.subplots(figsize=(7, 7 * scen["height"] / max(scen["width"], 1e-9)))
    for kind, pts in paths.values():
        col, _ = KIND_STYLE[kind]
        xs, ys = zip(*pts, strict=True)
        ax.plot(xs, ys, "-", color=col, lw=0.8, alpha=0.6)
        ax.plot(xs[-1:], ys[-1:], ".", color=col, ms=4)
    tx = [(t["x"], t["y"], t["id"] in done) for t in scen["tasks"]]
    ax.scatter([x for x, _, d in tx if d], [y for _, y, d in tx if d], marker="s", s=30,
               color="black", label="task point (completed)")
    ax.scatter([x for x, _, d in tx if not d], [y for _, y, d in tx if not d], marker="s", s=30,
               facecolor="none", edgecolor="black", label="task point (open)")
    ax.scatter([c["x"] for c in scen["charges"]], [c["y"] for c in scen["charges"]], marker="^",
               s=50, color="tab:red", label="charge point")
    for col, label in KIND_STYLE.values():
        ax.plot([], [], "-", color=col, label=f"{label} path")
    ax.set_xlim(0, scen["width"])
    ax.set_ylim(0, scen["height"])
    ax.set_aspect("equal")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), frameon=False, fontsize=8)
    ax.set_title(f"{result['algorithm']} on {result['scenario']} (1 seed: {result['seed']}): "
                 f"{result['tasks_completed']}/{result['tasks_total']} tasks")
    return _save(fig, out)


def collect_results(dirs: Sequence[Path], labels: Sequence[str] | None = None
                    ) -> list[dict[str, Any]]:
    """The result documents under ``dirs``: a run folder gives its own, a compare or
    experiment folder every run below it. A folder with none is a clear error. With
    ``labels`` (one per folder) each document carries its folder's label as ``_label``.

    Every document is validated (a file that is not a result is an error naming it); an
    interrupted run below a compare or experiment folder covers only the epochs it did, so
    it is left out of the figures, with a warning, rather than counted as a whole run (a
    run folder given by itself is drawn as it is)."""
    check_labels(labels, dirs)
    found: list[dict[str, Any]] = []
    skipped: list[Path] = []
    for k, d in enumerate(dirs):
        need_folder(d)
        alone = (d / "result.json").is_file()
        files = [d / "result.json"] if alone else sorted(d.rglob("result.json"))
        if not files:
            raise ScenarioError(f"{d}: no result.json in it or below it (give a run folder or "
                                f"a compare folder)")
        for f in files:
            doc = read_result(f)
            if doc.get("status", "complete") != "complete" and not alone:
                skipped.append(f)
                continue
            if labels is not None:
                doc["_label"] = labels[k]
            found.append(doc)
    if skipped:
        print(f"warning: left out {len(skipped)} interrupted run(s) (their figures cover only "
              f"the epochs done), e.g. {skipped[0]}", file=sys.stderr)
    if not found:
        raise ScenarioError(f"{', '.join(map(str, dirs))}: no finished run to draw (every "
                            f"run there was interrupted)")
    return found


#: ``params`` of a result that do not change what a run does (how it was carried, where
#: its instance came from): runs that differ only in these are one setting
NOT_SETTING = frozenset({"scenario_seed", "scenario_digest", "hop_s", "standing",
                         "phase_timeout_ms"}) | CARRIAGE


class PoolingError(ScenarioError):
    """Runs of different settings would be pooled into one line (``pool`` not asked)."""


def _flat(d: Any, prefix: str = "") -> dict[str, str]:
    if isinstance(d, dict):
        out: dict[str, str] = {}
        for k, v in d.items():
            out |= _flat(v, f"{prefix}{k}.")
        return out
    return {prefix[:-1]: json.dumps(d, sort_keys=True)}


def setting_of(r: dict[str, Any]) -> dict[str, str]:
    """What makes a run's setting (besides its scenario and seed): its algorithm and every
    parameter that changes the schedule (the algorithm's, the radio, the times, ...)."""
    params = {k: v for k, v in (r.get("params") or {}).items() if k not in NOT_SETTING}
    return {"algorithm": str(r["algorithm"]), **_flat(params)}


def _differences(rs: Sequence[dict[str, Any]]) -> list[str]:
    sets = [setting_of(r) for r in rs]
    keys = sorted(set().union(*sets))
    out = []
    for k in keys:
        vals = sorted({s.get(k, "(none)") for s in sets})
        if len(vals) > 1:
            out.append(f"{k} ({' vs '.join(v.strip(chr(34)) for v in vals[:3])}"
                       f"{', ...' if len(vals) > 3 else ''})")
    return out


def completion_curves(results: Sequence[dict[str, Any]], step_min: float = 1.0, *,
                      pool: bool = False) -> dict[str, dict[str, Any]]:
    """Per line (the folder's ``_label`` where given, else the algorithm): the completion
    rate of every run over a common time grid, the mean, its 95 % Student-t half-width
    (``ci95``) and a bootstrap interval inside [0, 1] (``lo``, ``hi``), and what went in.

    A line pools its runs over seeds (and scenario seeds) only: runs of one line whose
    settings differ (a loss of 0 and of 0.3, two radii) raise :class:`PoolingError`
    naming the difference, unless ``pool`` (``--pool``) asks for it."""
    by_line: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in results:
        by_line[r.get("_label") or r["algorithm"]].append(r)
    if not pool:
        for line, rs in by_line.items():
            diff = _differences(rs)
            if diff:
                raise PoolingError(
                    f"the runs of line {line!r} differ in {'; '.join(diff[:4])}: one line "
                    f"would pool different settings. Give each folder its own line (--label "
                    f"NAME once per folder), plot them apart, or pool them on purpose (--pool)")
    limit = max(float(r["params"]["limit_time"]) for r in results)
    grid = [k * step_min for k in range(int(limit / step_min) + 1)]
    curves: dict[str, dict[str, Any]] = {}
    for line, rs in by_line.items():
        per_run = []
        for r in rs:
            times = sorted(r["task_completion_times_min"])
            total = max(int(r["tasks_total"]), 1)
            per_run.append([sum(1 for c in times if c <= t) / total for t in grid])
        cols = [[run[i] for run in per_run] for i in range(len(grid))]
        stats_ = [ci95(c) for c in cols]
        boot = [rate_interval(c) for c in cols]
        curves[line] = {"t": grid, "mean": [m for m, _ in stats_], "ci95": [h for _, h in stats_],
                        "lo": [b[1] for b in boot], "hi": [b[2] for b in boot],
                        "per_run": per_run, "runs": len(rs),
                        "algorithms": sorted({r["algorithm"] for r in rs}),
                        "seeds": sorted({r["seed"] for r in rs}),
                        "scenarios": sorted({r["scenario"] for r in rs}),
                        "pooled": _differences(rs)}
    return curves


def _line_order(name: str) -> tuple[bool, int, str]:
    return (name not in PALETTE, list(PALETTE).index(name) if name in PALETTE else 0, name)


def completion_figure(results: Sequence[dict[str, Any]], *, labelled: bool = False,
                      pool: bool = False) -> Figure:
    """Completion over simulated time: a panel per scenario (unless ``pool``), one line
    per algorithm (or per folder label) in each: the mean over its runs (seeds), with a
    95 % percentile-bootstrap band (inside [0, 1]) where a line has at least
    :data:`BAND_MIN` runs, and every run drawn thin where it has fewer."""
    scen = sorted({_scenario_name(r) for r in results})
    groups = [(sc, [r for r in results if _scenario_name(r) == sc]) for sc in scen] \
        if not pool and len(scen) > 1 else [(scen[0] if len(scen) == 1 else None, list(results))]
    n = len(groups)
    cols = min(n, 3)
    rows_ = -(-n // cols)
    fig, axs = plt.subplots(rows_, cols, figsize=(7 if n == 1 else 4.8 * cols, 4.2 * rows_),
                            squeeze=False, sharey=True)
    ns: list[int] = []
    pooled: list[str] = []
    for g, (sc, rs) in enumerate(groups):
        ax = axs[g // cols][g % cols]
        curves = completion_curves(rs, pool=pool)
        order = (list(dict.fromkeys(r["_label"] for r in rs)) if labelled
                 else sorted(curves, key=_line_order))
        for k, name in enumerate(order):
            c = curves[name]
            algo = c["algorithms"][0]
            # a labelled line of an algorithm shown twice gets its own colour
            twice = labelled and sum(curves[o]["algorithms"][0] == algo for o in curves) > 1
            col = _EXTRA[k % len(_EXTRA)] if twice else colour(algo if labelled else name)
            runs = c["runs"]
            ns.append(runs)
            pooled += c["pooled"]
            ax.plot(c["t"], c["mean"], color=col, lw=1.8, label=f"{name} (n = {runs})")
            if runs >= BAND_MIN:
                ax.fill_between(c["t"], c["lo"], c["hi"], color=col, alpha=0.2, linewidth=0)
            elif runs > 1:
                for run in c["per_run"]:
                    ax.plot(c["t"], run, color=col, lw=0.6, alpha=0.5)
        if n > 1:
            ax.set_title(f"{sc}: {count_note(rs)}", fontsize=9)
        ax.set_xlabel("simulated time (min)")
        if g % cols == 0:
            ax.set_ylabel("task completion rate (share of tasks)")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(frameon=False, fontsize=8, loc="upper left")
    for g in range(n, rows_ * cols):
        axs[g // cols][g % cols].set_visible(False)
    where = f" on {scen[0]}" if len(scen) == 1 else (
        ", one panel per scenario" if n > 1 else f": {len(scen)} scenarios pooled (--pool)")
    over = sorted({d.split(" (")[0] for d in pooled})
    pool_note = f"; pooled on purpose over {', '.join(over)}" if over else ""
    method = "95 % percentile bootstrap over runs"
    title = (f"Task completion over time{where}: {count_note(results)}{pool_note}\n"
             f"({_band_note(ns, method)})")
    if n == 1:
        axs[0][0].set_title(title, fontsize=10)
    else:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def plot_completion(run_dirs: Sequence[Path], out: Path, labels: Sequence[str] | None = None,
                    *, pool: bool = False) -> Path:
    """:func:`completion_figure` of the runs under ``run_dirs`` (run and/or compare
    folders; ``labels``: one per folder, each folder its own line), as a PNG. Runs of
    different settings in one line are an error unless ``pool``."""
    return _save(completion_figure(collect_results(run_dirs, labels), labelled=labels is not None,
                                   pool=pool), out)
