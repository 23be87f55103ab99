"""`swarm channel run` against ns-3 3.37 on the same scenes (docs/channel.md, "Checked
against ns-3").

    python -m bench.channel_ns3.compare                 # the four cases, table into docs
    python -m bench.channel_ns3.compare SCENE.json ...  # any scene of the issue's format

Builds ``scene.cc`` (beside this file) with g++ and pkg-config's ns-3 flags into a cache
folder outside the repository (``$XDG_CACHE_HOME`` or ``~/.cache``/swarm-channel-ns3),
then runs every scene in ns-3 and through ``swarm channel run --json`` with the same
frames (the scene's own ready times, Poisson draws included). The ns-3 program implements
the two profiles that reproduce its defaults, ``ns3-80211a`` and ``ns3-80211a-rayleigh``.
Needs ``apt-get install libns3-dev libgsl-dev``; CI does not run it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm.radio.channel.scene import parse_scene, scene_frames

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
DOC = ROOT / "docs" / "channel.md"
MODULES = "ns3-core ns3-network ns3-mobility ns3-propagation ns3-wifi"


def build() -> Path:
    src = HERE / "scene.cc"
    digest = hashlib.sha256(src.read_bytes()).hexdigest()[:12]
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "swarm-channel-ns3"
    exe = cache / f"scene-{digest}"
    if exe.exists():
        return exe
    cache.mkdir(parents=True, exist_ok=True)
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", *MODULES.split()],
                           capture_output=True, text=True, check=True).stdout.split()
    print(f"building {exe} ...", file=sys.stderr)
    subprocess.run(["g++", "-std=c++17", "-O2", str(src), "-o", str(exe), *flags], check=True)
    return exe


def _ns3_input(doc: dict[str, Any]) -> str:
    scene = parse_scene(doc)
    radio = scene.radio if isinstance(scene.radio, str) else scene.radio.get("name")
    if radio not in ("ns3-80211a", "ns3-80211a-rayleigh"):
        raise SystemExit(f"the ns-3 program implements the ns3-80211a and ns3-80211a-rayleigh "
                         f"profiles, not {radio!r}")
    node, nb, ready, _ = scene_frames(scene)
    lines = [f"fading {int(radio == 'ns3-80211a-rayleigh')}", f"seed {scene.seed}",
             f"duration {scene.duration_s!r}"]
    lines += [f"node {n.id} {n.x_m!r} {n.y_m!r}" for n in scene.nodes]
    lines += [f"frame {i} {int(n)} {float(t)!r} {int(b)}"
              for i, (n, t, b) in enumerate(zip(node, ready, nb, strict=True))]
    return "\n".join(lines) + "\n"


def run_ns3(doc: dict[str, Any], exe: Path) -> dict[str, Any]:
    """The scene in ns-3, summed up like ``swarm channel run --json``."""
    scene = parse_scene(doc)
    node, _nb, ready, burst = scene_frames(scene)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "scene.txt"
        p.write_text(_ns3_input(doc))
        t0 = time.perf_counter()
        out = subprocess.run([str(exe), f"--scene={p}"], capture_output=True, text=True,
                             check=True).stdout
        wall = time.perf_counter() - t0
    rx: list[tuple[int, int, float]] = []
    for line in out.splitlines():
        parts = line.split()
        if parts and parts[0] == "rx":
            rx.append((int(parts[1]), int(parts[2]), float(parts[3])))
    return summarize(scene, node, ready, burst, rx, wall)


def summarize(scene: Any, node: Any, ready: Any, burst: Any, rx: list[tuple[int, int, float]],
              wall: float) -> dict[str, Any]:
    ids = [n.id for n in scene.nodes]
    got: dict[tuple[int, int], list[float]] = {}
    for f, r, t in rx:
        got.setdefault((int(node[f]), r), []).append((t - float(ready[f])) * 1e3)
    links = []
    for s in ids:
        sent = int((node == s).sum())
        for r in ids:
            if r == s:
                continue
            d = np.asarray(got.get((s, r), []))
            links.append({"sender": s, "receiver": r, "sent": sent, "delivered": len(d),
                          "delay_ms_p50": float(np.percentile(d, 50)) if len(d) else None,
                          "delay_ms_p99": float(np.percentile(d, 99)) if len(d) else None})
    bursts = []
    by_frame: dict[int, list[float]] = {}
    for f, _r, t in rx:
        by_frame.setdefault(f, []).append(t)
    nrx = len(ids) - 1
    if (burst >= 0).any():
        for k in range(int(burst.max()) + 1):
            fr = np.flatnonzero(burst == k)
            if not len(fr):
                continue
            ts = [t for f in fr.tolist() for t in by_frame.get(f, [])]
            t0 = float(ready[fr].min())
            bursts.append({"index": k, "senders": len(fr),
                           "delivered_fraction": len(ts) / (len(fr) * nrx) if nrx else 0.0,
                           "completion_ms": (max(ts) - t0) * 1e3 if ts else None})
    return {"links": links, "bursts": bursts, "wall_s": wall}


def run_ours(doc: dict[str, Any]) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "scene.json"
        p.write_text(json.dumps(doc))
        t0 = time.perf_counter()
        swarm = Path(sys.executable).with_name("swarm")
        out = subprocess.run([str(swarm), "channel", "run", str(p), "--json"],
                             capture_output=True, text=True, cwd=ROOT)
        wall = time.perf_counter() - t0
    if out.returncode:
        raise SystemExit(out.stderr.strip())
    res = json.loads(out.stdout)
    res["wall_s"] = wall
    return dict(res)


def figures(res: dict[str, Any]) -> dict[str, float | None]:
    sent = sum(ln["sent"] for ln in res["links"])
    dl = sum(ln["delivered"] for ln in res["links"])
    p50 = [ln["delay_ms_p50"] for ln in res["links"] if ln["delay_ms_p50"] is not None]
    comp = [b["completion_ms"] for b in res["bursts"] if b["completion_ms"] is not None]
    return {"delivery": dl / sent if sent else None,
            "delay_ms": float(np.median(p50)) if p50 else None,
            "completion_ms": float(np.median(comp)) if comp else None}


# ---------------------------------------------------------------- the four cases
def ring(n: int, r: float = 10.0) -> list[dict[str, float]]:
    return [{"id": i, "x_m": round(r * math.cos(2 * math.pi * i / n), 6),
             "y_m": round(r * math.sin(2 * math.pi * i / n), 6)} for i in range(n)]


def cases() -> list[tuple[str, str, dict[str, Any]]]:
    out = []
    for radio in ("ns3-80211a", "ns3-80211a-rayleigh"):
        dists = range(10, 71, 10) if radio == "ns3-80211a" else (10, 20, 30, 40, 60, 80, 100)
        for d in dists:
            out.append(("1 distance", f"{radio} {d} m", {
                "radio": radio, "nodes": [{"id": 0, "x_m": 0.0, "y_m": 0.0},
                                          {"id": 1, "x_m": float(d), "y_m": 0.0}],
                "traffic": [{"node": 0, "bytes": 27, "at_s": [1.0 + 0.002 * k for k in range(2000)]}],
                "duration_s": 6.0, "seed": 1}))
    rng = np.random.default_rng(26)
    for spread in (0.0, 1e-3):
        for n in (2, 5, 10, 20, 40):
            at = [[round(1.0 + 0.05 * k + (float(rng.uniform(0, spread)) if spread else 0.0), 9)
                   for k in range(60)] for _ in range(n)]
            out.append(("2 round", f"N={n} {'spread 1 ms' if spread else 'one instant'}", {
                "radio": "ns3-80211a", "nodes": ring(n),
                "traffic": [{"node": i, "bytes": 200, "at_s": at[i]} for i in range(n)],
                "duration_s": 5.0, "seed": 2}))
    t_air = 1408e-6  # 1000 B at 6 Mbps with 36 B of header
    for load in (0.1, 0.3, 0.6, 0.9, 1.2):
        n = 10
        out.append(("3 saturation", f"load {load}", {
            "radio": "ns3-80211a", "nodes": ring(n),
            "traffic": [{"node": i, "bytes": 1000, "poisson_per_s": load / (n * t_air),
                         "from_s": 1.0, "to_s": 3.0} for i in range(n)],
            "duration_s": 3.5, "seed": 3}))
    for rho in (0.05, 0.1, 0.2):
        t = 340e-6  # 200 B
        out.append(("4 hidden", f"rho {rho}", {
            "radio": "ns3-80211a", "nodes": [{"id": 0, "x_m": 0.0, "y_m": 0.0},
                                             {"id": 1, "x_m": 45.0, "y_m": 0.0},
                                             {"id": 2, "x_m": 90.0, "y_m": 0.0}],
            "traffic": [{"node": i, "bytes": 200, "poisson_per_s": rho / t, "from_s": 1.0,
                         "to_s": 4.0} for i in (0, 2)],
            "duration_s": 4.5, "seed": 4}))
    return out


def _hidden_delivery(res: dict[str, Any]) -> float:
    ln = [x for x in res["links"] if x["receiver"] == 1]
    return sum(x["delivered"] for x in ln) / max(sum(x["sent"] for x in ln), 1)


def _fmt(x: float | None, nd: int = 3) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


def table(rows: list[tuple[str, str, dict[str, Any], dict[str, Any]]]) -> str:
    lines = ["| case | setting | delivery ns-3 | delivery ours | delay or completion ns-3 ms "
             "| ours ms |", "|---|---|---|---|---|---|"]
    for case, label, a, b in rows:
        fa, fb = figures(a), figures(b)
        if case.startswith("4"):
            da, db = _hidden_delivery(a), _hidden_delivery(b)
        else:
            da, db = fa["delivery"], fb["delivery"]
        key = "completion_ms" if case.startswith("2") else "delay_ms"
        lines.append(f"| {case} | {label} | {_fmt(da)} | {_fmt(db)} | {_fmt(fa[key])} | "
                     f"{_fmt(fb[key])} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenes", nargs="*", type=Path, help="scene files (default: the four cases)")
    ap.add_argument("--no-doc", action="store_true", help="print the table, leave the doc")
    a = ap.parse_args(argv)
    exe = build()
    todo = ([("scene", str(p), json.loads(p.read_text())) for p in a.scenes] if a.scenes
            else cases())
    rows = []
    for case, label, doc in todo:
        ns3, ours = run_ns3(doc, exe), run_ours(doc)
        rows.append((case, label, ns3, ours))
        print(f"{case:12} {label:28} ns-3 {figures(ns3)} ours {figures(ours)}", file=sys.stderr)
    text = table(rows)
    print(text)
    if not a.scenes and not a.no_doc and DOC.exists():
        doc = DOC.read_text()
        start, end = "<!-- ns3-table -->", "<!-- /ns3-table -->"
        if start in doc and end in doc:
            head, rest = doc.split(start, 1)
            _, tail = rest.split(end, 1)
            DOC.write_text(f"{head}{start}\n{text}\n{end}{tail}")
            print(f"wrote the table into {DOC}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
