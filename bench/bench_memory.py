"""Benchmark: a whole default run and one epoch on the in-memory runtime.

    .venv/bin/python -m bench.bench_memory [--seeds 3]

Prints wall time of the whole default run (Random_1, HoAs-PALN) per seed, the
per-epoch decision wall time (mean, p50, p99, max) and per-agent decision p99.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from tools.runs.single import RunSpec, run_once


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--algo", default="hoas-paln")
    a = ap.parse_args()
    totals, epochs, agents = [], [], []
    for s in range(a.seeds):
        t0 = time.perf_counter()
        r = run_once(RunSpec(algorithm=a.algo, seed=s))
        totals.append(time.perf_counter() - t0)
        epochs += [e["wall_s"] for e in r["epochs"]]
        agents.append(r["decision"]["agent_wall_s_p99"])
        print(f"seed {s}: whole run {totals[-1]:.3f} s, completion {r['completion_rate']:.3f}, "
              f"rounds mean {r['decision']['rounds_mean']:.1f}, "
              f"frames {sum(e['frames_sent'] for e in r['epochs'])}")
    ep = np.asarray(epochs) * 1e3
    print(f"whole default run ({a.algo}, memory): mean {statistics.mean(totals):.3f} s "
          f"over {a.seeds} seeds")
    print(f"epoch decision wall: mean {ep.mean():.1f} ms, p50 {np.percentile(ep, 50):.1f} ms, "
          f"p99 {np.percentile(ep, 99):.1f} ms, max {ep.max():.1f} ms ({len(ep)} epochs)")
    print(f"per-agent decision wall p99 (mean over seeds): {statistics.mean(agents) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
