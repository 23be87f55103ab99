"""Markdown tables from a compare directory (``runs.csv``), for docs/results.md.

Each algorithm's completion is also given as a ratio to the oracle's on the same
scenario and seed (mean of per-seed ratios), when the oracle is in the grid.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

from tools.compare import ci95, read_csv

COLUMNS = (
    ("completion_rate", "completion", 100.0, "{:.1f} ± {:.1f} %"),
    ("weighted_completion_rate", "weighted", 100.0, "{:.1f} %"),
    ("epoch_wall_s_mean", "epoch wall", 1e3, "{:.1f} ms"),
    ("agent_wall_s_p99", "agent p99", 1e3, "{:.1f} ms"),
    ("critical_s_p50", "critical p50", 1e3, "{:.1f} ms"),
    ("critical_s_p99", "critical p99", 1e3, "{:.1f} ms"),
    ("cpu_s_total", "agents' CPU", 1.0, "{:.2f} s"),
    ("rounds_mean", "rounds", 1.0, "{:.1f}"),
    ("frames_sent", "frames sent", 1.0, "{:.0f}"),
    ("mean_moving_distance_km", "moved km/agent", 1.0, "{:.2f}"),
    ("charging_events", "charges", 1.0, "{:.1f}"),
)


def markdown(run_dir: Path, command: str, order: Sequence[str] = ()) -> str:
    rows = read_csv(run_dir / "runs.csv")
    if not rows:
        raise ValueError(f"{run_dir / 'runs.csv'} has no runs")
    by: dict[tuple[str, str, str], list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        by[(r["scenario"], r["setting"], r["algorithm"])].append(r)
    oracle = {(r["scenario"], r["setting"], r["seed"]): float(r["completion_rate"])
              for r in rows if r["algorithm"] == "oracle"}
    out = [f"Produced by `{command}` (then `swarm report {run_dir}`).", ""]
    scenarios = sorted({(k[0], k[1]) for k in by})
    for scen, setting in scenarios:
        algos = sorted({k[2] for k in by if k[:2] == (scen, setting)},
                       key=lambda a: (order.index(a) if a in order else len(order), a))
        seeds = len(by[(scen, setting, algos[0])])
        out.append(f"### {scen} ({setting}, {seeds} seeds)")
        out.append("")
        head = ["algorithm", *[c[1] for c in COLUMNS], "ratio to oracle"]
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "---|" * len(head))
        for a in algos:
            g = by[(scen, setting, a)]
            cells = [a]
            for key, _, scale, fmt in COLUMNS:
                if key not in g[0]:  # a grid run before the column existed
                    cells.append("-")
                    continue
                m, h = ci95([float(r[key]) * scale for r in g])
                cells.append(fmt.format(m, h) if fmt.count("{") == 2 else fmt.format(m))
            ratios = [float(r["completion_rate"]) / oracle[(scen, setting, r["seed"])]
                      for r in g if oracle.get((scen, setting, r["seed"]))]
            cells.append(f"{sum(ratios) / len(ratios):.2f}" if ratios and a != "oracle" else "-")
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)
