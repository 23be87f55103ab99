"""The channel on its own: speed against ns-3, and the broadcast jitter's default.

    python -m bench.channel                 # both parts
    python -m bench.channel --part speed    # swarm channel run, 40 nodes x 1,000 bursts, vs ns-3
    python -m bench.channel --part jitter   # delivered fraction and completion vs jitter
    python -m bench.channel --part scale    # the radio's cost per phase, 100 to 10,000 agents
    python -m bench.channel --part exact    # the shipped locality rules against the exact medium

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

scale: every agent of `swarm scenario generate random_1 --scale K` (K = 1, 10, 100: 100,
1,000 and 10,000 agents at the scenario's density, Radius 8 km) on the air at its place,
and every one of them sending one 27 B frame per phase (as HoAs-PALN's agents do: each
agent on the air sends in every phase of an epoch). The radio as a host asks it
(`make_radio`): the epoch's set-up (`begin_epoch` and `audience` of every agent) once, and
`fate` of the audience's pairs within the sender's Radius per phase (what a host asks
when its agents listen to their neighbours), under `wifi` and under `ideal` (the disc;
its fate is partitions and keyed loss only, so its per-phase figure is near 0). CPU time of
this process, median over --phases phases (the compiled loop loaded first). The run-level
figure (an epoch of 10,000 agents under wifi against ideal) is bench.channel_runs'.

exact: what the interference floor and the access windows change (docs/channel.md, "Which
frames count at a station" and "Locality"): the agents of `random_1 --scale K` online at
minute 60, every one sending a 27 B frame, the pairs within the Radius (8 km) asked, run
by the shipped medium and by the exact one (`interference_margin_db: null`, one access
window over everything); per phase the delivered share of each, the share of pairs whose
delivery differs and of frames whose start time differs, and each one's CPU time.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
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


def _time(cmd: list[str], repeat: int) -> tuple[float, float, str]:
    """Median wall and CPU (user + system of the command and its children) of ``repeat``
    runs, and the last run's output."""
    walls, cpus, out = [], [], ""
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=True)
        walls.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        out = p.stdout
    return statistics.median(walls), statistics.median(cpus), out


def part_speed(repeat: int) -> None:
    from bench.channel_ns3.compare import _ns3_input, build, figures, summarize

    scene = speed_scene()
    swarm = str(Path(sys.executable).with_name("swarm"))
    with tempfile.TemporaryDirectory() as d:
        sp = Path(d) / "scene.json"
        sp.write_text(json.dumps(scene))
        _time([swarm, "channel", "run", str(sp), "--json"], 1)  # numba's cache
        ours_s, ours_cpu, out = _time([swarm, "channel", "run", str(sp), "--json"], repeat)
        base_s, base_cpu, _ = _time([swarm, "--version"], repeat)
        ours = json.loads(out)
        try:
            exe = build()
        except (OSError, subprocess.CalledProcessError) as err:
            print(f"ns-3: not available ({err})")
            exe = None
        if exe is not None:
            tp = Path(d) / "scene.txt"
            tp.write_text(_ns3_input(scene))
            ns3_s, ns3_cpu, text = _time([str(exe), f"--scene={tp}"], repeat)
    print(f"40 nodes x 1,000 bursts (40,000 frames), the whole command, median of {repeat} "
          f"(load {os.getloadavg()[0]:.1f}):")
    print(f"  swarm channel run  wall {ours_s:7.2f} s  cpu {ours_cpu:7.2f} s   {figures(ours)}")
    print(f"  swarm --version    wall {base_s:7.2f} s  cpu {base_cpu:7.2f} s   (the command "
          "line's own start-up)")
    if exe is not None:
        from swarm.radio.channel.scene import parse_scene, scene_frames

        sc = parse_scene(scene)
        node, _nb, ready, burst = scene_frames(sc)
        rx = [(int(p[1]), int(p[2]), float(p[3])) for p in
              (line.split() for line in text.splitlines()) if p and p[0] == "rx"]
        ns3 = summarize(sc, node, ready, burst, rx, ns3_s)
        print(f"  ns-3 3.37          wall {ns3_s:7.2f} s  cpu {ns3_cpu:7.2f} s   {figures(ns3)}")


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


