"""Bound >= exact optimum >= every method, counted over many small random instances.

For each seeded instance (:func:`swarm.analysis.exact.random_small_setup`, shapes cycling
over a few agents and tasks): the exact optimum by exhaustive replay in the real
world, the sound bound in its four forms (without the decision grid; with it but without
the paths in time; the default with both; route arcs with both), and every
registered method's completion (memory runtime). Prints how often each
inequality holds (it must be always), how often the bound is tight, and each
method's mean ratio to the optimum.

    python -m bench.bounds_check --instances 200
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

from bench.small_instances import instance_options
from swarm.algorithms import registered
from swarm.analysis.bounds import upper_bound
from swarm.analysis.exact import SearchTooLarge, exact_optimum, random_small_setup, replay
from tools.bounds.cache import method_tasks

SHAPES = (
    dict(uavs=1, workers=1, vehicles=0, tasks=2),
    dict(uavs=1, workers=1, vehicles=1, tasks=2),
    dict(uavs=2, workers=1, vehicles=0, tasks=2),
    dict(uavs=1, workers=2, vehicles=0, tasks=2),
    dict(uavs=1, workers=1, vehicles=0, tasks=3),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    instance_options(ap, 200)
    ap.add_argument("--max-states", type=int, default=100_000)
    a = ap.parse_args()
    names = sorted(registered())
    n = too_large = 0
    ok_bound = ok_routes = ok_replay = tight = tight_routes = ok_plain = tight_plain = 0
    ok_grid = tight_grid = 0
    ok_method: dict[str, int] = defaultdict(int)
    ratio: dict[str, list[float]] = defaultdict(list)
    sum_opt = sum_b = sum_br = sum_bp = sum_bg = 0.0
    t0 = time.perf_counter()
    for seed in range(a.first_seed, a.first_seed + a.instances):
        shape = SHAPES[seed % len(SHAPES)]
        s = random_small_setup(seed, limit_time=a.limit_time, **shape)
        try:
            ex = exact_optimum(s, limit_time=a.limit_time, interval=a.interval,
                               max_states=a.max_states)
        except SearchTooLarge:
            too_large += 1
            continue
        n += 1
        w = replay(s, ex.schedule, limit_time=a.limit_time, interval=a.interval)
        ok_replay += w.counters.tasks_done == ex.tasks
        bp = upper_bound(s, limit_time=a.limit_time, interval=a.interval,
                         epochs=False).upper_bound_tasks
        b = upper_bound(s, limit_time=a.limit_time, interval=a.interval).upper_bound_tasks
        bg = upper_bound(s, limit_time=a.limit_time, interval=a.interval,
                         paths=False).upper_bound_tasks
        ok_grid += bg >= ex.tasks
        tight_grid += bg == ex.tasks
        sum_bg += bg
        br = upper_bound(s, limit_time=a.limit_time, interval=a.interval,
                         routes=True).upper_bound_tasks
        ok_plain += bp >= ex.tasks
        tight_plain += bp == ex.tasks
        sum_bp += bp
        ok_bound += b >= ex.tasks
        ok_routes += br >= ex.tasks
        tight += b == ex.tasks
        tight_routes += br == ex.tasks
        sum_opt += ex.tasks
        sum_b += b
        sum_br += br
        for name in names:
            done = method_tasks(s, name, a.limit_time, a.interval)
            ok_method[name] += done <= ex.tasks
            if ex.tasks:
                ratio[name].append(done / ex.tasks)
    wall = time.perf_counter() - t0
    print(f"instances: {n} solved exactly, {too_large} skipped (more than {a.max_states} "
          f"states); LimitTime {a.limit_time:g}, Interval {a.interval:g}; {wall:.0f} s")
    print(f"optimum replayed in a fresh world to the same count: {ok_replay}/{n}")
    print(f"bound without the decision grid >= optimum: {ok_plain}/{n}; tight: {tight_plain}/{n}")
    print(f"bound (per-task trips and the decision grid, no paths) >= optimum: {ok_grid}/{n}; "
          f"tight: {tight_grid}/{n}")
    print(f"bound (default: the decision grid and the paths in time) >= optimum: {ok_bound}/{n}; "
          f"tight: {tight}/{n}")
    print(f"bound (route arcs, the decision grid and the paths) >= optimum: {ok_routes}/{n}; "
          f"tight: {tight_routes}/{n}")
    print(f"tasks summed: optimum {sum_opt:.0f}, bound without the grid {sum_bp:.0f}, "
          f"grid without paths {sum_bg:.0f}, bound {sum_b:.0f}, route bound {sum_br:.0f}")
    print("| method | completion <= optimum | mean ratio to optimum (instances with optimum > 0) |")
    print("|---|---|---|")
    for name in names:
        r = ratio[name]
        print(f"| {name} | {ok_method[name]}/{n} | "
              f"{sum(r) / len(r):.3f} ({len(r)}) |" if r else f"| {name} | {ok_method[name]}/{n} | - |")


if __name__ == "__main__":
    main()
