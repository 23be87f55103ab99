"""Zenoh benchmarks: the messaging floor, decision latency at the default scale, and
epoch time at 100 / 1,000 / 10,000 agents at fixed density.

    python -m bench.zenoh_bench [--skip-scale] [--scale-transports zenoh,memory]

Numbers are wall time on whatever machine runs this; with other jobs on the
cores they are provisional. Targets (issue 3): default run over Zenoh with
4 processes < 10 s, epoch p50 < 50 ms, floor ratio <= 5, 1,000 agents over Zenoh
< 1 s per epoch, 10,000 in memory < 2 s per epoch.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import multiprocessing as mp
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.generate import generate
from scenarios.model import Scenario, save_scenario
from tools.runs.single import RunSpec, floor_stats, run_once
from transport.zenoh_transport import ZenohConfig, ZenohTransport, free_tcp_endpoint


# ---------------------------------------------------------------- the floor
def _echo(endpoint: str, n: int) -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        t = ZenohTransport(ZenohConfig(mode="client", connect=(endpoint,)), loop)
        done = asyncio.Event()
        seen = [0]

        def on(_k: str, data: bytes) -> None:
            t.publish("bench/pong", data)
            seen[0] += 1
            if seen[0] >= n:
                done.set()
        t.subscribe("bench/ping", on)
        t.publish("bench/hello", b"")
        await asyncio.wait_for(done.wait(), 120)
        t.close()
    asyncio.run(main())


def measure_floor(n: int = 2000, payload: int = 200) -> dict[str, float]:
    """One-way latency between two processes through the runtime's own path (client ->
    router in this process, asyncio hand-off at both ends): round trip / 2."""
    endpoint = free_tcp_endpoint()
    loop = asyncio.new_event_loop()
    t = ZenohTransport(ZenohConfig(mode="router", listen=(endpoint,)), loop)
    hello = asyncio.Event()
    pongs: asyncio.Queue[bytes] = asyncio.Queue()
    t.subscribe("bench/hello", lambda _k, _d: hello.set())
    t.subscribe("bench/pong", lambda _k, d: pongs.put_nowait(d))
    p = mp.get_context("spawn").Process(target=_echo, args=(endpoint, n), daemon=True)
    p.start()

    async def run() -> list[float]:
        await asyncio.wait_for(hello.wait(), 30)
        data = b"x" * payload
        out = []
        for _ in range(n):
            t0 = time.perf_counter()
            t.publish("bench/ping", data)
            await asyncio.wait_for(pongs.get(), 10)
            out.append((time.perf_counter() - t0) / 2)
        return out

    try:
        lat = loop.run_until_complete(run())
    finally:
        p.join(10)
        t.close()
        loop.close()
    return {"p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99))}


# ---------------------------------------------------------------- scenarios at scale
def tiled(n_agents: int, seed: int = 0) -> Scenario:
    """``n_agents / 100`` instances of random_1 side by side: the default density."""
    k = max(1, round(n_agents / 100))
    cols = math.ceil(math.sqrt(k))
    rows = math.ceil(k / cols)
    base = [generate("random_1", seed + i) for i in range(k)]
    w, h = base[0].width, base[0].height
    out: dict[str, list[Any]] = {"uavs": [], "workers": [], "vehicles": [], "tasks": [],
                                 "charges": []}
    next_agent = next_task = next_charge = 0
    for i, sc in enumerate(base):
        dx, dy = (i % cols) * w, (i // cols) * h
        for group in ("uavs", "workers", "vehicles"):
            for a in getattr(sc, group):
                out[group].append(a.model_copy(update={"id": next_agent, "x": a.x + dx,
                                                       "y": a.y + dy}))
                next_agent += 1
        for t in sc.tasks:
            out["tasks"].append(t.model_copy(update={"id": next_task, "x": t.x + dx,
                                                     "y": t.y + dy}))
            next_task += 1
        for c in sc.charges:
            out["charges"].append(c.model_copy(update={"id": next_charge, "x": c.x + dx,
                                                       "y": c.y + dy}))
            next_charge += 1
    return Scenario(name=f"tiled_{next_agent}", width=w * cols, height=h * rows,
                    meta={"tiles_of": "random_1", "tiles": k}, **out)


def _epoch_stats(res: dict[str, Any]) -> dict[str, float]:
    busy = [e for e in res["epochs"] if e["agents"] > 0]
    walls = [e["wall_s"] for e in busy]
    return {"epochs": len(busy), "agents_max": max((e["agents"] for e in busy), default=0),
            "epoch_p50_s": float(np.percentile(walls, 50)) if walls else 0.0,
            "epoch_max_s": max(walls, default=0.0),
            "epoch_mean_s": float(np.mean(walls)) if walls else 0.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--floor-samples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-scale", action="store_true")
    ap.add_argument("--scale", default="100:zenoh,1000:zenoh,1000:memory,10000:memory",
                    help="N:transport list for the scale runs")
    ap.add_argument("--scale-limit-time", type=float, default=90.0,
                    help="minutes simulated at scale (epochs with agents online count)")
    a = ap.parse_args()
    print(f"cpus {os.cpu_count()}, load {os.getloadavg()[0]:.2f}")

    fl = measure_floor(a.floor_samples)
    print(f"floor: one-way Zenoh latency between two processes p50 {fl['p50'] * 1e6:.0f} µs "
          f"p99 {fl['p99'] * 1e6:.0f} µs (client -> router, asyncio hand-off both ends)",
          flush=True)

    for label, kw in (("1 process", {}), ("4 processes", {"processes": 4})):
        t = time.perf_counter()
        res = run_once(RunSpec(seed=a.seed, transport="zenoh", **kw))  # type: ignore[arg-type]
        wall = time.perf_counter() - t
        d = res["decision"]
        fs = floor_stats(res["epochs"], fl["p50"], "two processes")
        print(f"default scale, zenoh, {label}: run {wall:.2f} s (in simulate "
              f"{res['wall_total_s']:.2f} s), epoch p50 {d['epoch_wall_s_p50'] * 1e3:.1f} ms "
              f"p99 {d['epoch_wall_s_p99'] * 1e3:.1f} ms, agent p50 "
              f"{d['agent_wall_s_p50'] * 1e3:.1f} ms, floor ratio {fs['floor_ratio']:.1f} "
              f"(total {fs['floor_ratio_total']:.1f}), phase timeouts {res['phase_timeouts']}, "
              f"digest {res['schedule_digest'][:12]}", flush=True)

    if a.skip_scale:
        return
    with tempfile.TemporaryDirectory() as tmp:
        for item in a.scale.split(","):
            n_s, transport = item.split(":")
            sc = tiled(int(n_s), a.seed)
            path = save_scenario(sc, Path(tmp) / f"{sc.name}.json")
            t = time.perf_counter()
            res = run_once(RunSpec(scenario=str(path), seed=a.seed, transport=transport,
                                   limit_time=a.scale_limit_time))
            s = _epoch_stats(res)
            print(f"scale {len(sc.agents):>6} agents ({sc.width:g} x {sc.height:g} km), "
                  f"{transport:<6}: {s['epochs']} epochs with agents online (max "
                  f"{s['agents_max']}), epoch p50 {s['epoch_p50_s'] * 1e3:.0f} ms mean "
                  f"{s['epoch_mean_s'] * 1e3:.0f} ms max {s['epoch_max_s'] * 1e3:.0f} ms, run "
                  f"{time.perf_counter() - t:.1f} s", flush=True)


if __name__ == "__main__":
    main()
