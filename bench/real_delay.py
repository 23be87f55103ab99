"""The critical path against a real delayed network.

    python -m bench.real_delay --delay-ms 20 --processes 2
        [--jitter-ms 5] [--loss 0.05] [--line-loss 0.05] [--agent-cpu-scale 0]
        [--scenario random_1] [--seed 0] [--limit-time 180] [--keep-order] [--nice -10]

**Measured.** The world and its Zenoh router in one network namespace, each of
``--processes`` agent hosts in its own, all joined by the delay line (``bench.delayline``:
one-way delay D per crossing, optional jitter ``U[D - J, D + J]`` and loss); the
emulator's own radio latency is 0, so the network supplies every delay. Hosts are Zenoh
clients of the world's router: a frame between agents on two hosts crosses the line
twice (host -> router -> host), a frame between agents on one host not at all (Zenoh
delivers it inside the host's session), and each control message between the world and a
host once. The figure is each epoch's ``wall_s`` in the world's ``result.json``.

**Predicted.** The same run (scenario, seed, algorithm, CPU scale, emulated loss, number
of host processes) on loopback with the radio hop set to what the line adds to a
host-to-host frame: ``--latency-ms 2(D - J) --jitter-ms 4J`` (two crossings: the range
and the mean of the line's delay), the per-hop messaging floor measured by that run on
top. Its per-epoch critical path (``critical_s``) is the decision latency of the swarm;
the world's wall also holds the control plane the swarm does not have: ``start`` to the
hosts, their ``ready``, ``go``, and the last ``commit`` back, four crossings of D plus
the floor. So the predicted wall of an epoch is ``critical_s + 4 (D + floor)``.

Each epoch with agents gets a row: phases, the prediction, the measurement and their
ratio; the run ends with the worst epoch and the line ``median ratio R (p10 A, p90 B)``.
``--line-loss`` drops frames on the line itself (TCP then retransmits them: a delay, not a
loss, that the prediction does not contain); ``--loss`` is the emulator's radio loss, the
same keyed draws in both runs. ``--wrong-crossings K`` predicts as if a host-to-host frame
crossed the line K times (a deliberately wrong clock, for the test that must catch it).
``--nice N`` starts the swarm's processes of both runs (the world and its hosts) at that
niceness: on a machine that other jobs keep busy, a negative N lets them take a core
first, closer to a swarm where every host has its own processor (the critical path
counts CPU time, not waiting for a core; the wall counts both).
Needs root and /dev/net/tun (the delay line); ``docs/latency.md`` has the table.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import secrets
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from bench.delayline import DelayLineError, DelayNet, exit_on_signals, unavailable

ROOT = Path(__file__).resolve().parent.parent
SWARM = [sys.executable, "-m", "tools.commands.cli"]
PORT = 7447
CROSSINGS = 2  # a host-to-host frame through the world's router: host -> router -> host
CONTROL_CROSSINGS = 4  # start, ready, go, the last commit: each world <-> host once


@dataclass(frozen=True)
class Case:
    """One setting of the comparison."""

    delay_ms: float = 20.0
    processes: int = 2
    jitter_ms: float = 0.0  # the line: U[D - J, D + J] per crossing
    loss: float = 0.0  # the emulator's radio loss (keyed: the same frames in both runs)
    line_loss: float = 0.0  # frames dropped on the line itself (TCP retransmits them)
    cpu_scale: float = 1.0
    scenario: str = "random_1"
    seed: int = 0
    limit_time: float | None = None
    keep_order: bool = False
    crossings: int = CROSSINGS  # what the prediction assumes a radio frame crosses
    radio_path: str = "router"  # router: every radio frame via the router; session: swarm host
    extra: tuple[str, ...] = field(default=())  # further `swarm run` options for both runs
    nice: int = 0  # the niceness of the swarm's processes in both runs (negative: first)

    def niced(self, cmd: list[str]) -> list[str]:
        """``cmd`` at this case's niceness."""
        return ["nice", "-n", str(self.nice), *cmd] if self.nice else cmd

    def run_args(self) -> list[str]:
        args = [self.scenario, "--seed", str(self.seed), "--agent-cpu-scale",
                str(self.cpu_scale), "--quiet", *self.extra]
        if self.limit_time is not None:
            args += ["--limit-time", str(self.limit_time)]
        if self.loss:
            args += ["--loss", str(self.loss)]
        return args

    def emulated_hop(self) -> tuple[float, float]:
        """``(--latency-ms, --jitter-ms)`` of the prediction: ``crossings`` crossings of
        the line, each ``U[D - J, D + J]``, as one ``latency + U[0, jitter]``."""
        k = self.crossings
        return k * (self.delay_ms - self.jitter_ms), k * 2 * self.jitter_ms


