"""Benchmark: what the live view costs the world node of a run.

    .venv/bin/python -m bench.live_view [--repeat 50]

Per scenario: the CPU time of building and packing one epoch summary (what the world
publishes after each epoch for `swarm view --live`, :meth:`NetRuntime.epoch_finished`),
its size, and the reply to a late joiner after every epoch of a default run. CPU time
(``time.process_time``) does not depend on what else the machine runs.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from scenarios.convert import world_setup
from scenarios.resolve import resolve_scenario
from swarm.runtime.backplane import pack
from swarm.world.engine import World


def summary(world: World, epoch: int) -> dict[str, Any]:
    return {"epoch": epoch, "t_min": world.now,
            "agents": [[a, round(x, 4), round(y, 4), round(e, 3), bool(on), st]
                       for a, _k, x, y, e, on, st in world.snapshot()],
            "completed": [], "row": {"epoch": epoch}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=50)
    a = ap.parse_args()
    print("scenario        agents  summary CPU (ms)  bytes   late-join reply, 36 epochs (ms, KiB)")
    for name in ("random_1", "random_27", "bicycle", "taxi"):
        sc = resolve_scenario(name, 0)
        world = World(world_setup(sc), limit_time=180.0)
        world.advance(0.0)
        t = time.process_time()
        for k in range(a.repeat):
            one = pack(summary(world, k))
        per = (time.process_time() - t) / a.repeat
        eps = [summary(world, k) for k in range(36)]
        t = time.process_time()
        reply = pack({"meta": {}, "epochs": eps})
        late = time.process_time() - t
        print(f"{name:<15} {len(sc.agents):>6}  {per * 1e3:>16.3f}  {len(one):>6}  "
              f"{late * 1e3:>8.3f}, {len(reply) / 1024:.0f}")


if __name__ == "__main__":
    main()
