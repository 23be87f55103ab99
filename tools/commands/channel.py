"""`swarm channel`: the radio channel on its own (docs/channel.md): run a small scene on a
radio, sweep a link over distance, print or list the shipped radio profiles. The logic
lives in ``swarm.radio.channel``; this module parses arguments and prints."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser(
        "channel", help="the radio channel alone: run a scene, sweep a link, show profiles",
        description="See a radio before running a swarm on it (docs/channel.md): `run` a "
                    "scene of nodes and traffic on a radio profile and get per-link delivery "
                    "and delay, per-burst completion, collisions and air occupancy; `link` "
                    "gives delivery ratio, received power and SNR against distance; `profile` "
                    "prints a shipped profile to copy and edit; `profiles` lists them.")
    cs = c.add_subparsers(dest="channel_cmd", required=True, metavar="ACTION")
    r = cs.add_parser("run", help="run a scene (JSON: radio, nodes, traffic, duration_s, seed)",
                      description="Run SCENE.json on its radio. The scene's fields and the "
                                  "output's are in docs/channel.md and `swarm schema channel`.")
    r.add_argument("scene", type=Path, help="scene file (JSON)")
    r.add_argument("--json", action="store_true", help="print the output document as JSON")
    r.set_defaults(func=_run)
    ln = cs.add_parser("link", help="delivery ratio, power and SNR of a lone link by distance")
    ln.add_argument("--radio", required=True, help="profile name or profile file (JSON)")
    ln.add_argument("--bytes", type=int, default=27, help="body bytes of the frame (default 27)")
    ln.add_argument("--distance-m", default="10:400:10", metavar="FROM:TO:STEP",
                    help="distances in metres, FROM to TO inclusive (default 10:400:10)")
    ln.add_argument("--radius-km", type=float, default=8.0,
                    help="the Radius a radius-scaled profile is calibrated to (default 8)")
    ln.add_argument("--json", action="store_true", help="print a JSON list")
    ln.set_defaults(func=_link)
    pr = cs.add_parser("profile", help="print a shipped profile as JSON (to copy and edit)")
    pr.add_argument("name", help="profile name (swarm channel profiles lists them)")
    pr.set_defaults(func=_profile)
    ps = cs.add_parser("profiles", help="list the shipped profiles, one line each")
    ps.set_defaults(func=_profiles)


def _read_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a UTF-8 text file") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not JSON ({err.msg} at line {err.lineno})") from None


def _radio(spec: str) -> Any:
    from swarm.radio.channel.profiles import load_profile, profile_names

    if spec in profile_names():
        return load_profile(spec)
    path = Path(spec)
    if path.suffix.lower() == ".json" or path.exists():
        doc = _read_json(path)
        try:
            return load_profile(doc)
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
    return load_profile(spec)


def _run(a: argparse.Namespace) -> int:
    import numpy as np

    from swarm.radio.channel.scene import parse_scene, run_scene

    scene = parse_scene(_read_json(a.scene), f"{a.scene}: ")
    try:
        out = run_scene(scene)
    except ValueError as err:
        raise ValueError(f"{a.scene}: {err}") from None
    if a.json:
        print(json.dumps(out, indent=1, allow_nan=False))
        return 0
    print(f"{a.scene}: radio {out['radio']}, {out['frames']} frames, air occupied "
          f"{out['airtime_fraction'] * 100:.1f} % of the time, {out['collisions']} receptions "
          f"lost to collisions")
    print(f"{'sender':>6} {'receiver':>8} {'sent':>6} {'delivered':>9} {'p50 ms':>9} {'p99 ms':>9}")
    for ln in out["links"]:
        p50 = "-" if ln["delay_ms_p50"] is None else f"{ln['delay_ms_p50']:.3f}"
        p99 = "-" if ln["delay_ms_p99"] is None else f"{ln['delay_ms_p99']:.3f}"
        print(f"{ln['sender']:>6} {ln['receiver']:>8} {ln['sent']:>6} {ln['delivered']:>9} "
              f"{p50:>9} {p99:>9}")
    if out["bursts"]:
        ok = [b for b in out["bursts"] if b["completion_ms"] is not None]
        frac = np.mean([b["delivered_fraction"] for b in out["bursts"]])
        comp = np.median([b["completion_ms"] for b in ok]) if ok else float("nan")
        print(f"{len(out['bursts'])} bursts: mean delivered fraction {frac:.3f}, median "
              f"completion {comp:.3f} ms ({len(out['bursts']) - len(ok)} with nothing delivered)")
    return 0


def _distances(spec: str) -> Any:
    import numpy as np  # (here, not when the parser is built: commands answer at once)

    parts = spec.split(":")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--distance-m: expected FROM:TO:STEP in metres, got {spec!r}") from None
    if len(vals) == 1:
        vals = [vals[0], vals[0], 1.0]
    if len(vals) != 3 or not all(np.isfinite(vals)) or vals[0] <= 0 or vals[1] < vals[0] \
            or vals[2] <= 0:
        raise ValueError(f"--distance-m: expected FROM:TO:STEP with 0 < FROM <= TO and STEP > 0, "
                         f"got {spec!r}")
    n = int(np.floor((vals[1] - vals[0]) / vals[2] + 1e-9)) + 1
    if n > 100_000:
        raise ValueError(f"--distance-m: {n} distances, at most 100000")
    return vals[0] + vals[2] * np.arange(n)


def _link(a: argparse.Namespace) -> int:
    from swarm.radio.channel.scene import link_sweep

    prof = _radio(a.radio)
    if prof.kind == "ideal":
        raise ValueError("--radio: the ideal radio is a disc, with no link to sweep")
    if not 0 <= a.bytes <= 65535:
        raise ValueError(f"--bytes: a body has 0 to 65535 bytes, got {a.bytes}")
    rows = link_sweep(prof, a.bytes, _distances(a.distance_m), a.radius_km)
    if a.json:
        print(json.dumps(rows, indent=1, allow_nan=False))
        return 0
    print(f"{'distance_m':>10} {'delivery':>8} {'rx_dbm':>8} {'snr_db':>7}")
    for r in rows:
        print(f"{r['distance_m']:>10g} {r['delivery_ratio']:>8.3f} {r['rx_dbm']:>8.2f} "
              f"{r['snr_db']:>7.2f}")
    return 0


def _profile(a: argparse.Namespace) -> int:
    from swarm.radio.channel.profiles import shipped_document

    print(json.dumps(shipped_document(a.name), indent=1))
    return 0


def _profiles(a: argparse.Namespace) -> int:
    from swarm.radio.channel.profiles import load_profile, profile_names

    for name in profile_names():
        p = load_profile(name)
        if p.kind == "ideal":
            what = "the emulator's disc: no airtime, keyed loss, fixed latency"
        elif p.kind == "ofdm":
            what = (f"802.11 OFDM {p.width_mhz} MHz {p.rate_mbps:g} Mbps, {p.mac}, "
                    f"path loss n={p.path_loss.exponent:g}, fading {p.fading.model}, "
                    f"{p.link_budget} budget")
        else:
            what = (f"LoRa SF{p.sf} {p.bandwidth_hz / 1e3:g} kHz CR 4/{p.coding_rate + 4}, "
                    f"{p.mac} duty {p.aloha.duty_cycle:g}, path loss n={p.path_loss.exponent:g}, "
                    f"fading {p.fading.model}, {p.link_budget} budget")
        print(f"{name:<20} {what}")
    return 0
