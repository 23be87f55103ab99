"""Pictures from result files (matplotlib, Agg): experiment groups, trajectories, completion.

Every figure has a title and says how many seeds it shows; an algorithm has one colour
in every figure (:func:`colour`), whatever else is drawn beside it.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from scenarios.model import ScenarioError
from swarm.atomic import atomic_write_bytes
from tools.compare import ci95
from tools.runfolder import check_run_folder

MARKERS = "osD^vP*Xh"

#: The built-in algorithms' colours (tab10), fixed so a method looks the same everywhere.
PALETTE: dict[str, str] = {
    "greedy": "#7f7f7f", "kwta": "#8c564b", "hoas-raln": "#ff7f0e", "hoas-paln": "#1f77b4",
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


def _seeds_note(seeds: set[Any]) -> str:
    n = len(seeds)
    return f"{n} seed{'s' if n != 1 else ''}" + (" (mean ± 95 % CI)" if n > 1 else "")


def _save(fig: Figure, out: Path) -> Path:
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    finally:
        plt.close(fig)
    return atomic_write_bytes(Path(out), buf.getvalue())


def _stats(rows: Sequence[dict[str, Any]], metric: str) -> dict[tuple[str, str, str], tuple[float, float]]:
    acc: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for r in rows:
        acc[(r["algorithm"], r["scenario"], r["setting"])].append(float(r[metric]))
    return {k: ci95(v) for k, v in acc.items()}


def _legend(fig: Figure, axes: Any) -> None:
    """One legend for the whole figure, from every panel (the first may be empty)."""
    seen: dict[str, Any] = {}
    for ax in axes.flat:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="lower center",
                   bbox_to_anchor=(0.5, 0.97), ncol=min(len(seen), 8), frameon=False)


def _bound_of(rows: Sequence[dict[str, Any]], point: Any) -> float | None:
    """Mean over seeds of the ``upper_bound`` column at one point (None if absent)."""
    seen: dict[Any, float] = {}
    for r in rows:
        if r["scenario"] == point.scenario and r["setting"] == point.setting \
                and r.get("upper_bound") not in (None, ""):
            seen[r["seed"]] = float(r["upper_bound"])
    return sum(seen.values()) / len(seen) if seen else None


def plot_group(group: Any, rows: Sequence[dict[str, Any]], out: Path) -> Path:
    """One column per panel with data; rows: completion rate and mean epoch decision time."""
    algos = [a for a in group.algorithms if any(r["algorithm"] == a for r in rows)]
    seeds = {r["seed"] for r in rows}
    if group.kind == "bars":
        return _bars(group, rows, algos, out, seeds)
    comp, wall = _stats(rows, "completion_rate"), _stats(rows, "epoch_wall_s_mean")
    coup = _stats(rows, "coupling_strength")
    panels = [pn for pn in group.panels
              if any((a, p.scenario, p.setting) in comp for a in algos for p in pn.points)]
    if not panels:
        raise ValueError(f"experiment {group.name}: no panel has a finished run to draw")
    n = len(panels)
    fig, axes = plt.subplots(2, n, figsize=(3.6 * n, 6.2), squeeze=False)
    for j, panel in enumerate(panels):
        for a in algos:
            pts = [(p, comp[key], wall[key]) for p in panel.points
                   if (key := (a, p.scenario, p.setting)) in comp]
            if not pts:
                continue
            if group.kind == "coupling":
                xs: list[Any] = [coup[(a, p.scenario, p.setting)][0] for p, _, _ in pts]
            else:
                xs = [p.x for p, _, _ in pts]
            style = {"marker": marker(a), "label": a, "capsize": 3, "color": colour(a)}
            axes[0][j].errorbar(xs, [c[0] for _, c, _ in pts], yerr=[c[1] for _, c, _ in pts],
                                **style)
            axes[1][j].errorbar(xs, [w[0] * 1e3 for _, _, w in pts],
                                yerr=[w[1] * 1e3 for _, _, w in pts], **style)
        if group.kind == "lines":  # the sound upper bound of each setting (docs/bounds.md)
            bpts = [(p.x, b) for p in panel.points if (b := _bound_of(rows, p)) is not None]
            if bpts:
                axes[0][j].plot([x for x, _ in bpts], [b for _, b in bpts], "k--", lw=1.2,
                                label="upper bound")
        axes[0][j].set_title(panel.title)
        axes[1][j].set_xlabel(panel.xlabel)
        axes[0][j].set_ylim(0, 1.02)
        axes[0][j].grid(alpha=0.3)
        axes[1][j].grid(alpha=0.3)
    axes[0][0].set_ylabel("task completion rate")
    axes[1][0].set_ylabel("epoch decision wall time (ms)")
    fig.suptitle(f"{group.title}: {_seeds_note(seeds)}", y=1.07)
    _legend(fig, axes)
    return _save(fig, out)


def _bars(group: Any, rows: Sequence[dict[str, Any]], algos: list[str], out: Path,
          seeds: set[Any]) -> Path:
    metrics = [("completion_rate", "task completion rate", 1.0),
               ("agent_wall_s_mean", "agent decision wall time (ms)", 1e3),
               ("mean_moving_distance_km", "moving distance per agent (km)", 1.0)]
    have = {(r["scenario"], r["setting"]) for r in rows}
    panels = [p.points[0] for p in group.panels if (p.points[0].scenario, p.points[0].setting)
              in have]
    # constrained layout keeps each y-label clear of its neighbour's tick labels
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.6 * len(metrics), 3.8), squeeze=False,
                             layout="constrained")
    width = 0.8 / max(1, len(algos))
    for m, (metric, label, scale) in enumerate(metrics):
        st = _stats(rows, metric)
        ax = axes[0][m]
        for k, a in enumerate(algos):
            vals = [st.get((a, p.scenario, p.setting), (0.0, 0.0)) for p in panels]
            ax.bar([i + k * width for i in range(len(panels))], [v[0] * scale for v in vals],
                   width, yerr=[v[1] * scale for v in vals], capsize=3, label=a, color=colour(a))
        ax.set_xticks([i + width * (len(algos) - 1) / 2 for i in range(len(panels))],
                      [p.x for p in panels])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
        if metric == "completion_rate":
            ax.set_ylim(0, 1.02)
    # below the panels, outside them: a legend inside would cover bars
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=max(1, len(labels)),
               frameon=False)
    fig.suptitle(f"{group.title}: {_seeds_note(seeds)}")
    return _save(fig, out)


KIND_STYLE = {"uav": ("tab:blue", "UAV"), "worker": ("tab:green", "worker"),
              "vehicle": ("tab:orange", "vehicle")}


def _run_folder(run_dir: Path, what: str) -> Path:
    """``run_dir`` if it holds one run's files; otherwise a clear error naming what it is."""
    if not run_dir.is_dir():
        raise ScenarioError(f"{run_dir}: no such folder")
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
    check_run_folder(run_dir)  # one run, whole: not a mix of two, nor a file cut short
    scen = json.loads((run_dir / "scenario.json").read_text())
    result = json.loads((run_dir / "result.json").read_text())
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


