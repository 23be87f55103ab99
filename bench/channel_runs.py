"""What a radio profile costs a run: the default run with ``--radio wifi`` against
``--radio ideal``, in memory and over Zenoh with four agent-host processes; and the
epoch at minute 60 of a swarm of 10,000 agents (``random_1 --scale 100``, a third of them
online) under ``wifi`` against ``ideal``, in memory.

    python -m bench.channel_runs [--repeat 3] [--skip-default] [--skip-scale] [--scale 100]
                                 [--profile wifi] [--minutes 60,90]

``--repeat`` runs each case that many times, the radios alternating; the figures are the
medians.

Every figure says what it measures:
* ``wall s``: the whole ``swarm run`` process, start to exit (emulator wall clock; it
  depends on the machine's load, printed beside it; the two radios' runs alternate, so a
  change of load falls on both);
* ``cpu s``: user + system CPU of that process and every process it spawned;
* ``epoch p50``: the emulator's wall time per decision epoch (``result.json``);
* ``critical p50``: the decision latency a real swarm would see (the causal critical
  path, ``decision.critical_s_p50``): airtime, contention and jitter under a profile;
* per epoch at scale: the epoch's wall time and this process's CPU time for it
  (``emulator_cpu_s``: in memory the whole negotiation runs in this process).
Targets (2 cores): the default run under wifi in memory at most 1.5x ideal's wall;
10,000 agents under wifi at most 2x ideal per epoch.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
from pathlib import Path
from typing import Any

from bench.runtimes import Checkout, _load, run_cli
from scenarios.generate import generate
from scenarios.model import save_scenario

#: this checkout's CLI (``python -m tools.commands.cli``)
HERE = Checkout("this", Path(__file__).resolve().parent.parent)

MODES = {"memory": ["--transport", "memory"],
         "zenoh x4": ["--transport", "zenoh", "--processes", "4"]}


def _row(runs: list[dict[str, Any]]) -> dict[str, Any]:
    res = runs[-1]["result"]
    dec = res["decision"]
    return {"wall": statistics.median(r["wall_s"] for r in runs),
            "cpu": statistics.median(r["cpu_s"] for r in runs),
            "p50": dec["epoch_wall_s_p50"] * 1e3, "crit": dec["critical_s_p50"] * 1e3,
            "sent": res["frames"]["frames_sent"], "tasks": res["tasks_completed"],
            "timeouts": sum(r["result"]["phase_timeouts"] for r in runs),
            "digest": ",".join(sorted({r["result"]["schedule_digest"][:12] for r in runs}))}


def default_run(repeat: int, profile: str, tmp: Path) -> None:
    rows: dict[tuple[str, str], dict[str, Any]] = {}
    for mode, args in MODES.items():
        runs: dict[str, list[dict[str, Any]]] = {"ideal": [], profile: []}
        loads = []
        for k in range(repeat):  # alternating: the load falls on both radios alike
            for radio in runs:
                runs[radio].append(run_cli(HERE, [*args, "--radio", radio],
                                           tmp / f"{mode[:3]}-{radio}-{k}"))
                loads.append(_load())
                print(f"  {mode} --radio {radio}: {runs[radio][-1]['wall_s']:.2f} s "
                      f"(load {loads[-1]})", flush=True)
        for radio, rs in runs.items():
            rows[(mode, radio)] = _row(rs) | {"load": f"{min(loads)}-{max(loads)}"}
    print(f"\ndefault scenario (random_1, hoas-paln, seed 0), median of {repeat} whole "
          f"processes; x ideal: against the ideal radio in the same runtime")
    print(f"{'runtime':<9} {'radio':<9} {'wall s':>7} {'x ideal':>7} {'cpu s':>7} "
          f"{'x ideal':>7} {'epoch p50 ms':>12} {'critical p50 ms':>15} {'frames_sent':>11} "
          f"{'tasks':>5} {'timeouts':>8} {'load':>9}  digest")
    for (mode, radio), r in rows.items():
        base = rows[(mode, "ideal")]
        print(f"{mode:<9} {radio:<9} {r['wall']:>7.2f} {r['wall'] / base['wall']:>7.2f} "
              f"{r['cpu']:>7.2f} {r['cpu'] / base['cpu']:>7.2f} {r['p50']:>12.1f} "
              f"{r['crit']:>15.2f} {r['sent']:>11} {r['tasks']:>5} {r['timeouts']:>8} "
              f"{r['load']:>9}  {r['digest']}")
    mem, base = rows[("memory", profile)], rows[("memory", "ideal")]
    ok = mem["wall"] <= 1.5 * base["wall"]
    print(f"target: {profile} in memory <= 1.5x ideal's wall: {mem['wall'] / base['wall']:.2f}x "
          f"({'met' if ok else 'missed'}); one digest in memory and over Zenoh x4: "
          f"{'yes' if rows[('zenoh x4', profile)]['digest'] == mem['digest'] else 'NO'}")


def at_scale(scale: float, profile: str, minutes: list[float], tmp: Path, repeat: int) -> None:
    agents = int(100 * scale)
    path = tmp / f"random_1-x{scale:g}.json"
    save_scenario(generate("random_1", 0, scale=scale), path)
    step = min(minutes) if len(minutes) == 1 else minutes[1] - minutes[0]
    limit = max(minutes) + 1
    print(f"\n{agents:,} agents (random_1 --scale {scale:g}, hoas-paln, seed 0), memory, the "
          f"epochs at minutes {', '.join(f'{m:g}' for m in minutes)} (--interval {step:g} "
          f"--limit-time {limit:g}); {repeat} run(s) of each radio, alternating")
    print(f"{'radio':<9} {'run':>3} {'epoch':>5} {'online':>6} {'phases':>6} {'wall s':>8} "
          f"{'cpu s':>8} {'critical ms':>11} {'load':>5}  digest")
    # per radio, per run: the mean over the epochs asked of (wall, cpu)
    per: dict[str, list[tuple[float, float]]] = {"ideal": [], profile: []}
    for k in range(repeat):  # alternating: a change of the machine's speed falls on both
        for radio in per:
            r = run_cli(HERE, [str(path), "--transport", "memory", "--radio", radio,
                               "--interval", f"{step:g}", "--limit-time", f"{limit:g}"],
                        tmp / f"scale-{radio}-{k}")
            eps = [e for e in r["result"]["epochs"] if e["t_min"] in minutes and e["agents"]]
            per[radio].append((statistics.mean(e["wall_s"] for e in eps),
                               statistics.mean(e["emulator_cpu_s"] for e in eps)))
            for e in eps:
                print(f"{radio:<9} {k:>3} {e['epoch']:>5} {e['agents']:>6} {e['phases']:>6} "
                      f"{e['wall_s']:>8.2f} {e['emulator_cpu_s']:>8.2f} "
                      f"{e['critical_s'] * 1e3:>11.2f} {_load():>5}  "
                      f"{r['result']['schedule_digest'][:12]}", flush=True)
    w = {k: statistics.median(x for x, _ in v) for k, v in per.items()}
    c = {k: statistics.median(y for _, y in v) for k, v in per.items()}
    pairs = [a[0] / b[0] for a, b in zip(per[profile], per["ideal"], strict=True)]
    print(f"per epoch, medians of {repeat}: ideal {w['ideal']:.2f} s, {profile} "
          f"{w[profile]:.2f} s; {profile} against ideal: wall {w[profile] / w['ideal']:.2f}x "
          f"(run by run {min(pairs):.2f}-{max(pairs):.2f}x), cpu {c[profile] / c['ideal']:.2f}x "
          f"(target <= 2x: {'met' if w[profile] <= 2 * w['ideal'] else 'missed'})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", default="wifi")
    ap.add_argument("--skip-default", action="store_true")
    ap.add_argument("--skip-scale", action="store_true")
    ap.add_argument("--scale", type=float, default=100.0,
                    help="random_1 --scale K for the swarm-size case (K x 100 agents)")
    ap.add_argument("--minutes", default="60",
                    help="the epochs of the swarm-size case, evenly spaced minutes (60,90: "
                         "the two of bench.runtimes' 'minutes 60-90'; default 60)")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not a.skip_default:
            default_run(a.repeat, a.profile, tmp)
        if not a.skip_scale:
            at_scale(a.scale, a.profile, [float(m) for m in a.minutes.split(",")], tmp,
                     a.repeat)
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
