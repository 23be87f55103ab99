"""The critical path against a real delayed network (``bench.real_delay``): the world and
two agent hosts in network namespaces joined by the delay line at D = 20 ms, the
emulator's latency 0, each epoch's wall against the loopback run's critical path (hop
``--latency-ms 40``: two crossings) plus the control plane's four crossings. The median
ratio must lie within ``TOLERANCE``; a prediction with a wrong clock (the line counted
once, or twice too often) must fall outside it. Nothing of the line may be left, also
after a Ctrl-C.

Needs root, /dev/net/tun, iproute2 and a C compiler; skipped, with the reason, otherwise.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from bench.delayline import PREFIX, unavailable
from bench.real_delay import Case, compare, measure, predict

ROOT = Path(__file__).resolve().parents[3]

_why = unavailable()
#: (one xdist group: over two test processes, the namespace tests run in one, in turn)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("netns"),
              pytest.mark.skipif(_why is not None, reason=_why or "")]

#: epochs 1-4 of the default scenario (3, 3, 7 and 14 agents; 3, 7, 59 and 101 phases);
#: CPU scale 0, so that the prediction is the messaging chain alone, exactly reproducible
CASE = Case(delay_ms=20.0, processes=2, cpu_scale=0.0, limit_time=25.0)
#: measured medians 1.05 at load 4-7 on 2 cores and 1.28 at load 27 (the hosts' own work
#: per phase, which the clock leaves out, grows with the load: the ratio only rises);
#: the wrong clocks give 0.56-0.67 (the line counted twice too often) and 1.85-2.1
#: (once), so the band sits between them, wider above than below
TOLERANCE = (0.8, 1.5)


def _left(tag: str) -> list[str]:
    """Namespaces named ``tag``..., and any process of a delay line or of a run over one
    (the switch's temporary binary, the bench's hosts, runs with the bench's run ids)."""
    ns = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    left = [n for n in ns.split() if n.startswith(tag)]
    ps = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return left + [ln.strip() for ln in ps.splitlines()
                   if "swarm-delayline-" in ln or "bench.radio_host" in ln
                   or " --run-id rd" in ln]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], dict[str, Any],
                                                            dict[str, Any], Path]:
    tmp = tmp_path_factory.mktemp("real-delay")
    measured, line = measure(CASE, tmp)
    assert _left(f"{PREFIX}{os.getpid()}-") == []  # the line is gone once the run is over
    return measured, line, predict(CASE, tmp), tmp


def test_the_critical_path_predicts_each_epochs_wall_over_a_20_ms_line(
        runs: tuple[dict[str, Any], dict[str, Any], dict[str, Any], Path]) -> None:
    measured, line, predicted, _tmp = runs
    cmp = compare(CASE, measured, predicted)
    assert cmp.same_digest and cmp.timeouts == (0, 0)
    assert [r.epoch for r in cmp.rows] == [1, 2, 3, 4]
    assert line["frames_out"] > 1000 and line["queue_full"] == 0 and line["lost"] == 0
    med, _p10, _p90 = cmp.summary()
    lo, hi = TOLERANCE
    assert lo <= med <= hi, [(r.epoch, round(r.ratio, 3)) for r in cmp.rows]


@pytest.mark.parametrize("crossings", [1, 4], ids=["line-once", "line-twice-too-often"])
def test_a_prediction_with_a_wrong_clock_is_caught(
        runs: tuple[dict[str, Any], dict[str, Any], dict[str, Any], Path],
        crossings: int) -> None:
    measured, _line, _predicted, tmp = runs
    wrong = replace(CASE, crossings=crossings)
    cmp = compare(wrong, measured, predict(wrong, tmp))
    assert cmp.same_digest  # the same negotiation: only the clock is wrong
    med, _p10, _p90 = cmp.summary()
    lo, hi = TOLERANCE
    assert not lo <= med <= hi, [(r.epoch, round(r.ratio, 3)) for r in cmp.rows]


def test_ctrl_c_leaves_no_namespace_tap_or_process() -> None:
    bench = subprocess.Popen(
        [sys.executable, "-m", "bench.real_delay", "--limit-time", "25", "--agent-cpu-scale",
         "0"], cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True)
    tag = f"{PREFIX}{bench.pid}-"
    try:
        deadline = time.monotonic() + 120
        while True:  # until the swarm runs inside the namespaces (a poll with a deadline)
            names = [n for n in _left(tag) if n.startswith(tag)]
            pids = [subprocess.run(["ip", "netns", "pids", n], capture_output=True,
                                   text=True).stdout.split() for n in names]
            if len(names) == 3 and all(pids):
                break
            assert bench.poll() is None and time.monotonic() < deadline, "the bench never ran"
            time.sleep(0.2)
        os.killpg(bench.pid, signal.SIGINT)  # what a Ctrl-C in its terminal does
        _out, err = bench.communicate(timeout=120)
    finally:
        if bench.poll() is None:
            bench.kill()
    assert bench.returncode == 130, err[-1500:]
    assert "interrupted" in err and "Traceback" not in err
    assert _left(tag) == []
    links = subprocess.run(["ip", "-o", "link"], capture_output=True, text=True).stdout
    assert " dl0" not in links