class RunFailed(RuntimeError):
    """A run did not finish (the message carries the tail of its log)."""


def _result(out: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((out / "result.json").read_text())
    return doc


def predict(case: Case, tmp: Path) -> dict[str, Any]:
    """The loopback run whose critical path is the prediction (its ``result.json``)."""
    lat, jit = case.emulated_hop()
    out = tmp / f"predicted-x{case.crossings}"
    cmd = [*case.niced(SWARM), "run", *case.run_args(), "--transport", "zenoh", "--processes",
           str(case.processes), "--latency-ms", f"{lat:g}", "--jitter-ms", f"{jit:g}",
           "--out", str(out)]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=3600)
    if r.returncode != 0:
        raise RunFailed(f"the loopback run failed ({r.returncode}): {r.stderr[-1500:]}")
    return _result(out)


def _host_cmd(case: Case) -> list[str]:
    """``swarm host``, or the host that sends even its own agents' frames via the router."""
    if case.radio_path == "session":
        return [*SWARM, "host"]
    return [sys.executable, "-m", "bench.radio_host"]


def _wait_listening(net: DelayNet, node: str, port: int, proc: subprocess.Popen[Any],
                    timeout_s: float = 300.0) -> None:
    """Until something listens on TCP ``port`` in ``node``'s namespace (its
    ``/proc/net/tcp``), as long as ``proc`` lives; a loaded machine may take long to
    start Python."""
    want = f":{port:04X} 00000000:0000 0A"  # local port, no remote, state LISTEN
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        tcp = subprocess.run(["ip", "netns", "exec", net.ns(node), "cat", "/proc/net/tcp"],
                             capture_output=True, text=True, timeout=30).stdout
        if want in tcp:
            return
        time.sleep(0.1)
    if proc.poll() is None:
        raise RunFailed(f"nothing listens on port {port} in {node} after {timeout_s:g} s")


