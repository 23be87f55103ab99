"""Decision latency as a swarm would see it, against the emulator's wall clock.

    python -m bench.latency [--repeat 1] [--skip-table]

Part 1: on the default scenario (random_1, hoas-paln, seed 0) with the real CPU meter and
a fixed per-hop cost (``--hop-us 150``, so only the measured CPU differs between runs):
the critical-path epoch p50 next to the emulator's wall-clock epoch p50, in memory, over
Zenoh in one process and with four processes, then again while another process keeps
one core busy. The critical path should stay put (within +-25 %); the wall clock moves
with the runtime and the load.

Part 2: the table a user quotes for "how long does one decision take on real hardware":
critical-path p50 / p99 of the epoch (the last commit) and of one agent's decision, for
``--latency-ms`` 0, 5, 20 and ``--agent-cpu-scale`` 1, 4 (Zenoh in one process, the hop
cost the floor measured at the start of each run).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

SWARM = [sys.executable, "-m", "tools.commands.cli"]


def _run(args: list[str], out: Path) -> dict[str, Any]:
    subprocess.run([*SWARM, "run", "--quiet", *args, "--out", str(out)], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    doc: dict[str, Any] = json.loads((out / "result.json").read_text())
    return doc


def _spin(stop: Any) -> None:
    while not stop.is_set():
        sum(range(10_000))


def part1(tmp: Path) -> None:
    modes = {"memory": ["--transport", "memory"], "zenoh x1": ["--transport", "zenoh"],
             "zenoh x4": ["--transport", "zenoh", "--processes", "4"]}
    rows = []
    for load in ("idle", "one core busy"):
        stop = mp.Event()
        spinner = None
        if load != "idle":
            spinner = mp.Process(target=_spin, args=(stop,), daemon=True)
            spinner.start()
            time.sleep(0.5)
        try:
            for name, args in modes.items():
                d = _run([*args, "--hop-us", "150"], tmp / f"{name[:6]}-{load[:4]}")["decision"]
                rows.append((load, name, d["critical_s_p50"], d["epoch_wall_s_p50"],
                             d["cpu_s_total"]))
                print(f"  {load:<14} {name:<9} critical p50 {d['critical_s_p50'] * 1e3:7.1f} ms "
                      f"wall p50 {d['epoch_wall_s_p50'] * 1e3:7.1f} ms", flush=True)
        finally:
            stop.set()
            if spinner is not None:
                spinner.join(5)
    base = rows[0][2]
    print("\ncritical path vs wall clock, default scenario, --hop-us 150, real CPU meter")
    print(f"{'load':<14} {'runtime':<9} {'critical p50 ms':>15} {'vs first':>8} "
          f"{'wall p50 ms':>11} {'agents CPU s':>12}")
    for load, name, crit, wall, cpu in rows:
        print(f"{load:<14} {name:<9} {crit * 1e3:>15.1f} {crit / base - 1:>+8.0%} "
              f"{wall * 1e3:>11.1f} {cpu:>12.2f}")
    spread = max(r[2] for r in rows) / min(r[2] for r in rows) - 1
    print(f"critical-path p50 spread (max/min - 1): {spread:.0%} (target within +-25 % of each "
          f"other); wall p50 spread: {max(r[3] for r in rows) / min(r[3] for r in rows) - 1:.0%}")


def part2(tmp: Path) -> None:
    print("\nHoAs-PALN on the default scenario (Zenoh x1, hop = measured floor): "
          "critical path per decision")
    print(f"{'latency ms':>10} {'cpu scale':>9} {'epoch p50 ms':>12} {'epoch p99 ms':>12} "
          f"{'agent p50 ms':>12} {'agent p99 ms':>12} {'hop us':>7}")
    for lat in (0, 5, 20):
        for scale in (1, 4):
            r = _run(["--latency-ms", str(lat), "--agent-cpu-scale", str(scale)],
                     tmp / f"t-{lat}-{scale}")
            d = r["decision"]
            print(f"{lat:>10} {scale:>9} {d['critical_s_p50'] * 1e3:>12.1f} "
                  f"{d['critical_s_p99'] * 1e3:>12.1f} {d['agent_critical_s_p50'] * 1e3:>12.1f} "
                  f"{d['agent_critical_s_p99'] * 1e3:>12.1f} {r['params']['hop_s'] * 1e6:>7.0f}",
                  flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skip-table", action="store_true")
    ap.add_argument("--skip-load", action="store_true")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as d:
        if not a.skip_load:
            part1(Path(d))
        if not a.skip_table:
            part2(Path(d))


if __name__ == "__main__":
    main()
