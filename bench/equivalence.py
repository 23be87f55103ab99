"""Equivalence on the default scenario: memory (lockstep) vs Zenoh in one process vs
Zenoh with 4 agent-host processes, seeds 0..2 (docs/spec.md §5).

    python -m bench.equivalence [--seeds 0 1 2] [--loss 0.0]
"""

from __future__ import annotations

import argparse
import time

from tools.runs.single import RunSpec, run_once


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--loss", type=float, default=0.0)
    a = ap.parse_args()
    radio = {"loss": a.loss} if a.loss else {}
    print(f"{'seed':>4} {'runtime':<12} {'digest':<14} {'done':>4} {'timeouts':>8} {'wall s':>7}")
    ok = True
    for seed in a.seeds:
        digests = set()
        for label, kw in (("memory", {"transport": "memory"}),
                          ("zenoh-1", {"transport": "zenoh"}),
                          ("zenoh-4proc", {"transport": "zenoh", "processes": 4})):
            t = time.perf_counter()
            res = run_once(RunSpec(seed=seed, radio=radio, **kw))  # type: ignore[arg-type]
            digests.add((res["schedule_digest"], res["tasks_completed"]))
            print(f"{seed:>4} {label:<12} {res['schedule_digest'][:12]:<14} "
                  f"{res['tasks_completed']:>4} {res['phase_timeouts']:>8} "
                  f"{time.perf_counter() - t:>7.2f}", flush=True)
        ok &= len(digests) == 1
    print("IDENTICAL" if ok else "DIFFERENT")


if __name__ == "__main__":
    main()
