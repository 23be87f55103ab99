"""HoAs-PALN and HoAs-RALN with ``order=simultaneous`` against ``order=sequential``.

    python -m bench.hoas_order [--scenario random_1] [--seeds 0-4] [--jobs 1]
        [--out runs/hoas-order]

The default setting and the LimitTime, Interval and Radius lines of Table 2 (memory
runtime, every run a real run through ``swarm compare``'s grid, resumable from
``--out``). Prints a markdown table (the one in docs/experiments.md): completion,
negotiation rounds per epoch, epochs that hit the round cap, the decision's critical
path (p50 over epochs, mean over seeds) and frames sent, each the mean over seeds.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

from tools.runs.compare import Cell, parse_seeds, run_grid

LINES: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = (
    ("default", ()),
    ("LimitTime 120", (("limit_time", 120.0),)),
    ("LimitTime 240", (("limit_time", 240.0),)),
    ("Interval 10", (("interval", 10.0),)),
    ("Interval 15", (("interval", 15.0),)),
    ("Radius 6", (("radius", 6.0),)),
    ("Radius 10", (("radius", 10.0),)),
)
ORDERS = ("simultaneous", "sequential")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="random_1")
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--algos", default="hoas-paln,hoas-raln")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("runs/hoas-order"))
    a = ap.parse_args(argv)
    seeds = parse_seeds(a.seeds)
    cells: list[Cell] = []
    for _label, ov in LINES:
        for order in ORDERS:
            setting = ",".join([f"order={order}", *(f"{k}={v:g}" for k, v in ov)])
            for algo in a.algos.split(","):
                cells += [Cell(algo, a.scenario, s, setting,
                               (*ov, ("algo_params", (("order", order),)))) for s in seeds]
    outcome = run_grid(cells, a.out, jobs=a.jobs, progress=False, bound="off")
    for cell, msg in outcome.failures:
        print(f"failed: {cell}: {msg}")
    print("| setting | algorithm | order | completion | rounds/epoch | cap hits (epochs) "
          "| critical p50 | frames sent |")
    print("|---|---|---|---|---|---|---|---|")
    for label, ov in LINES:
        for algo in a.algos.split(","):
            for order in ORDERS:
                setting = ",".join([f"order={order}", *(f"{k}={v:g}" for k, v in ov)])
                docs = [json.loads((Cell(algo, a.scenario, s, setting).folder(a.out)
                                    / "result.json").read_text()) for s in seeds]
                cap = docs[0]["params"]["algorithm"]["max_rounds"]
                comp = [d["completion_rate"] for d in docs]
                rounds = [d["decision"]["rounds_mean"] for d in docs]
                hits = [sum(e["rounds"] >= cap for e in d["epochs"]) for d in docs]
                epochs = [len(d["epochs"]) for d in docs]
                crit = [d["decision"]["critical_s_p50"] for d in docs]
                frames = [d["frames"]["frames_sent"] for d in docs]
                print(f"| {label} | {algo} | {order} | {100 * statistics.mean(comp):.1f} % "
                      f"| {statistics.mean(rounds):.1f} | {statistics.mean(hits):.1f} of "
                      f"{statistics.mean(epochs):.0f} | {1000 * statistics.mean(crit):.2f} ms "
                      f"| {statistics.mean(frames):.0f} |")


if __name__ == "__main__":
    main()