def collect_results(dirs: Sequence[Path]) -> list[dict[str, Any]]:
    """The result documents under ``dirs``: a run folder gives its own, a compare or
    experiment folder every run below it. A folder with none is a clear error."""
    found: list[dict[str, Any]] = []
    for d in dirs:
        if not d.is_dir():
            raise ScenarioError(f"{d}: no such folder")
        files = [d / "result.json"] if (d / "result.json").is_file() else sorted(
            d.rglob("result.json"))
        if not files:
            raise ScenarioError(f"{d}: no result.json in it or below it (give a run folder or "
                                f"a compare folder)")
        for f in files:
            try:
                found.append(json.loads(f.read_text()))
            except json.JSONDecodeError as err:
                raise ScenarioError(f"{f}: not a result document ({err.msg})") from None
    return found


def completion_curves(results: Sequence[dict[str, Any]], step_min: float = 1.0
                      ) -> dict[str, dict[str, Any]]:
    """Per algorithm: the completion rate over a common time grid, its mean and 95 % CI
    half-width across the runs (seeds and scenarios) given, and the seeds counted."""
    by_algo: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in results:
        by_algo[r["algorithm"]].append(r)
    limit = max(float(r["params"]["limit_time"]) for r in results)
    grid = [k * step_min for k in range(int(limit / step_min) + 1)]
    curves: dict[str, dict[str, Any]] = {}
    for algo, rs in by_algo.items():
        per_run = []
        for r in rs:
            times = sorted(r["task_completion_times_min"])
            total = max(int(r["tasks_total"]), 1)
            per_run.append([sum(1 for c in times if c <= t) / total for t in grid])
        stats_ = [ci95([run[i] for run in per_run]) for i in range(len(grid))]
        curves[algo] = {"t": grid, "mean": [m for m, _ in stats_], "ci95": [h for _, h in stats_],
                        "runs": len(rs), "seeds": sorted({r["seed"] for r in rs}),
                        "scenarios": sorted({r["scenario"] for r in rs})}
    return curves


def plot_completion(run_dirs: Sequence[Path], out: Path) -> Path:
    """Completion over simulated time per algorithm: the mean over the runs found under
    ``run_dirs`` (run folders and/or compare folders) with its 95 % CI band."""
    results = collect_results(run_dirs)
    curves = completion_curves(results)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for algo in sorted(curves, key=lambda a: (a not in PALETTE, list(PALETTE).index(a)
                                               if a in PALETTE else 0, a)):
        c = curves[algo]
        col = colour(algo)
        ax.plot(c["t"], c["mean"], color=col,
                label=f"{algo} ({c['runs']} run{'s' if c['runs'] != 1 else ''})")
        if c["runs"] > 1:
            lo = [m - h for m, h in zip(c["mean"], c["ci95"], strict=True)]
            hi = [m + h for m, h in zip(c["mean"], c["ci95"], strict=True)]
            ax.fill_between(c["t"], lo, hi, color=col, alpha=0.2, linewidth=0)
    seeds = {r["seed"] for r in results}
    scen = sorted({r["scenario"] for r in results})
    where = scen[0] if len(scen) == 1 else f"{len(scen)} scenarios"
    ax.set_title(f"Task completion over time on {where}: {_seeds_note(seeds)}", fontsize=10)
    ax.set_xlabel("simulated time (min)")
    ax.set_ylabel("task completion rate")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(frameon=False, fontsize=8, loc="upper left")
    return _save(fig, out)
