"""The runtimes side by side: the whole default run in memory, over Zenoh in one process
and over Zenoh with four agent-host processes, with and without standing frames; epoch
cost as the swarm grows at fixed density; and resident memory over a long run.

    python -m bench.runtimes [--repeat 3] [--skip-scale] [--skip-soak]
    python -m bench.runtimes --targets            # only what the targets below need
    python -m bench.runtimes --targets --against ../old-checkout   # before / after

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
memory; 1,000 agents over Zenoh x4 < 0.5 s per epoch and 10,000 agents in memory < 2 s
per epoch, both at LimitTime 60 (epoch p50); the cost per agent-epoch at 10,000 agents
within 1.5x of that at 100; HoAs-PALN's agent_calls and frames_wire at least 2x below
those without standing frames, frames_sent unchanged. (Minutes 60-90, where a third of
the swarm is up and most epochs run to the phase cap, is printed beside them.)

``--against DIR`` runs every whole-process command in a second checkout too (its own
``python -m`` CLI, the same interpreter), alternating the two run by run, so that a change
is measured against the code before it in one bench run, at the same load: each row is
printed for both and the ratio of this checkout to the other after it.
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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scenarios.generate import generate
from scenarios.model import save_scenario

HERE = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Checkout:
    """A source tree whose CLI a row runs (``python -m MODULE`` with the tree as cwd)."""

    label: str
    path: Path

    @property
    def module(self) -> str:
        new = (self.path / "tools" / "commands" / "cli.py").exists()
        return "tools.commands.cli" if new else "tools.cli"


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_cli(co: Checkout, args: list[str], out: Path) -> dict[str, Any]:
    """One ``swarm run`` as a whole process: wall, CPU (with its children), result."""
    cpu0, t0 = _cpu_children(), time.perf_counter()
    subprocess.run([sys.executable, "-m", co.module, "run", *args, "--out", str(out),
                    "--quiet"], check=True, cwd=co.path, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - cpu0
    res = json.loads((out / "result.json").read_text())
    return {"wall_s": wall, "cpu_s": cpu, "result": res}


def _load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


def _met(ok: bool) -> str:
    return "met" if ok else "missed"


def _wire(frames: dict[str, Any]) -> int:
    return int(frames.get("frames_wire", frames.get("wire_frames", 0)))  # (older result.json)


def side_by_side(cos: list[Checkout], repeat: int, tmp: Path, standings: tuple[str, ...],
                 zenoh_x1: bool) -> dict[tuple[str, str, str], dict[str, Any]]:
    modes = {"memory": ["--transport", "memory"]}
    if zenoh_x1:
        modes["zenoh x1"] = ["--transport", "zenoh"]
    modes["zenoh x4"] = ["--transport", "zenoh", "--processes", "4"]
    rows: dict[tuple[str, str, str], dict[str, Any]] = {}
    for standing in standings:
        for name, args in modes.items():
            runs: dict[str, list[dict[str, Any]]] = {co.label: [] for co in cos}
            for k in range(repeat):  # the checkouts alternate run by run
                for co in cos:
                    runs[co.label].append(run_cli(
                        co, [*args, "--standing", standing],
                        tmp / f"{co.label}-{name.replace(' ', '')}-{standing}-{k}"))
            for co in cos:
                got = runs[co.label]
                res = got[-1]["result"]
                dec, fr = res["decision"], res["frames"]
                rows[(co.label, name, standing)] = {
                    "wall": statistics.median(r["wall_s"] for r in got),
                    "cpu": statistics.median(r["cpu_s"] for r in got),
                    "p50": dec["epoch_wall_s_p50"] * 1e3, "p99": dec["epoch_wall_s_p99"] * 1e3,
                    "sent": fr["frames_sent"], "wire": _wire(fr),
                    "calls": dec["agent_calls_total"], "load": _load(),
                    "digest": ",".join(sorted({r["result"]["schedule_digest"][:12]
                                               for r in got}))}
                walls = ", ".join(f"{r['wall_s']:.2f}" for r in got)
                print(f"  {co.label}: {name} standing {standing}: walls {walls} s "
                      f"(load {_load()})", flush=True)
    print(f"\ndefault scenario (random_1, hoas-paln, seed 0), median of {repeat} whole "
          f"processes; ratios against memory with the same standing setting and checkout")
    print(f"{'checkout':<9} {'runtime':<10} {'standing':>8} {'wall s':>7} {'x mem':>6} "
          f"{'cpu s':>7} {'x mem':>6} {'p50 ms':>7} {'p99 ms':>7} {'frames_sent':>11} "
          f"{'frames_wire':>11} {'agent_calls':>11} {'load':>5}  digest")
    for (label, name, standing), r in rows.items():
        base = rows[(label, "memory", standing)]
        print(f"{label:<9} {name:<10} {standing:>8} {r['wall']:>7.2f} "
              f"{r['wall'] / base['wall']:>6.2f} {r['cpu']:>7.2f} {r['cpu'] / base['cpu']:>6.2f} "
              f"{r['p50']:>7.1f} {r['p99']:>7.1f} {r['sent']:>11} {r['wire']:>11} "
              f"{r['calls']:>11} {r['load']:>5}  {r['digest']}")
    for co in cos:
        on = rows[(co.label, "memory", standings[0])]
        x4 = rows[(co.label, "zenoh x4", standings[0])]
        line = (f"{co.label}: zenoh x4 <= 2.5x memory: wall {x4['wall'] / on['wall']:.2f}x, cpu "
                f"{x4['cpu'] / on['cpu']:.2f}x ({_met(x4['wall'] <= 2.5 * on['wall'])} on wall); "
                f"< 8 s: {x4['wall']:.2f} s ({_met(x4['wall'] < 8)})")
        if zenoh_x1:
            x1 = rows[(co.label, "zenoh x1", standings[0])]
            line += (f"; zenoh x1 <= 1.5x memory: wall {x1['wall'] / on['wall']:.2f}x, cpu "
                     f"{x1['cpu'] / on['cpu']:.2f}x ({_met(x1['wall'] <= 1.5 * on['wall'])} "
                     f"on wall)")
        print(line)
        if "off" in standings and "on" in standings:
            off, on = rows[(co.label, "memory", "off")], rows[(co.label, "memory", "on")]
            print(f"{co.label}: standing frames (memory): agent_calls {off['calls']} -> "
                  f"{on['calls']} ({off['calls'] / on['calls']:.2f}x), frames_wire "
                  f"{off['wire']} -> {on['wire']} ({off['wire'] / on['wire']:.2f}x), "
                  f"frames_sent {off['sent']} -> {on['sent']} "
                  f"({'unchanged' if off['sent'] == on['sent'] else 'CHANGED'}) "
                  f"({_met(off['calls'] >= 2 * on['calls'] and off['wire'] >= 2 * on['wire'])})")
    return rows


#: (label, extra CLI arguments, which epochs count)
SETTINGS: dict[str, tuple[list[str], Callable[[float], bool]]] = {
    "LimitTime 60": (["--limit-time", "60"], lambda t: True),
    "minutes 60-90": (["--interval", "30", "--limit-time", "91"], lambda t: t >= 60),
}


def scale(cos: list[Checkout], tmp: Path, memory_scales: list[float],
          zenoh_scales: list[float], settings: list[str]) -> dict[tuple[str, str, str, float],
                                                                 float]:
    """Epoch p50 (wall) per (checkout, runtime, setting, scale); prints the cost table."""
    # online windows are U[0, 180] + 60 min: from minute 60 on a third of the swarm is up
    print("\nepoch cost at fixed density (random_1 --scale K, hoas-paln, seed 0): epoch p50 "
          "(wall) and the cost per agent-epoch, wall and CPU")
    print(f"{'checkout':<9} {'agents':>7} {'runtime':<9} {'setting':<14} {'epoch p50 s':>11} "
          f"{'online':>7} {'wall ms/agent':>13} {'cpu ms/agent':>12} {'load':>5}")
    cases = [(k, "memory") for k in memory_scales] + [(k, "zenoh x4") for k in zenoh_scales]
    per_agent: dict[tuple[str, str, str, float], float] = {}
    p50s: dict[tuple[str, str, str, float], float] = {}
    for k, mode in cases:
        path = tmp / f"random_1-x{k:g}.json"
        if not path.exists():
            save_scenario(generate("random_1", 0, scale=k), path)
        args = ["--transport", "memory"] if mode == "memory" else [
            "--transport", "zenoh", "--processes", "4"]
        for label in settings:
            extra, keep = SETTINGS[label]
            for co in cos:
                r = run_cli(co, [str(path), *extra, *args],
                            tmp / f"scale-{co.label}-{k:g}-{mode[:3]}-{label[:2]}")
                eps = [e for e in r["result"]["epochs"] if keep(e["t_min"]) and e["agents"]]
                p50 = statistics.median(e["wall_s"] for e in eps)
                online = statistics.mean(e["agents"] for e in eps)
                wall_pa = statistics.median(1e3 * e["wall_s"] / e["agents"] for e in eps)
                if mode == "memory":  # the whole negotiation runs in this process
                    cpu_pa = statistics.median(1e3 * e["emulator_cpu_s"] / e["agents"]
                                               for e in eps)
                else:  # every process of the run, over every agent-epoch of it
                    cpu_pa = 1e3 * r["cpu_s"] / sum(e["agents"] for e in r["result"]["epochs"])
                per_agent[(co.label, mode, label, k)] = cpu_pa
                p50s[(co.label, mode, label, k)] = p50
                print(f"{co.label:<9} {int(100 * k):>7} {mode:<9} {label:<14} {p50:>11.3f} "
                      f"{online:>7.0f} {wall_pa:>13.2f} {cpu_pa:>12.2f} {_load():>5}",
                      flush=True)
    lo, hi = min(memory_scales, default=0), max(memory_scales, default=0)
    for co in cos:
        for label in settings:
            a = per_agent.get((co.label, "memory", label, lo))
            b = per_agent.get((co.label, "memory", label, hi))
            if a and b and hi > lo:
                print(f"{co.label}: memory {label}: CPU per agent-epoch at {int(100 * hi)} "
                      f"agents is {b / a:.2f}x that at {int(100 * lo)} (target <= 1.5x)")
        m = p50s.get((co.label, "memory", "LimitTime 60", 100.0))
        if m is not None:
            print(f"{co.label}: 10,000 agents in memory at LimitTime 60 < 2 s per epoch: "
                  f"{m:.3f} s ({_met(m < 2)})")
        z = p50s.get((co.label, "zenoh x4", "LimitTime 60", 10.0))
        if z is not None:
            print(f"{co.label}: 1,000 agents over Zenoh x4 at LimitTime 60 < 0.5 s per epoch: "
                  f"{z:.3f} s ({_met(z < 0.5)})")
    return p50s


def compare(cos: list[Checkout], rows: dict[tuple[str, str, str], dict[str, Any]],
            p50s: dict[tuple[str, str, str, float], float]) -> None:
    """This checkout against the other, figure by figure (< 1: this one is faster)."""
    a, b = cos[0].label, cos[1].label
    print(f"\n{a} / {b} (each pair measured alternately in this run)")
    for (label, name, standing), r in rows.items():
        if label == a and (b, name, standing) in rows:
            o = rows[(b, name, standing)]
            print(f"  default {name} standing {standing}: wall {r['wall'] / o['wall']:.2f}, "
                  f"cpu {r['cpu'] / o['cpu']:.2f}, epoch p50 {r['p50'] / o['p50']:.2f}; "
                  f"digests {r['digest']} / {o['digest']}")
    for (label, mode, setting, k), v in p50s.items():
        if label == a and (b, mode, setting, k) in p50s:
            print(f"  {int(100 * k)} agents {mode} {setting}: epoch p50 "
                  f"{v / p50s[(b, mode, setting, k)]:.2f}")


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
        out = subprocess.run([sys.executable, "-c", code, transport], check=True, cwd=HERE,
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
    ap.add_argument("--settings", default=",".join(SETTINGS),
                    help=f"scale settings, of: {', '.join(SETTINGS)}")
    ap.add_argument("--targets", action="store_true",
                    help="only the targets' figures: the default run (memory, Zenoh x4, "
                         "standing on), 10,000 agents in memory and 1,000 over Zenoh x4 "
                         "at LimitTime 60; no soak")
    ap.add_argument("--against", type=Path, metavar="DIR",
                    help="a second checkout, run alternately with this one")
    a = ap.parse_args()
    settings = [s.strip() for s in a.settings.split(",") if s.strip()]
    for s in settings:
        if s not in SETTINGS:
            ap.error(f"--settings: unknown setting {s!r}; valid: {', '.join(SETTINGS)}")
    if a.repeat < 1:
        ap.error("--repeat must be >= 1")
    cos = [Checkout("this", HERE)]
    if a.against is not None:
        other = a.against.resolve()
        if not (other / "tools").is_dir() or not (other / "swarm").is_dir():
            ap.error(f"--against {a.against}: not a checkout of this project (no tools/ and "
                     f"swarm/ in it)")
        cos.append(Checkout("other", other))
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; checkouts: "
          + ", ".join(f"{co.label} = {co.path}" for co in cos))

    def ks(text: str) -> list[float]:
        return [float(x) for x in text.split(",") if x.strip()]

    rows: dict[tuple[str, str, str], dict[str, Any]] = {}
    p50s: dict[tuple[str, str, str, float], float] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if a.targets:
            rows = side_by_side(cos, a.repeat, tmp, ("on",), zenoh_x1=False)
            p50s = scale(cos, tmp, [100.0], [10.0], ["LimitTime 60"])
        else:
            if not a.skip_default:
                rows = side_by_side(cos, a.repeat, tmp, ("on", "off"), zenoh_x1=True)
            if not a.skip_scale:
                p50s = scale(cos, tmp, ks(a.scales), ks(a.zenoh_scales), settings)
            if not a.skip_soak:
                soak(a.soak_epochs)
    if len(cos) == 2:
        compare(cos, rows, p50s)
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
