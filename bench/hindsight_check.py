"""The hindsight planner against the exact optimum on small random instances.

The instances and shapes of ``bench.bounds_check`` (LimitTime 40, Interval 10). For each:
the exact optimum (exhaustive replay in the real world), the hindsight plan as the row
makes it (the exact search where it fits, the rollout planner otherwise), the rollout
planner alone (exact search off: what the large scenarios get), and the sound bound.
Prints how often each plan equals the optimum and how often the optimum is proven by
hindsight = bound.

    python -m bench.hindsight_check --instances 100
"""

from __future__ import annotations

import argparse
import time

from bench.bounds_check import SHAPES
from bench.small_instances import instance_options
from swarm.analysis.bounds import upper_bound
from swarm.analysis.exact import SearchTooLarge, exact_optimum, random_small_setup
from swarm.analysis.hindsight import plan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    instance_options(ap, 100)
    ap.add_argument("--moves", type=int, default=8)
    a = ap.parse_args()
    n = eq_row = eq_lns = le_bound = tight = too_large = 0
    lost = 0
    t0 = time.perf_counter()
    for seed in range(a.first_seed, a.first_seed + a.instances):
        s = random_small_setup(seed, limit_time=a.limit_time, **SHAPES[seed % len(SHAPES)])
        try:
            ex = exact_optimum(s, limit_time=a.limit_time, interval=a.interval)
        except SearchTooLarge:
            too_large += 1
            continue
        n += 1
        row = plan(s, limit_time=a.limit_time, interval=a.interval, moves=a.moves)
        lns = plan(s, limit_time=a.limit_time, interval=a.interval, moves=a.moves, exact=False)
        b = upper_bound(s, limit_time=a.limit_time, interval=a.interval).upper_bound_tasks
        eq_row += row.tasks == ex.tasks
        eq_lns += lns.tasks == ex.tasks
        lost += ex.tasks - lns.tasks
        le_bound += row.tasks <= b and lns.tasks <= b
        tight += row.tasks == b
    print(f"{n} instances ({too_large} too large for the exact search), "
          f"{time.perf_counter() - t0:.0f} s")
    print(f"hindsight row (exact search where it fits) = optimum: {eq_row}/{n}")
    print(f"rollout planner alone = optimum: {eq_lns}/{n} (tasks short of it, summed: {lost})")
    print(f"hindsight <= bound: {le_bound}/{n}; hindsight = bound (bound proven tight): "
          f"{tight}/{n}")


if __name__ == "__main__":
    main()
