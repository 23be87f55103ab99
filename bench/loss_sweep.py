"""Loss sweep on the default scenario: completion should degrade without a cliff and every
epoch should terminate (no phase timeout: lost frames are known to the receiver's radio
layer, so nobody waits for them).

    python -m bench.loss_sweep [--losses 0 0.1 0.2 0.5] [--seeds 0 1 2] [--transport zenoh]
"""

from __future__ import annotations

import argparse

import numpy as np

from tools.runs.single import RunSpec, run_once


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--losses", type=float, nargs="+", default=[0.0, 0.1, 0.2, 0.5])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--transport", default="zenoh")
    ap.add_argument("--processes", type=int, default=0)
    a = ap.parse_args()
    print(f"{'loss':>5} {'completion mean':>15} {'per seed':<24} {'rounds':>6} {'epochs':>6} "
          f"{'timeouts':>8} {'dropped/sent':>12} {'epoch p50 ms':>12}")
    for loss in a.losses:
        rates, rounds, n_ep, tos, drop, sent, p50 = [], [], 0, 0, 0, 0, []
        for seed in a.seeds:
            res = run_once(RunSpec(seed=seed, transport=a.transport, processes=a.processes,
                                   radio={"loss": loss}))
            rates.append(res["completion_rate"])
            rounds.append(res["decision"]["rounds_mean"])
            n_ep += len(res["epochs"])
            tos += res["phase_timeouts"]
            drop += res["frames"]["frames_dropped"]
            sent += res["frames"]["frames_delivered"] + res["frames"]["frames_dropped"]
            p50.append(res["decision"]["epoch_wall_s_p50"])
        per = " ".join(f"{r:.1%}" for r in rates)
        print(f"{loss:>5.2f} {np.mean(rates):>15.1%} {per:<24} {np.mean(rounds):>6.1f} "
              f"{n_ep:>6} {tos:>8} {drop / max(sent, 1):>12.3f} {np.mean(p50) * 1e3:>12.1f}",
              flush=True)


if __name__ == "__main__":
    main()