def measure(case: Case, tmp: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run over the delay line: its ``result.json`` and the line's own counters."""
    hosts = [f"h{i + 1}" for i in range(case.processes)]
    key, out = tmp / "run.key", tmp / "measured"
    key.write_text(secrets.token_hex(32) + "\n")
    key.chmod(0o600)
    run_id = f"rd{secrets.token_hex(4)}"
    with DelayNet(["w", *hosts], case.delay_ms, jitter_ms=case.jitter_ms,
                  loss=case.line_loss, seed=case.seed, keep_order=case.keep_order) as net:
        endpoint = f"tcp/{net.ip('w')}:{PORT}"
        log = tmp / "world.log"
        logs = [log, *(tmp / f"{h}.log" for h in hosts)]
        with contextlib.ExitStack() as files:
            err = [files.enter_context(f.open("w")) for f in logs]
            world = net.popen("w", [*case.niced(SWARM), "run", *case.run_args(), "--transport", "zenoh",
                                    "--listen", endpoint, "--remote-hosts",
                                    str(case.processes), "--key-file", str(key), "--run-id",
                                    run_id, "--out", str(out)],
                              cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err[0])
            _wait_listening(net, "w", PORT, world)  # hosts give up on a router not there
            procs = [net.popen(h, [*case.niced(_host_cmd(case)), "--connect", endpoint, "--run-id",
                                   run_id, "--key-file", str(key), "--name", h],
                               cwd=ROOT, stdout=subprocess.DEVNULL, stderr=e)
                     for h, e in zip(hosts, err[1:], strict=True)]
            net.stats()  # from here on the counters are the run's
            rc = world.wait(timeout=3600)
            if rc in (128 + signal.SIGINT, 128 + signal.SIGTERM):
                # the world says it was interrupted (a Ctrl-C reaches the whole process
                # group): so is this bench, whether or not its own copy of the signal got
                # here first; the line and everything on it are removed on the way out
                raise KeyboardInterrupt
        line = net.stats()
        for p in procs:
            try:
                p.wait(timeout=30)  # the world's stop ends them
            except subprocess.TimeoutExpired:
                p.terminate()
        if net.warnings:
            line["warnings"] = net.warnings
    if rc != 0:
        tails = "; ".join(f"{f.stem}: {f.read_text().strip()[-600:]}" for f in logs
                          if f.read_text().strip())
        raise RunFailed(f"the run over the delay line failed ({rc}): {tails}")
    return _result(out), line


@dataclass(frozen=True)
class Row:
    """One epoch with agents (milliseconds)."""

    epoch: int
    agents: int
    phases: int
    critical_ms: float  # the loopback run's critical path
    predicted_ms: float  # critical_ms + the control plane
    emulator_ms: float  # the loopback run's own wall + the control plane
    measured_ms: float  # the world's wall over the delay line

    @property
    def ratio(self) -> float:
        return self.measured_ms / self.predicted_ms

    @property
    def ratio_emulator(self) -> float:
        return self.measured_ms / self.emulator_ms


@dataclass
class Comparison:
    """The per-epoch rows of one case, and what held in both runs."""

    rows: list[Row]
    control_ms: float
    same_digest: bool
    timeouts: tuple[int, int]  # phase timeouts: measured run, predicted run

    def ratios(self) -> np.ndarray:
        return np.array([r.ratio for r in self.rows])

    def summary(self) -> tuple[float, float, float]:
        """Median, p10 and p90 of measured / predicted over the epochs."""
        r = self.ratios()
        return (float(np.median(r)), float(np.percentile(r, 10)), float(np.percentile(r, 90)))

    def excess_per_phase_ms(self) -> float:
        """Median over the epochs of (measured - predicted) / phases: what each phase
        costs beyond the prediction (NaN without an epoch of 10 phases or more)."""
        xs = [(r.measured_ms - r.predicted_ms) / r.phases for r in self.rows if r.phases >= 10]
        return float(np.median(xs)) if xs else float("nan")

    def worst(self) -> Row:
        return max(self.rows, key=lambda r: abs(np.log(r.ratio)))


def compare(case: Case, measured: dict[str, Any], predicted: dict[str, Any]) -> Comparison:
    floor_s = float(predicted["decision"]["floor_one_way_s"])
    control_ms = CONTROL_CROSSINGS * (case.delay_ms + floor_s * 1e3)
    rows = []
    pred = {e["epoch"]: e for e in predicted["epochs"]}
    for e in measured["epochs"]:
        p = pred.get(e["epoch"])
        if p is None or not e["agents"]:
            continue
        crit = float(p["critical_s"]) * 1e3
        rows.append(Row(int(e["epoch"]), int(e["agents"]), int(e["phases"]), crit,
                        crit + control_ms, float(p["wall_s"]) * 1e3 + control_ms,
                        float(e["wall_s"]) * 1e3))
    if not rows:
        raise RunFailed("no epoch with agents to compare (a longer --limit-time?)")
    return Comparison(rows, control_ms,
                      measured["schedule_digest"] == predicted["schedule_digest"],
                      (int(measured["phase_timeouts"]), int(predicted["phase_timeouts"])))


def describe(case: Case) -> str:
    parts = [f"D = {case.delay_ms:g} ms"]
    if case.jitter_ms:
        parts.append(f"jitter U[{case.delay_ms - case.jitter_ms:g}, "
                     f"{case.delay_ms + case.jitter_ms:g}] ms"
                     + (" (order kept)" if case.keep_order else ""))
    if case.line_loss:
        parts.append(f"line loss {case.line_loss:.0%}")
    if case.loss:
        parts.append(f"radio loss {case.loss:.0%}")
    parts += [f"{case.processes} hosts", f"--agent-cpu-scale {case.cpu_scale:g}",
              f"radio path {case.radio_path}", f"{case.scenario} seed {case.seed}"]
    if case.limit_time is not None:
        parts.append(f"--limit-time {case.limit_time:g}")
    if case.nice:
        parts.append(f"nice {case.nice}")
    return ", ".join(parts)


def report(case: Case, cmp: Comparison, line: dict[str, Any] | None = None) -> None:
    lat, jit = case.emulated_hop()
    print(f"{describe(case)}; prediction: --latency-ms {lat:g} --jitter-ms {jit:g} "
          f"({case.crossings} crossings), control plane {cmp.control_ms:.1f} ms per epoch")
    print(f"{'epoch':>5} {'agents':>6} {'phases':>6} {'critical':>9} {'predicted':>9} "
          f"{'emulator':>9} {'measured':>9} {'ratio':>6} {'vs emulator':>11}   (ms)")
    for r in cmp.rows:
        print(f"{r.epoch:>5} {r.agents:>6} {r.phases:>6} {r.critical_ms:>9.1f} "
              f"{r.predicted_ms:>9.1f} {r.emulator_ms:>9.1f} {r.measured_ms:>9.1f} "
              f"{r.ratio:>6.3f} {r.ratio_emulator:>11.3f}")
    emu = np.array([r.ratio_emulator for r in cmp.rows])
    print(f"schedule digest {'the same in both runs' if cmp.same_digest else 'DIFFERS'}; "
          f"phase timeouts measured {cmp.timeouts[0]}, predicted {cmp.timeouts[1]}; "
          f"measured / emulator wall: median {np.median(emu):.3f} "
          f"(p10 {np.percentile(emu, 10):.3f}, p90 {np.percentile(emu, 90):.3f})")
    if line is not None:
        print(f"the line: {line['frames_out']} frames out, late p99 {line['late_us_p99']:.0f} us "
              f"max {line['late_us_max']:.0f} us, lost {line['lost']}, queue full "
              f"{line['queue_full']}, real-time {'yes' if line['realtime'] else 'NO'}")
    print(f"beyond the prediction per phase (epochs of 10 phases or more): median "
          f"{cmp.excess_per_phase_ms():.2f} ms")
    w = cmp.worst()
    print(f"worst epoch {w.epoch}: ratio {w.ratio:.3f} ({w.phases} phases, measured "
          f"{w.measured_ms:.1f} ms, predicted {w.predicted_ms:.1f} ms)")
    med, p10, p90 = cmp.summary()
    print(f"median ratio {med:.3f} (p10 {p10:.3f}, p90 {p90:.3f})", flush=True)


def run_case(case: Case, *, wrong_crossings: int | None = None) -> list[Comparison]:
    """Measure once, predict (and, with ``wrong_crossings``, predict wrongly); report."""
    with tempfile.TemporaryDirectory(prefix="swarm-real-delay-") as d:
        tmp = Path(d)
        t0 = time.monotonic()
        predicted = predict(case, tmp)
        measured, line = measure(case, tmp)
        out = [compare(case, measured, predicted)]
        report(case, out[0], line)
        if wrong_crossings is not None:
            bad = replace(case, crossings=wrong_crossings)
            out.append(compare(bad, measured, predict(bad, tmp)))
            print()
            report(bad, out[1])
        print(f"({time.monotonic() - t0:.0f} s, load {os.getloadavg()[0]:.2f})")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--delay-ms", type=float, default=20.0, help="one-way delay D per crossing")
    ap.add_argument("--processes", type=int, default=2, help="agent hosts, one namespace each")
    ap.add_argument("--jitter-ms", type=float, default=0.0,
                    help="the line's jitter J: U[D - J, D + J] per crossing")
    ap.add_argument("--keep-order", action="store_true", help="a jittered line does not reorder")
    ap.add_argument("--loss", type=float, default=0.0, help="the emulator's radio loss")
    ap.add_argument("--line-loss", type=float, default=0.0, help="frames the line drops")
    ap.add_argument("--agent-cpu-scale", type=float, default=1.0)
    ap.add_argument("--scenario", default="random_1")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit-time", type=float, default=None)
    ap.add_argument("--radio-path", choices=("router", "session"), default="router",
                    help="router (default): every radio frame goes via the router, even "
                         "between agents of one host; session: `swarm host` (frames between "
                         "agents of one host stay in its session)")
    ap.add_argument("--nice", type=int, default=0, metavar="N",
                    help="start the world and the hosts of both runs at niceness N (-20 to "
                         "19; negative needs root: they take a core before other jobs)")
    ap.add_argument("--wrong-crossings", type=int, default=None,
                    help="also predict as if a host-to-host frame crossed K times")
    a = ap.parse_args()
    problems = [
        (a.delay_ms < 0, f"--delay-ms must be >= 0, not {a.delay_ms}"),
        (not 0 <= a.jitter_ms <= a.delay_ms, f"--jitter-ms must be in [0, D], not {a.jitter_ms}"),
        (not 1 <= a.processes <= 8, f"--processes must be 1-8, not {a.processes}"),
        (not 0 <= a.loss < 1, f"--loss must be in [0, 1), not {a.loss}"),
        (not 0 <= a.line_loss < 1, f"--line-loss must be in [0, 1), not {a.line_loss}"),
        (a.agent_cpu_scale < 0, f"--agent-cpu-scale must be >= 0, not {a.agent_cpu_scale}"),
        (not -20 <= a.nice <= 19, f"--nice must be -20 to 19, not {a.nice}"),
        (a.wrong_crossings is not None and a.wrong_crossings < 0,
         f"--wrong-crossings must be >= 0, not {a.wrong_crossings}"),
    ]
    for bad, msg in problems:
        if bad:
            print(f"bench.real_delay: {msg}", file=sys.stderr)
            sys.exit(2)
    why = unavailable()
    if why is not None:
        print(f"bench.real_delay: {why}", file=sys.stderr)
        sys.exit(2)
    case = Case(delay_ms=a.delay_ms, processes=a.processes, jitter_ms=a.jitter_ms,
                loss=a.loss, line_loss=a.line_loss, cpu_scale=a.agent_cpu_scale,
                scenario=a.scenario, seed=a.seed, limit_time=a.limit_time,
                keep_order=a.keep_order, radio_path=a.radio_path, nice=a.nice)
    # Ctrl-C stops the bench (and the line is removed) even if whoever started it had
    # SIGINT ignored or blocked, which this process would have inherited
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} "
          f"{os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}", flush=True)
    try:
        with exit_on_signals():
            run_case(case, wrong_crossings=a.wrong_crossings)
    except (DelayLineError, RunFailed) as err:
        print(f"bench.real_delay: {err}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("bench.real_delay: interrupted (what it made is removed)", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
