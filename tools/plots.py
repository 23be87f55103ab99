"""Pictures from result files (matplotlib, Agg): experiment groups, trajectories, completion."""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from tools.compare import ci95

MARKERS = "osD^vP*Xh"


def _save(fig: Figure, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp.png")
    fig.savefig(tmp, dpi=120, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(out)
    return out


def _stats(rows: Sequence[dict[str, Any]], metric: str) -> dict[tuple[str, str, str], tuple[float, float]]:
    acc: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for r in rows:
        acc[(r["algorithm"], r["scenario"], r["setting"])].append(float(r[metric]))
    return {k: ci95(v) for k, v in acc.items()}


def _bound_of(rows: Sequence[dict[str, Any]], point: Any) -> float | None:
    """Mean over seeds of the ``upper_bound`` column at one point (None if absent)."""
    seen: dict[Any, float] = {}
    for r in rows:
        if r["scenario"] == point.scenario and r["setting"] == point.setting \
                and r.get("upper_bound") not in (None, ""):
            seen[r["seed"]] = float(r["upper_bound"])
    return sum(seen.values()) / len(seen) if seen else None


def plot_group(group: Any, rows: Sequence[dict[str, Any]], out: Path) -> Path:
    """One column per panel; rows: completion rate and mean epoch decision time."""
    algos = [a for a in group.algorithms if any(r["algorithm"] == a for r in rows)]
    if group.kind == "bars":
        return _bars(group, rows, algos, out)
    comp, wall = _stats(rows, "completion_rate"), _stats(rows, "epoch_wall_s_mean")
    coup = _stats(rows, "coupling_strength")
    n = len(group.panels)
    fig, axes = plt.subplots(2, n, figsize=(3.6 * n, 6.2), squeeze=False)
    for j, panel in enumerate(group.panels):
        for k, a in enumerate(algos):
            pts = [(p, comp[key], wall[key]) for p in panel.points
                   if (key := (a, p.scenario, p.setting)) in comp]
            if not pts:
                continue
            if group.kind == "coupling":
                xs: list[Any] = [coup[(a, p.scenario, p.setting)][0] for p, _, _ in pts]
            else:
                xs = [p.x for p, _, _ in pts]
            style = {"marker": MARKERS[k % len(MARKERS)], "label": a, "capsize": 3}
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
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.suptitle(group.title, y=1.07)
    fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.97),
               ncol=min(len(labels), 8), frameon=False)
    return _save(fig, out)


def _bars(group: Any, rows: Sequence[dict[str, Any]], algos: list[str], out: Path) -> Path:
    metrics = [("completion_rate", "task completion rate", 1.0),
               ("agent_wall_s_mean", "agent decision wall time (ms)", 1e3),
               ("mean_moving_distance_km", "moving distance per agent (km)", 1.0)]
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.6), squeeze=False)
    panels = [p.points[0] for p in group.panels]
    width = 0.8 / max(1, len(algos))
    for m, (metric, label, scale) in enumerate(metrics):
        st = _stats(rows, metric)
        ax = axes[0][m]
        for k, a in enumerate(algos):
            vals = [st.get((a, p.scenario, p.setting), (0.0, 0.0)) for p in panels]
            ax.bar([i + k * width for i in range(len(panels))], [v[0] * scale for v in vals],
                   width, yerr=[v[1] * scale for v in vals], capsize=3, label=a)
        ax.set_xticks([i + width * (len(algos) - 1) / 2 for i in range(len(panels))],
                      [p.x for p in panels])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(frameon=False)
    fig.suptitle(group.title)
    return _save(fig, out)


KIND_STYLE = {"uav": ("tab:blue", "UAV"), "worker": ("tab:green", "worker"),
              "vehicle": ("tab:orange", "vehicle")}


def plot_trajectory(run_dir: Path, out: Path) -> Path:
    """Agents' paths, task points (completed filled) and charge points of one run (2-D Fig. 13)."""
    scen = json.loads((run_dir / "scenario.json").read_text())
    result = json.loads((run_dir / "result.json").read_text())
    done = set(result.get("tasks_done_ids", []))
    paths: dict[int, tuple[str, list[tuple[float, float]]]] = {}
    with (run_dir / "trajectory.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            if r["online"] == "1":
                aid = int(r["agent"])
                paths.setdefault(aid, (r["kind"], []))[1].append((float(r["x"]), float(r["y"])))
    fig, ax = plt.subplots(figsize=(7, 7 * scen["height"] / max(scen["width"], 1e-9)))
    for kind, pts in paths.values():
        colour, _ = KIND_STYLE[kind]
        xs, ys = zip(*pts, strict=True)
        ax.plot(xs, ys, "-", color=colour, lw=0.8, alpha=0.6)
        ax.plot(xs[-1:], ys[-1:], ".", color=colour, ms=4)
    tx = [(t["x"], t["y"], t["id"] in done) for t in scen["tasks"]]
    ax.scatter([x for x, _, d in tx if d], [y for _, y, d in tx if d], marker="s", s=30,
               color="black", label="task point (completed)")
    ax.scatter([x for x, _, d in tx if not d], [y for _, y, d in tx if not d], marker="s", s=30,
               facecolor="none", edgecolor="black", label="task point (open)")
    ax.scatter([c["x"] for c in scen["charges"]], [c["y"] for c in scen["charges"]], marker="^",
               s=50, color="tab:red", label="charge point")
    for colour, label in KIND_STYLE.values():
        ax.plot([], [], "-", color=colour, label=f"{label} path")
    ax.set_xlim(0, scen["width"])
    ax.set_ylim(0, scen["height"])
    ax.set_aspect("equal")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), frameon=False, fontsize=8)
    ax.set_title(f"{result['algorithm']} on {result['scenario']} (seed {result['seed']}): "
                 f"{result['tasks_completed']}/{result['tasks_total']} tasks")
    return _save(fig, out)


def plot_completion(run_dirs: Sequence[Path], out: Path) -> Path:
    """Completed tasks over simulated time, one step line per run."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for d in run_dirs:
        r = json.loads((d / "result.json").read_text())
        times = r["task_completion_times_min"]
        limit = r["params"]["limit_time"]
        xs = [0.0, *times, limit]
        ys = [0, *range(1, len(times) + 1), len(times)]
        ax.step(xs, [y / max(r["tasks_total"], 1) for y in ys], where="post",
                label=f"{r['algorithm']} {r['scenario']} s{r['seed']}")
    ax.set_xlabel("simulated time (min)")
    ax.set_ylabel("task completion rate")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(frameon=False, fontsize=8)
    return _save(fig, out)
