"""Completion, decision time and rounds of the baselines and references, with ratios to the oracle.

    python -m bench.baselines [--scenario random_1] [--limit-time 180] [--seeds 5]
        [--algos oracle,greedy,...]

Prints a markdown table (the one in docs/baselines.md). Runs sequentially in this
process: the oracle's per-epoch cache is per process, which is also how it runs.
The row ``oracle`` is told the run's LimitTime (its ``limit_time`` parameter, the
reference); the pseudo-name ``oracle-agnostic`` is the oracle without it.
"""

from __future__ import annotations

import argparse
import statistics
import time

from swarm.algorithms import registered
from tools.runs.single import RunSpec, run_once


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="random_1")
    ap.add_argument("--limit-time", type=float, default=180.0)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--algos", default=",".join([*registered(), "oracle-agnostic"]))
    a = ap.parse_args(argv)
    algos = [s for s in a.algos.split(",") if s]
    if "oracle" in algos:  # the reference first
        algos.remove("oracle")
        algos.insert(0, "oracle")
    rows: dict[str, list[dict[str, float]]] = {}
    for algo in algos:
        rows[algo] = []
        for seed in range(a.seeds):
            t0 = time.perf_counter()
            name = "oracle" if algo == "oracle-agnostic" else algo
            told = {"limit_time": a.limit_time} if algo == "oracle" else {}
            r = run_once(RunSpec(scenario=a.scenario, algorithm=name, seed=seed,
                                 limit_time=a.limit_time, algo_params=told))
            rows[algo].append({"done": r["tasks_completed"], "rate": r["completion_rate"],
                               "wall": r["decision"]["epoch_wall_s_mean"],
                               "rounds": r["decision"]["rounds_mean"],
                               "run_s": time.perf_counter() - t0})
    ref = rows.get("oracle")
    print(f"{a.scenario}, limit_time {a.limit_time:g}, seeds 0..{a.seeds - 1}\n")
    print("| algorithm | completion mean | per seed (tasks) | epoch wall mean, ms | rounds mean "
          "| ratio to oracle | seeds above oracle |")
    print("|---|---|---|---|---|---|---|")
    for algo, rs in rows.items():
        rate = statistics.fmean(r["rate"] for r in rs)
        wall = statistics.fmean(r["wall"] for r in rs) * 1000
        rounds = statistics.fmean(r["rounds"] for r in rs)
        per = ", ".join(str(int(r["done"])) for r in rs)
        if ref:
            ratio = sum(r["done"] for r in rs) / max(1, sum(r["done"] for r in ref))
            above = sum(r["done"] > o["done"] for r, o in zip(rs, ref, strict=True))
            rtxt, atxt = f"{ratio:.3f}", str(above)
        else:
            rtxt = atxt = "-"
        print(f"| {algo} | {rate:.4f} | {per} | {wall:.1f} | {rounds:.2f} | {rtxt} | {atxt} |")


if __name__ == "__main__":
    main()
