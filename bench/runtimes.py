"""The runtimes side by side: the whole default run in memory, over Zenoh in one process
and over Zenoh with four agent-host processes, with and without standing frames; epoch
cost as the swarm grows at fixed density; and resident memory over a long run.

    python -m bench.runtimes [--repeat 3] [--skip-scale] [--skip-soak]

Every figure says what it measures:
* ``wall s``: the whole ``swarm run`` process, start to exit (emulator wall clock; it
  depends on the machine's load, printed beside it);
* ``cpu s``: user + system CPU of that process and every process it spawned (does not
  depend on the load);
* ``epoch p50/p99``: the emulator's wall time per decision epoch, from ``result.json``;
* ``frames_sent``: what the radio transmits under the protocol (the swarm's message
  cost); ``frames_wire``: what crossed the emulator's transport (a standing frame
  once); ``agent_calls``: the algorithm calls;
* per agent-epoch: the epoch's wall time (or CPU time: ``emulator_cpu_s``, this
  process's CPU for the epoch, all of it in memory) over the agents that decided.
Targets (2 cores): Zenoh x4 whole run <= 2.5x memory and < 8 s; Zenoh x1 <= 1.5x
memory; 10,000 agents in memory < 2 s per epoch at minutes 60-90; 1,000 agents over
Zenoh x4 < 0.5 s per epoch; the cost per agent-epoch at 10,000 agents within 1.5x of that
at 100; HoAs-PALN's agent_calls and frames_wire at least 2x below those without standing
frames, frames_sent unchanged.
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

SWARM = [sys.executable, "-m", "tools.commands.cli"]


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_cli(args: list[str], out: Path) -> dict[str, Any]:
    """One ``swarm run`` as a whole process: wall, CPU (with its children), result."""
    cpu0, t0 = _cpu_children(), time.perf_counter()
    subprocess.run([*SWARM, "run", *args, "--out", str(out), "--quiet"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - cpu0
    res = json.loads((out / "result.json").read_text())
    return {"wall_s": wall, "cpu_s": cpu, "result": res}


def _load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


def side_by_side(repeat: int, tmp: Path) -> None:
    modes = {"memory": ["--transport", "memory"], "zenoh x1": ["--transport", "zenoh"],
             "zenoh x4": ["--transport", "zenoh", "--processes", "4"]}
    rows: dict[tuple[str, str], dict[str, Any]] = {}
    for standing in ("on", "off"):
        for name, args in modes.items():
            runs = [run_cli([*args, "--standing", standing],
                            tmp / f"{name.replace(' ', '')}-{standing}-{k}")
                    for k in range(repeat)]
            res = runs[-1]["result"]
            dec, fr = res["decision"], res["frames"]
            rows[(name, standing)] = {
                "wall": statistics.median(r["wall_s"] for r in runs),
                "cpu": statistics.median(r["cpu_s"] for r in runs),
                "p50": dec["epoch_wall_s_p50"] * 1e3, "p99": dec["epoch_wall_s_p99"] * 1e3,
                "sent": fr["frames_sent"], "wire": fr["frames_wire"],
                "calls": dec["agent_calls_total"], "load": _load(),
                "digest": ",".join(sorted({r["result"]["schedule_digest"][:12] for r in runs}))}
            walls = ", ".join(f"{r['wall_s']:.2f}" for r in runs)
            print(f"  {name} standing {standing}: walls {walls} s (load {_load()})", flush=True)
    print(f"\ndefault scenario (random_1, hoas-paln, seed 0), median of {repeat} whole "
          f"processes; ratios against memory with the same standing setting")
    print(f"{'runtime':<10} {'standing':>8} {'wall s':>7} {'x mem':>6} {'cpu s':>7} {'x mem':>6} "
          f"{'p50 ms':>7} {'p99 ms':>7} {'frames_sent':>11} {'frames_wire':>11} "
          f"{'agent_calls':>11} {'load':>5}  digest")
    for (name, standing), r in rows.items():
        base = rows[("memory", standing)]
        print(f"{name:<10} {standing:>8} {r['wall']:>7.2f} {r['wall'] / base['wall']:>6.2f} "
              f"{r['cpu']:>7.2f} {r['cpu'] / base['cpu']:>6.2f} {r['p50']:>7.1f} "
              f"{r['p99']:>7.1f} {r['sent']:>11} {r['wire']:>11} {r['calls']:>11} "
              f"{r['load']:>5}  {r['digest']}")
    on, off = rows[("memory", "on")], rows[("memory", "off")]
    x4, x1 = rows[("zenoh x4", "on")], rows[("zenoh x1", "on")]

    def met(ok: bool) -> str:
        return "met" if ok else "missed"

    print(f"targets: zenoh x4 <= 2.5x memory: wall {x4['wall'] / on['wall']:.2f}x, cpu "
          f"{x4['cpu'] / on['cpu']:.2f}x ({met(x4['wall'] <= 2.5 * on['wall'])} on wall); "
          f"< 8 s: {x4['wall']:.2f} s ({met(x4['wall'] < 8)}); zenoh x1 <= 1.5x memory: wall "
          f"{x1['wall'] / on['wall']:.2f}x, cpu {x1['cpu'] / on['cpu']:.2f}x "
          f"({met(x1['wall'] <= 1.5 * on['wall'])} on wall)")
    print(f"standing frames (memory): agent_calls {off['calls']} -> {on['calls']} "
          f"({off['calls'] / on['calls']:.2f}x), frames_wire {off['wire']} -> {on['wire']} "
          f"({off['wire'] / on['wire']:.2f}x), frames_sent {off['sent']} -> {on['sent']} "
          f"({'unchanged' if off['sent'] == on['sent'] else 'CHANGED'}) "
          f"({met(off['calls'] >= 2 * on['calls'] and off['wire'] >= 2 * on['wire'])})")


#: (label, extra CLI arguments, which epochs count)
SETTINGS = (("LimitTime 60", ["--limit-time", "60"], lambda t: True),
            ("minutes 60-90", ["--interval", "30", "--limit-time", "91"], lambda t: t >= 60))


def scale(tmp: Path, memory_scales: list[float], zenoh_scales: list[float]) -> None:
    # online windows are U[0, 180] + 60 min: from minute 60 on a third of the swarm is up
    print("\nepoch cost at fixed density (random_1 --scale K, hoas-paln, seed 0): epoch p50 "
          "(wall) and the cost per agent-epoch, wall and CPU")
    print(f"{'agents':>7} {'runtime':<9} {'setting':<14} {'epoch p50 s':>11} {'online':>7} "
          f"{'wall ms/agent':>13} {'cpu ms/agent':>12} {'load':>5}")
    cases = [(k, "memory") for k in memory_scales] + [(k, "zenoh x4") for k in zenoh_scales]
    per_agent: dict[tuple[str, str, float], float] = {}
    for k, mode in cases:
        path = tmp / f"random_1-x{k:g}.json"
        if not path.exists():
            save_scenario(generate("random_1", 0, scale=k), path)
        args = ["--transport", "memory"] if mode == "memory" else [
            "--transport", "zenoh", "--processes", "4"]
        for label, extra, keep in SETTINGS:
            r = run_cli([str(path), *extra, *args], tmp / f"scale-{k:g}-{mode[:3]}-{label[:2]}")
            eps = [e for e in r["result"]["epochs"] if keep(e["t_min"]) and e["agents"]]
            p50 = statistics.median(e["wall_s"] for e in eps)
            online = statistics.mean(e["agents"] for e in eps)
            wall_pa = statistics.median(1e3 * e["wall_s"] / e["agents"] for e in eps)
            if mode == "memory":  # the whole negotiation runs in this process
                cpu_pa = statistics.median(1e3 * e["emulator_cpu_s"] / e["agents"] for e in eps)
            else:  # every process of the run, over every agent-epoch of it
                cpu_pa = 1e3 * r["cpu_s"] / sum(e["agents"] for e in r["result"]["epochs"])
            per_agent[(mode, label, k)] = cpu_pa
            print(f"{int(100 * k):>7} {mode:<9} {label:<14} {p50:>11.3f} {online:>7.0f} "
                  f"{wall_pa:>13.2f} {cpu_pa:>12.2f} {_load():>5}", flush=True)
    lo, hi = min(memory_scales, default=0), max(memory_scales, default=0)
    for label, _, _ in SETTINGS:
        a, b = per_agent.get(("memory", label, lo)), per_agent.get(("memory", label, hi))
        if a and b and hi > lo:
            print(f"memory {label}: CPU per agent-epoch at {int(100 * hi)} agents is "
                  f"{b / a:.2f}x that at {int(100 * lo)} (target <= 1.5x)")


def soak(epochs: int) -> None:
    """Resident memory of one process over a long run (memory and Zenoh x1)."""
    print(f"\nsoak: {epochs} epochs of random_1 (interval {180 / epochs:g} min)")
    code = (
        "import resource, sys\n"
        "from tools.runs.single import RunSpec, run_once\n"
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
    ap.add_argument("--skip-default", action="store_true")
    ap.add_argument("--scales", default="1,10,100",
                    help="memory --scale K values (K x 100 agents)")
    ap.add_argument("--zenoh-scales", default="1,10", help="zenoh x4 --scale K values")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")

    def ks(text: str) -> list[float]:
        return [float(x) for x in text.split(",") if x.strip()]

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not a.skip_default:
            side_by_side(a.repeat, tmp)
        if not a.skip_scale:
            scale(tmp, ks(a.scales), ks(a.zenoh_scales))
        if not a.skip_soak:
            soak(a.soak_epochs)
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
