"""The delay line's own accuracy: ping and one-way UDP against the configured delay.

    python -m bench.delayline [--delays 5,20] [--rates 100,1000,2000] [--seconds 5]
                              [--nodes 2] [--jitter-ms 0] [--jitter uniform|normal]

For each delay D it sets up ``--nodes`` namespaces on the switch, pings from the first
to every other (ICMP echo, 100/s: the round trip should be 2D), and sends UDP datagrams
from the first to the second at each rate (the one-way delay should be D), and prints
p50 / p99 / max against D, with how late the switch itself sent frames (its own
measurement). Target: one-way p50 within 0.3 ms of D and p99 within 1.5 ms at up to
2,000 packets/s. At the end it checks that nothing it made is left (namespaces, TAP
devices, processes). Needs root and /dev/net/tun.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from bench.delayline import DelayLineError, DelayNet, exit_on_signals, unavailable

ROOT = Path(__file__).resolve().parents[2]
PROBE = [sys.executable, "-m", "bench.delayline.probe"]
PORT = 9555


def _json(p: subprocess.Popen[str], timeout_s: float) -> dict[str, Any]:
    out, err = p.communicate(timeout=timeout_s)
    if p.returncode != 0:
        raise DelayLineError(f"probe failed: {err.strip().splitlines()[-1:] or p.returncode}")
    doc: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return doc


def ping(net: DelayNet, src: str, dst: str, count: int = 200, rate: float = 100) -> dict[str, Any]:
    p = net.popen(src, [*PROBE, "ping", "--to", net.ip(dst), "--count", str(count),
                        "--rate", str(rate)], cwd=ROOT, text=True, stdout=subprocess.PIPE,
                  stderr=subprocess.PIPE)
    return _json(p, count / rate + 30)


def one_way(net: DelayNet, src: str, dst: str, rate: float, seconds: float,
            size: int = 64) -> dict[str, Any]:
    """UDP datagrams ``src`` -> ``dst`` at ``rate``; the first 1 % (at least 10) are a
    warm-up and not counted."""
    count = max(50, int(rate * seconds))
    recv = net.popen(dst, [*PROBE, "udp-recv", "--bind", f"{net.ip(dst)}:{PORT}", "--count",
                           str(count), "--timeout", str(seconds + 30)], cwd=ROOT, text=True,
                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert recv.stdout is not None
    if recv.stdout.readline().strip() != "listening":
        raise DelayLineError("the UDP receiver did not start")
    net.stats()  # reset the switch's counters: what follows is this test's
    send = net.popen(src, [*PROBE, "udp-send", "--to", f"{net.ip(dst)}:{PORT}", "--count",
                           str(count), "--rate", str(rate), "--size", str(size)], cwd=ROOT,
                     text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    sent = _json(send, seconds * 3 + 30)
    got = _json(recv, seconds + 60)
    sw = net.stats()
    warm = max(10, count // 100)
    got["one_way_us"] = got["one_way_us"][warm:]
    got["sent"] = count
    got["sent_rate"] = sent["rate"]
    got["switch"] = sw
    return got


def _q(xs: list[float]) -> tuple[float, float, float]:
    a = np.asarray(xs, dtype=float) / 1e3
    return float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max())


def measure(delays: list[float], rates: list[float], seconds: float, nodes: int,
            jitter_ms: float, jitter: str) -> bool:
    names = ["a", "b", "c", "d", "e", "f", "g", "h"][:nodes]
    print(f"{'D ms':>5} {'test':<14} {'rate/s':>7} {'n':>6} {'p50 ms':>8} {'p99 ms':>8} "
          f"{'max ms':>8} {'p50-D':>7} {'p99-D':>7} {'switch late p99 us':>18}")
    ok = True
    for d in delays:
        with DelayNet(names, d, jitter_ms=jitter_ms, jitter=jitter) as net:
            for dst in names[1:]:
                r = ping(net, names[0], dst)
                p50, p99, mx = _q(r["rtt_us"])
                print(f"{d:>5g} {'ping ' + names[0] + '-' + dst:<14} {100:>7} {len(r['rtt_us']):>6} "
                      f"{p50:>8.3f} {p99:>8.3f} {mx:>8.3f} {p50 - 2 * d:>+7.3f} "
                      f"{p99 - 2 * d:>+7.3f} {'(RTT vs 2D)':>18}", flush=True)
            for rate in rates:
                r = one_way(net, names[0], names[1], rate, seconds)
                p50, p99, mx = _q(r["one_way_us"])
                late = r["switch"]["late_us_p99"]
                lost = r["sent"] - r["received"]
                print(f"{d:>5g} {'udp one-way':<14} {rate:>7g} {len(r['one_way_us']):>6} "
                      f"{p50:>8.3f} {p99:>8.3f} {mx:>8.3f} {p50 - d:>+7.3f} {p99 - d:>+7.3f} "
                      f"{late:>18.1f}"
                      + (f"  ({lost} lost)" if lost else "")
                      + (f"  (sent at {r['sent_rate']:.0f}/s)"
                         if r["sent_rate"] < 0.95 * rate else ""), flush=True)
                if jitter_ms == 0 and rate <= 2000 and (abs(p50 - d) > 0.3 or p99 - d > 1.5):
                    ok = False
            if net.warnings:
                print("switch: " + "; ".join(net.warnings))
    return ok


def leftovers() -> list[str]:
    """Namespaces, links and processes of any delay line still on this machine."""
    left = [ns for ns in subprocess.run(["ip", "netns", "list"], capture_output=True,
                                        text=True).stdout.split() if ns.startswith("swdl")]
    links = subprocess.run(["ip", "-o", "link"], capture_output=True, text=True).stdout
    left += [ln.split(":")[1].strip() for ln in links.splitlines() if " dl0" in ln]
    ps = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    left += [ln.strip() for ln in ps.splitlines()
             if "swarm-delayline-" in ln or "bench.delayline.probe" in ln]
    return left


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--delays", default="5,20", help="one-way delays D, ms (comma-separated)")
    ap.add_argument("--rates", default="100,1000,2000", help="UDP packets/s (comma-separated)")
    ap.add_argument("--seconds", type=float, default=5.0, help="seconds of UDP per rate")
    ap.add_argument("--nodes", type=int, default=2, help="namespaces on the switch (2-8)")
    ap.add_argument("--jitter-ms", type=float, default=0.0)
    ap.add_argument("--jitter", choices=("uniform", "normal"), default="uniform")
    a = ap.parse_args()
    why = unavailable()
    if why is not None:
        sys.exit(f"bench.delayline: {why}")
    try:
        delays = [float(x) for x in a.delays.split(",")]
        rates = [float(x) for x in a.rates.split(",")]
    except ValueError:
        sys.exit(f"bench.delayline: --delays and --rates are comma-separated numbers, not "
                 f"{a.delays!r} / {a.rates!r}")
    if not 2 <= a.nodes <= 8:
        sys.exit(f"bench.delayline: --nodes must be 2-8, not {a.nodes}")
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} "
          f"{os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    try:
        with exit_on_signals():
            ok = measure(delays, rates, a.seconds, a.nodes, a.jitter_ms, a.jitter)
    except DelayLineError as err:
        sys.exit(f"bench.delayline: {err}")
    except KeyboardInterrupt:
        print("bench.delayline: interrupted (what it made is removed)", file=sys.stderr)
        sys.exit(130)
    if a.jitter_ms == 0:
        print(f"one-way within 0.3 ms (p50) and 1.5 ms (p99) of D at every rate up to 2,000/s: "
              f"{'yes' if ok else 'NO'}")
    left = leftovers()
    print(f"left behind: {', '.join(left) if left else 'nothing (no namespace, TAP or process)'}")
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