def part_scale(phases: int, sizes: tuple[int, ...]) -> None:
    from scenarios.generate import generate
    from swarm.radio.factory import make_radio
    from swarm.radio.model import PhaseFrames, RadioConfig

    print("every agent on the air sends one 27 B frame per phase; CPU s of this process "
          f"(median of {phases} phases); load {os.getloadavg()[0]:.1f}")
    print(f"  {'agents':>7} {'radio':>6} {'pairs asked':>11} {'epoch set-up':>12} "
          f"{'per phase':>10} {'delivered':>9}")
    for n in sizes:
        sc = generate("random_1", 0, scale=n / 100)
        ids = np.array([a.id for a in sc.agents], dtype=np.int64)
        xy = np.array([[a.x, a.y] for a in sc.agents])
        radius = np.array([a.radius for a in sc.agents])
        for name in ("ideal", "wifi"):
            radio = make_radio(RadioConfig(profile=name), 0)
            # load the compiled loop and find the link budget first
            radio.begin_epoch(0, ids[:3], xy[:3], radius[:3])
            aud = radio.audience(ids[:3])
            radio.fate(0, aud.s_rows, radio.rows(ids[:3])[aud.r_idx],
                       PhaseFrames(np.arange(3), np.full(3, 27)))
            t0 = time.process_time()
            radio.begin_epoch(1, ids, xy, radius)
            aud = radio.audience(ids)
            t_set = time.process_time() - t0
            # the pairs within the sender's Radius, as a host asks them of a medium when its
            # receivers listen to their neighbours (all of the disc's)
            ask = (np.ones(len(aud.s_rows), dtype=bool) if aud.counted is None
                   else np.asarray(aud.counted, dtype=bool))
            s_rows, r_rows = aud.s_rows[ask], radio.rows(ids)[aud.r_idx[ask]]
            frames = PhaseFrames(radio.rows(ids), np.full(len(ids), 27, dtype=np.int64))
            per, lost = [], np.zeros(0, dtype=bool)
            for ph in range(phases):
                t0 = time.process_time()
                lost = radio.fate(ph, s_rows, r_rows, frames).lost
                per.append(time.process_time() - t0)
            share = 1.0 - float(np.mean(lost)) if len(lost) else math.nan
            print(f"  {n:7d} {name:>6} {len(s_rows):11d} {t_set:12.3f} "
                  f"{statistics.median(per):10.3f} {share:9.3f}", flush=True)


class _Exact(Medium):
    """The medium with one access window over any swarm (no locality rule)."""

    HALO_RANGES = 1e6


def part_exact(phases: int, cases: tuple[tuple[str, float], ...]) -> None:
    from scenarios.generate import generate
    from swarm.radio.near import candidates

    print(f"shipped medium against the exact one; load {os.getloadavg()[0]:.1f}")
    print(f"  {'profile':>10} {'scale':>5} {'agents':>6} {'phase':>5} {'exact deliv':>11} "
          f"{'shipped':>8} {'diff':>8} {'pairs differ':>12} {'starts differ':>13} "
          f"{'exact cpu s':>11} {'shipped cpu s':>13}")
    for name, scale in cases:
        sc = generate("random_1", 0, scale=scale)
        on = [a for a in sc.agents if a.uptime <= 60 < a.downtime]
        ids = np.array([a.id for a in on], dtype=np.int64)
        x = np.array([a.x for a in on]) * 1e3
        y = np.array([a.y for a in on]) * 1e3
        xy = np.stack([x, y], axis=1)
        p, c = candidates(xy, xy, 8000.0 * (1 + 1e-9))
        keep = (np.hypot(x[p] - x[c], y[p] - y[c]) <= 8000.0) & (p != c)
        pairs = (p[keep], c[keep])
        prof = load_profile(name)
        shipped = Medium(prof, 0, radius_km=8.0)
        exact = _Exact(prof.model_copy(update={"interference_margin_db": None}), 0,
                       radius_km=8.0)
        for med in (shipped, exact):  # the compiled loop and the budget first
            med.run(0, 0, Transmissions(ids[:3], x[:3], y[:3], np.full(3, 27), np.zeros(3)),
                    Receivers(ids[:3], x[:3], y[:3]))
        for ph in range(phases):
            tx = Transmissions(ids, x, y, np.full(len(ids), 27),
                               shipped.broadcast_jitter_s(1, ph, ids))
            rx = Receivers(ids, x, y)
            t0 = time.process_time()
            oe = exact.run(1, ph, tx, rx, pairs)
            t1 = time.process_time()
            o = shipped.run(1, ph, tx, rx, pairs)
            t2 = time.process_time()
            same_start = (np.isclose(o.start_s, oe.start_s, rtol=0, atol=1e-12)
                          | (np.isnan(o.start_s) & np.isnan(oe.start_s)))
            print(f"  {name:>10} {scale:5g} {len(ids):6d} {ph:5d} {oe.delivered.mean():11.4f} "
                  f"{o.delivered.mean():8.4f} {o.delivered.mean() - oe.delivered.mean():+8.4f} "
                  f"{(o.delivered != oe.delivered).mean():12.4f} {1 - same_start.mean():13.4f} "
                  f"{t1 - t0:11.2f} {t2 - t1:13.2f}", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=("speed", "jitter", "scale", "exact", "all"), default="all")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--reps", type=int, default=40, help="placements per jitter setting")
    ap.add_argument("--phases", type=int, default=3, help="phases per size (scale)")
    ap.add_argument("--agents", default="100,1000,10000", help="sizes (scale), comma-separated")
    a = ap.parse_args(argv)
    if a.part in ("speed", "all"):
        part_speed(a.repeat)
    if a.part in ("jitter", "all"):
        part_jitter(a.reps)
    if a.part in ("scale", "all"):
        part_scale(a.phases, tuple(int(v) for v in a.agents.split(",")))
    if a.part in ("exact", "all"):
        part_exact(a.phases, (("wifi", 100.0), ("wifi-10mhz", 30.0)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
