"""The runtimes side by side: the whole default run in memory, over Zenoh in one process
and over Zenoh with four agent-host processes; epoch cost as the swarm grows at fixed
density; and resident memory over a long run.

    python -m bench.runtimes [--repeat 3] [--skip-scale] [--skip-soak]

Every figure says what it measures:
* ``wall s``: the whole ``swarm run`` process, start to exit (emulator wall clock);
* ``cpu s``: user + system CPU of that process and every process it spawned;
* ``epoch p50/p99``: the emulator's wall time per decision epoch, from ``result.json``.
Targets: Zenoh x4 whole run <= 3x memory and < 10 s on a 2-core machine; Zenoh x1
<= 2x memory; 10,000 agents in memory < 2 s per epoch; 1,000 agents over Zenoh x4 < 1 s
per epoch; the epoch cost per agent should not grow with the swarm at fixed density.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from scenarios.generate import generate
from scenarios.model import save_scenario

SWARM = [sys.executable, "-m", "tools.cli"]


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_cli(args: list[str], out: Path) -> dict[str, Any]:
    """One ``swarm run`` as a whole process: wall, CPU (with its children), result."""
    cpu0, t0 = _cpu_children(), time.perf_counter()
    subprocess.run([*SWARM, "run", *args, "--out", str(out)], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - cpu0
    res = json.loads((out / "result.json").read_text())
    return {"wall_s": wall, "cpu_s": cpu, "result": res}


def side_by_side(repeat: int, tmp: Path) -> None:
    modes = {"memory": ["--transport", "memory"], "zenoh x1": ["--transport", "zenoh"],
             "zenoh x4": ["--transport", "zenoh", "--processes", "4"]}
    rows: dict[str, dict[str, float]] = {}
    digests: dict[str, set[str]] = {}
    for name, args in modes.items():
        runs = [run_cli(args, tmp / f"{name.replace(' ', '')}-{k}") for k in range(repeat)]
        walls = [r["wall_s"] for r in runs]
        cpus = [r["cpu_s"] for r in runs]
        dec = runs[-1]["result"]["decision"]
        rows[name] = {"wall": statistics.median(walls), "cpu": statistics.median(cpus),
                      "p50": dec["epoch_wall_s_p50"] * 1e3, "p99": dec["epoch_wall_s_p99"] * 1e3,
                      "run": runs[-1]["result"]["wall_total_s"]}
        digests[name] = {r["result"]["schedule_digest"][:12] for r in runs}
        print(f"  {name}: walls {', '.join(f'{w:.2f}' for w in walls)} s", flush=True)
    base = rows["memory"]
    print(f"\ndefault scenario (random_1, hoas-paln, seed 0), median of {repeat} whole processes")
    print(f"{'runtime':<10} {'wall s':>7} {'x mem':>6} {'cpu s':>7} {'x mem':>6} "
          f"{'epochs s':>8} {'epoch p50 ms':>12} {'epoch p99 ms':>12}  digest")
    for name, r in rows.items():
        print(f"{name:<10} {r['wall']:>7.2f} {r['wall'] / base['wall']:>6.2f} {r['cpu']:>7.2f} "
              f"{r['cpu'] / base['cpu']:>6.2f} {r['run']:>8.2f} {r['p50']:>12.1f} "
              f"{r['p99']:>12.1f}  {','.join(sorted(digests[name]))}")
    x4, x1 = rows["zenoh x4"], rows["zenoh x1"]
    print(f"targets: zenoh x4 <= 3x memory: {x4['wall'] / base['wall']:.2f}x "
          f"({'met' if x4['wall'] <= 3 * base['wall'] else 'missed'}), < 10 s: {x4['wall']:.2f} s "
          f"({'met' if x4['wall'] < 10 else 'missed'}); zenoh x1 <= 2x memory: "
          f"{x1['wall'] / base['wall']:.2f}x ({'met' if x1['wall'] <= 2 * base['wall'] else 'missed'})")


def scale(tmp: Path) -> None:
    # online windows are U[0, 180] + 60 min: from minute 60 on a third of the swarm is up
    print("\nepoch cost at fixed density (random_1 --scale K, hoas-paln, seed 0; epochs at "
          "minutes 60 and 90, when a third of the agents is online)")
    print(f"{'agents':>7} {'runtime':<9} {'epoch p50 s':>11} {'online/epoch':>12} "
          f"{'ms per agent':>12}")
    cases = [(1, "memory"), (10, "memory"), (100, "memory"), (1, "zenoh x4"), (10, "zenoh x4")]
    for k, mode in cases:
        path = tmp / f"random_1-x{k}.json"
        if not path.exists():
            save_scenario(generate("random_1", 0, scale=k), path)
        args = ["--transport", "memory"] if mode == "memory" else [
            "--transport", "zenoh", "--processes", "4"]
        r = run_cli([str(path), "--interval", "30", "--limit-time", "91", *args],
                    tmp / f"scale-{k}-{mode[:3]}")
        eps = [e for e in r["result"]["epochs"] if e["t_min"] >= 60 and e["agents"]]
        p50 = statistics.median(e["wall_s"] for e in eps)
        online = statistics.mean(e["agents"] for e in eps)
        print(f"{100 * k:>7} {mode:<9} {p50:>11.3f} {online:>12.0f} {1e3 * p50 / online:>12.2f}",
              flush=True)


def soak(epochs: int) -> None:
    """Resident memory of one process over a long run (memory and Zenoh x1)."""
    print(f"\nsoak: {epochs} epochs of random_1 (interval {180 / epochs:g} min)")
    code = (
        "import resource, sys\n"
        "from tools.runner import RunSpec, run_once\n"
        "def rss():\n"
        "    return int(open('/proc/self/status').read().split('VmRSS:')[1].split()[0]) / 1024\n"
        "marks = []\n"
        "def prog(e, n, _x):\n"
        "    if e in (10, n - 1): marks.append(rss())\n"
        f"r = run_once(RunSpec(transport=sys.argv[1], interval=180 / {epochs}, "
        "limit_time=180), progress=prog)\n"
        "print(f'{marks[0]:.1f} {marks[1]:.1f} {len(r[\"epochs\"])}')\n")
    for transport in ("memory", "zenoh"):
        out = subprocess.run([sys.executable, "-c", code, transport], check=True,
                             capture_output=True, text=True).stdout.split()
        print(f"  {transport:<7} RSS at epoch 10: {out[0]} MB, at epoch {int(out[2]) - 1}: "
              f"{out[1]} MB", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-scale", action="store_true")
    ap.add_argument("--skip-soak", action="store_true")
    ap.add_argument("--soak-epochs", type=int, default=1000)
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        side_by_side(a.repeat, tmp)
        if not a.skip_scale:
            scale(tmp)
        if not a.skip_soak:
            soak(a.soak_epochs)
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
