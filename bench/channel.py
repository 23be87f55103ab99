"""The channel on its own: speed against ns-3, and the broadcast jitter's default.

    python -m bench.channel                 # both parts
    python -m bench.channel --part speed    # swarm channel run, 40 nodes x 1,000 bursts, vs ns-3
    python -m bench.channel --part jitter   # delivered fraction and completion vs jitter

speed: one scene (40 nodes on a 10 m ring, ns3-80211a, 27 B frames, 1,000 bursts 20 ms
apart, each node's frame at the burst time plus a keyed U[0, 2 ms)) run by `swarm channel
run --json` as a whole command (process start, imports and the compiled loop loaded from
numba's cache included; one run first to fill that cache) and by the ns-3 program of
bench/channel_ns3 on the same frames. Wall time of each command, median of --repeat.
Target (issue 26): ours under 2 s.

jitter: a synchronized round of N agents placed uniformly in a Radius-sized square (8 km),
each with one 27 B frame ready at the phase start plus U[0, J): the share of receptions
delivered between agents within 0.7 Radius and the median time to the round's last
delivery, over 40 keyed placements, per shipped profile and J. The default
broadcast_jitter_s of a profile is the smallest J of the sweep at which N = 20 agents get
90 % of what they get with the largest J (docs/channel.md, "The broadcast jitter").
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from swarm.radio.channel import budget
from swarm.radio.channel.medium import Medium, Receivers, Transmissions
from swarm.radio.channel.profiles import load_profile
from swarm.rng import uniform_array

ROOT = Path(__file__).resolve().parent.parent


def speed_scene(n: int = 40, bursts: int = 1000) -> dict[str, object]:
    nodes = [{"id": i, "x_m": round(10 * math.cos(2 * math.pi * i / n), 6),
              "y_m": round(10 * math.sin(2 * math.pi * i / n), 6)} for i in range(n)]
    traffic = []
    for i in range(n):
        j = uniform_array(0, "bench-jitter", i, np.arange(bursts)) * 2e-3
        traffic.append({"node": i, "bytes": 27,
                        "at_s": [round(1.0 + 0.02 * k + float(j[k]), 9) for k in range(bursts)]})
    return {"radio": "ns3-80211a", "nodes": nodes, "traffic": traffic,
            "duration_s": 1.0 + 0.02 * bursts + 1.0, "seed": 0}


def _time(cmd: list[str], repeat: int) -> tuple[float, str]:
    walls, out = [], ""
    for _ in range(repeat):
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=True)
        walls.append(time.perf_counter() - t0)
        out = p.stdout
    return statistics.median(walls), out


def part_speed(repeat: int) -> None:
    from bench.channel_ns3.compare import _ns3_input, build, figures, summarize

    scene = speed_scene()
    swarm = str(Path(sys.executable).with_name("swarm"))
    with tempfile.TemporaryDirectory() as d:
        sp = Path(d) / "scene.json"
        sp.write_text(json.dumps(scene))
        _time([swarm, "channel", "run", str(sp), "--json"], 1)  # numba's cache
        ours_s, out = _time([swarm, "channel", "run", str(sp), "--json"], repeat)
        ours = json.loads(out)
        try:
            exe = build()
        except (OSError, subprocess.CalledProcessError) as err:
            print(f"ns-3: not available ({err})")
            exe = None
        if exe is not None:
            tp = Path(d) / "scene.txt"
            tp.write_text(_ns3_input(scene))
            ns3_s, text = _time([str(exe), f"--scene={tp}"], repeat)
    print(f"40 nodes x 1,000 bursts (40,000 frames), wall of the whole command, median of "
          f"{repeat}:")
    print(f"  swarm channel run  {ours_s:7.2f} s   {figures(ours)}")
    if exe is not None:
        from swarm.radio.channel.scene import parse_scene, scene_frames

        sc = parse_scene(scene)
        node, _nb, ready, burst = scene_frames(sc)
        rx = [(int(p[1]), int(p[2]), float(p[3])) for p in
              (line.split() for line in text.splitlines()) if p and p[0] == "rx"]
        ns3 = summarize(sc, node, ready, burst, rx, ns3_s)
        print(f"  ns-3 3.37          {ns3_s:7.2f} s   {figures(ns3)}")


def _round(med: Medium, n: int, jitter: float, reps: int, radius_m: float) -> tuple[float, float]:
    frac, comp = [], []
    for rep in range(reps):
        u = uniform_array(7, "bench-place", np.arange(n), rep)
        v = uniform_array(8, "bench-place", np.arange(n), rep)
        x, y = u * radius_m, v * radius_m
        ids = np.arange(n)
        ready = uniform_array(9, "bench-ready", ids, rep) * jitter
        o = med.run(0, rep, Transmissions(ids, x, y, np.full(n, 27), ready), Receivers(ids, x, y))
        d = np.hypot(x[o.tx] - x[o.receiver], y[o.tx] - y[o.receiver])
        near = d <= 0.7 * radius_m
        frac.append(float(o.delivered[near].mean()) if near.any() else 0.0)
        comp.append(float(np.nanmax(np.where(o.delivered, o.end_s, np.nan)))
                    if o.delivered.any() else math.nan)
    c = [x for x in comp if not math.isnan(x)]
    return float(np.mean(frac)), (float(np.median(c)) if c else math.nan)


SWEEPS = {"wifi": [0.5e-3, 1e-3, 2e-3, 4e-3, 8e-3, 16e-3],
          "wifi-10mhz": [1e-3, 2e-3, 4e-3, 8e-3, 16e-3, 32e-3],
          "lora-sf7": [0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0],
          "lora-sf12": [4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0]}


def part_jitter(reps: int) -> None:
    for name, sweep in SWEEPS.items():
        prof = budget.scaled_to_radius(load_profile(name), 8.0)
        med = Medium(prof, 0)
        print(f"{name} (shipped broadcast_jitter_s {load_profile(name).broadcast_jitter_s:g}):")
        print(f"  {'J s':>8} " + " ".join(f"{'N=' + str(n) + ' deliv':>11} {'compl ms':>10}"
                                         for n in (10, 20)))
        rows = {}
        for j in sweep:
            rows[j] = [_round(med, n, j, reps, 8000.0) for n in (10, 20)]
            print(f"  {j:8g} " + " ".join(f"{f:11.3f} {c * 1e3:10.1f}" for f, c in rows[j]))
        top = rows[sweep[-1]][1][0]
        pick = next(j for j in sweep if rows[j][1][0] >= 0.9 * top)
        print(f"  90 % of the largest J's delivery at N = 20 first at J = {pick:g} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=("speed", "jitter", "all"), default="all")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--reps", type=int, default=40, help="placements per jitter setting")
    a = ap.parse_args(argv)
    if a.part in ("speed", "all"):
        part_speed(a.repeat)
    if a.part in ("jitter", "all"):
        part_jitter(a.reps)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
