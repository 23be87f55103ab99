"""Ctrl-C and SIGTERM of `swarm run` and `swarm compare`, to the main process or to the
whole process group, at any moment (the imports, the hosts joining, mid-run, right after
the last epoch): one line on standard error, exit 130 / 143, no process left in the
group, no partial file, and nothing lost: the epochs done are in result.json, marked
interrupted, and `--resume` continues them to the uninterrupted digest. A finished
`--processes` run leaves nothing running either, nor does a kill -9 of a compare.

Each test starts the command in its own process group and waits for a marker on its
output (a progress line, a finished run's file) before signalling: no sleeps.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers import REPO_ROOT
from tests.terminal import read_until, start
from tools.outputs.result_schema import RunResult

pytestmark = pytest.mark.slow

SWARM = [sys.executable, "-c", "import sys; from tools.commands.cli import main; sys.exit(main())"]
ROOT = REPO_ROOT
DEADLINE_S = 120.0  # a safety net only: every wait below ends on an event


def _start(*args: str) -> subprocess.Popen[bytes]:
    return start(*args, command=SWARM)


def _read_until(p: subprocess.Popen[bytes], marker: bytes) -> bytes:
    """Standard error up to and including the first chunk that contains ``marker``."""
    return read_until(p, marker, DEADLINE_S)


def _finish(p: subprocess.Popen[bytes]) -> tuple[int, list[str]]:
    """Wait for the process; its exit code and the rest of standard error, progress lines
    (printed before the signal landed) left out."""
    try:
        _out, err = p.communicate(timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        # stuck: which processes are left, and (faulthandler, tests/terminal.py) where
        # each one's threads stand, then the group ended
        ps = subprocess.run(["ps", "-o", "pid,ppid,stat,wchan:24,cmd", "-g", str(p.pid)],
                            capture_output=True, text=True).stdout
        os.killpg(p.pid, signal.SIGABRT)
        try:
            _out, err = p.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            _out, err = p.communicate()
        pytest.fail(f"no exit within {DEADLINE_S} s; the group:\n{ps}\nits stacks "
                    f"(SIGABRT):\n{err.decode(errors='replace')[-8000:]}")
    lines = [ln for ln in err.decode().replace("\r", "\n").splitlines()
             if ln.strip() and not ln.startswith(("  epoch", "runs: ", "bounds: "))]
    return p.returncode, lines


def _signal_and_finish(p: subprocess.Popen[bytes], sig: signal.Signals, whole_group: bool
                       ) -> tuple[int, list[str]]:
    """``sig`` to the process group (a terminal's Ctrl-C) or to the main process alone (what
    ``timeout`` or a job scheduler sends), then :func:`_finish`."""
    if whole_group:
        os.killpg(p.pid, sig)
    else:
        os.kill(p.pid, sig)
    return _finish(p)


def _group_is_empty(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)  # also finds zombies: they are still in the group
    except ProcessLookupError:
        return True
    return False


def _no_partial_files(out: Path) -> None:
    if not out.exists():
        return
    names = sorted(p.name for p in out.rglob("*") if p.is_file())
    assert not [n for n in names if n.endswith(".tmp")], names
    # a run folder has all of its files or none
    for d in {p.parent for p in out.rglob("*") if p.is_file()}:
        files = {p.name for p in d.iterdir() if p.is_file()}
        if files & {"result.json", "trajectory.csv", "scenario.json"}:
            assert {"result.json", "trajectory.csv", "scenario.json"} <= files, (d, files)


EXPECT = {signal.SIGINT: (130, "swarm: interrupted (SIGINT)"),
          signal.SIGTERM: (143, "swarm: terminated (SIGTERM)")}


@pytest.mark.parametrize(("transport", "sig", "whole_group"), [
    (["--transport", "memory"], signal.SIGINT, False),
    (["--transport", "memory"], signal.SIGTERM, True),
    (["--transport", "zenoh"], signal.SIGINT, True),
    (["--transport", "zenoh"], signal.SIGTERM, False),
    (["--transport", "zenoh", "--processes", "2"], signal.SIGINT, True),
    (["--transport", "zenoh", "--processes", "2"], signal.SIGTERM, True),
])
def test_an_interrupted_run_prints_one_line_and_leaves_nothing(
        tmp_path: Path, transport: list[str], sig: signal.Signals, whole_group: bool) -> None:
    out = tmp_path / "out"
    p = _start("run", "random_1", *transport, "--out", str(out))
    _read_until(p, b"epoch   2/")
    code, lines = _signal_and_finish(p, sig, whole_group)
    assert code == EXPECT[sig][0] and len(lines) == 1, (code, lines)
    assert lines[0].startswith(EXPECT[sig][1] + "; kept the epochs done in "), lines
    assert _group_is_empty(p.pid)
    # nothing lost: the epochs done are a valid result, marked interrupted
    doc = RunResult.model_validate_json((out / "result.json").read_text())
    assert doc.status == "interrupted" and doc.epochs_done >= 2
    assert doc.epochs_done == len(doc.epochs) < doc.epochs_total == 36
    _no_partial_files(out)


def _digest(out: Path) -> str:
    return str(json.loads((out / "result.json").read_text())["schedule_digest"])


@pytest.mark.parametrize("transport", [["--transport", "memory"],
                                       ["--processes", "2", "--latency-ms", "20"]])
def test_an_interrupted_run_resumes_to_the_uninterrupted_digest(tmp_path: Path,
                                                                transport: list[str]) -> None:
    args = ["run", "random_1", "--limit-time", "60", *transport]
    # the uninterrupted digest (every runtime has the same one: test_runtime_equivalence)
    whole = subprocess.run([*SWARM, "run", "random_1", "--limit-time", "60", "--transport",
                            "memory", "--quiet", "--out", str(tmp_path / "whole")],
                           capture_output=True, text=True, timeout=DEADLINE_S, cwd=ROOT)
    assert whole.returncode == 0, whole.stderr
    out = tmp_path / "cut"
    p = _start(*args, "--out", str(out))
    _read_until(p, b"epoch   4/")
    os.killpg(p.pid, signal.SIGINT)
    code, _lines = _finish(p)
    assert code == 130 and _group_is_empty(p.pid)
    doc = json.loads((out / "result.json").read_text())
    assert doc["status"] == "interrupted" and 4 <= doc["epochs_done"] < 12
    again = subprocess.run([*SWARM, *args, "--quiet", "--resume", "--out", str(out)],
                           capture_output=True, text=True, timeout=DEADLINE_S, cwd=ROOT)
    assert again.returncode == 0, again.stderr
    assert f"resuming after epoch {doc['epochs_done']}" in again.stderr
    done = json.loads((out / "result.json").read_text())
    assert done["status"] == "complete" and "resume" not in done
    assert _digest(out) == _digest(tmp_path / "whole")
    # a complete run is not run again; another setting is refused, naming the file
    same = subprocess.run([*SWARM, *args, "--quiet", "--resume", "--out", str(out)],
                          capture_output=True, text=True, timeout=DEADLINE_S, cwd=ROOT)
    assert same.returncode == 0 and "nothing to resume" in same.stdout


def test_an_interrupt_before_a_run_wrote_anything_does_not_claim_an_earlier_result(
        tmp_path: Path) -> None:
    # the folder holds an earlier, complete run; this one is stopped while it waits for a
    # host, before it has written anything: the line must not say "the run had finished"
    out = tmp_path / "run"
    first = subprocess.run([*SWARM, "run", "random_10", "--limit-time", "10", "--quiet",
                            "--out", str(out)], capture_output=True, text=True,
                           timeout=DEADLINE_S, cwd=ROOT)
    assert first.returncode == 0, first.stderr
    before = (out / "result.json").read_bytes()
    p = _start("run", "random_10", "--limit-time", "10", "--transport", "zenoh",
               "--remote-hosts", "1", "--out", str(out))
    _read_until(p, b"swarm run random_10")
    code, lines = _signal_and_finish(p, signal.SIGTERM, whole_group=False)
    assert code == 143 and lines == ["swarm: terminated (SIGTERM)"], lines
    assert (out / "result.json").read_bytes() == before and _group_is_empty(p.pid)


def test_resume_refuses_another_setting(tmp_path: Path) -> None:
    out = tmp_path / "cut"
    p = _start("run", "random_1", "--transport", "memory", "--out", str(out))
    _read_until(p, b"epoch   2/")
    os.kill(p.pid, signal.SIGTERM)
    assert _finish(p)[0] == 143
    other = subprocess.run([*SWARM, "run", "random_1", "--transport", "memory", "--seed", "1",
                            "--resume", "--out", str(out)], capture_output=True, text=True,
                           timeout=DEADLINE_S, cwd=ROOT)
    assert other.returncode == 2
    assert other.stderr.strip().splitlines()[-1].startswith(
        f"swarm: error: {out / 'result.json'}: the interrupted run there is another setting")


@pytest.mark.parametrize(("sig", "marker", "procs"), [
    (signal.SIGINT, b"swarm run random_1", "2"),  # start-up: imports done, hosts spawning
    (signal.SIGTERM, b"swarm run random_1", "2"),
    # the hosts joining (the warning comes just before they are spawned): it used to add
    # "Task exception was never retrieved" and two tracebacks, and wait 5 s per host
    (signal.SIGINT, b"the hosts will share them", "4"),
    (signal.SIGTERM, b"the hosts will share them", "4"),
    (signal.SIGTERM, b"epoch   4/4", "2"),  # right after the last epoch (it used to hang)
    (signal.SIGINT, b"epoch   4/4", "2"),
])
def test_a_signal_at_any_moment_of_a_multi_process_run_ends_it_quickly(
        tmp_path: Path, sig: signal.Signals, marker: bytes, procs: str) -> None:
    if procs == "4" and (os.cpu_count() or 1) >= 4:
        pytest.skip("the marker is the more-processes-than-cores warning")
    p = _start("run", "random_1", "--processes", procs, "--limit-time", "20", "--out",
               str(tmp_path))
    _read_until(p, marker)
    t = time.monotonic()
    os.killpg(p.pid, sig)
    code, lines = _finish(p)
    took = time.monotonic() - t
    finished = (tmp_path / "result.json").is_file() and json.loads(
        (tmp_path / "result.json").read_text()).get("status") == "complete"
    if not (code == 0 and finished and marker == b"epoch   4/4"):
        # (after the last epoch the signal may land once the run has written its results
        # and is leaving: then it ends as a finished run, which is as good)
        assert code == EXPECT[sig][0] and len(lines) == 1 and lines[0].startswith(
            EXPECT[sig][1]), f"exit {code}, stderr:\n" + "\n".join(lines)  # (whole: a
        # traceback here once, in CI, cut short by the tuple's repr)
    assert took < 15.0, took
    assert _group_is_empty(p.pid)
    _no_partial_files(tmp_path)


def test_a_signal_during_the_imports_prints_one_line(tmp_path: Path) -> None:
    # the first bytes the interpreter writes are the header line; before that the
    # imports are running: a signal then must not print a KeyboardInterrupt traceback
    for sig in (signal.SIGINT, signal.SIGTERM):
        p = start("run", "random_1", "--transport", "memory", "--out", str(tmp_path))
        os.killpg(p.pid, sig)  # at once: somewhere in start-up, most likely the imports
        code, lines = _finish(p)
        # (-sig: it landed before the interpreter had set any handler: no output at all)
        assert code in (EXPECT[sig][0], -sig), (code, lines)
        assert lines == ([EXPECT[sig][1]] if code > 0 else []), lines
        assert _group_is_empty(p.pid)


def test_kill_9_of_a_compare_leaves_no_worker(tmp_path: Path) -> None:
    # SIGKILL reaches no handler: the workers must die with their parent by themselves
    p = _start("compare", "--algos", "hoas-paln", "--scenarios", "random_10", "--seeds", "0-3",
               "--jobs", "2", "--out", str(tmp_path))
    _read_until(p, b"runs:")
    end = time.monotonic() + DEADLINE_S
    while time.monotonic() < end:  # until both workers (and the resource tracker) are up
        kids = subprocess.run(["pgrep", "-g", str(p.pid)], capture_output=True,
                              text=True).stdout.split()
        if len(kids) >= 4:
            break
        time.sleep(0.05)
    assert len(kids) >= 4, kids  # main, resource tracker, two workers
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=DEADLINE_S)
    end = time.monotonic() + 10.0
    while not _group_is_empty(p.pid) and time.monotonic() < end:
        time.sleep(0.05)  # polling for the kernel to reap them, with a deadline
    assert _group_is_empty(p.pid), subprocess.run(["ps", "-o", "pid,ppid,stat,cmd", "-g",
                                                   str(p.pid)], capture_output=True,
                                                  text=True).stdout


def _solver_children(parent: int) -> list[int]:
    """The worker processes ``parent`` started (spawned; its resource tracker aside)."""
    kids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == parent and b"spawn_main" in cmd:
            kids.append(int(d.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_kill_9_of_a_compare_solving_bounds_leaves_no_solver(tmp_path: Path) -> None:
    # SIGKILL reaches no handler: the solvers must die with their parent by themselves
    # (PR_SET_PDEATHSIG), or each holds a core for up to a minute for nobody
    p = _start("compare", "--algos", "greedy", "--scenarios", "random_1", "--seeds", "0-1",
               "--limit-time", "150", "--bound", "solve",  # not in the shipped tables: solved
               "--jobs", "2", "--out", str(tmp_path))
    _read_until(p, b"bounds:")
    end = time.monotonic() + DEADLINE_S
    kids = _solver_children(p.pid)
    while not kids and time.monotonic() < end:
        time.sleep(0.05)  # polling for the first solver to start, with a deadline
        kids = _solver_children(p.pid)
    assert kids
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=DEADLINE_S)
    end = time.monotonic() + 10.0
    while any(_alive(k) for k in kids) and time.monotonic() < end:
        time.sleep(0.05)  # polling for the kernel to end them, with a deadline
    assert not [k for k in kids if _alive(k)]


def test_a_finished_multi_process_run_leaves_no_process_in_its_group(tmp_path: Path) -> None:
    p = _start("run", "random_1", "--processes", "2", "--limit-time", "20", "--quiet",
               "--out", str(tmp_path))
    _out, err = p.communicate(timeout=DEADLINE_S)
    assert p.returncode == 0, err.decode()[-2000:]
    # the resource tracker multiprocessing starts, and the hosts, are reaped before exit
    assert _group_is_empty(p.pid)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_compare_keeps_every_finished_run(tmp_path: Path,
                                                        sig: signal.Signals) -> None:
    # greedy runs end first; the hoas-paln ones are still running when the signal lands
    args = ("compare", "--algos", "greedy,hoas-paln", "--scenarios", "random_10", "--seeds",
            "0-1", "--jobs", "2", "--limit-time", "30", "--out", str(tmp_path))
    p = _start(*args)
    _read_until(p, b"1/4")  # the progress bar: one run finished and written
    os.killpg(p.pid, sig)
    code, lines = _finish(p)
    assert (code, lines) == (EXPECT[sig][0], [EXPECT[sig][1]])
    assert _group_is_empty(p.pid)
    _no_partial_files(tmp_path)
    kept = len(list(tmp_path.rglob("result.json")))
    assert kept >= 1
    again = subprocess.run([*SWARM, *args, "--quiet"], capture_output=True, text=True,
                           timeout=DEADLINE_S, cwd=REPO_ROOT)
    assert again.returncode == 0, again.stderr
    assert f"4/4 runs ({kept} resumed)" in again.stdout


@pytest.mark.parametrize(("sig", "to_group"), [(signal.SIGINT, True), (signal.SIGTERM, True),
                                               (signal.SIGTERM, False)])
def test_a_compare_interrupted_while_it_solves_bounds_stops_at_once(
        tmp_path: Path, sig: signal.Signals, to_group: bool) -> None:
    # the runs are quick; the two bounds (Random_1, one per seed) take seconds each, in
    # two worker processes. A signal to the main process alone (what `timeout` or a job
    # scheduler sends) must stop them as a terminal's Ctrl-C to the group does.
    args = ("compare", "--algos", "greedy", "--scenarios", "random_1", "--seeds", "0-1",
            "--limit-time", "150", "--bound", "solve",  # not in the shipped tables: solved
            "--jobs", "2", "--out", str(tmp_path))
    p = _start(*args)
    _read_until(p, b"bounds:")
    code, lines = _signal_and_finish(p, sig, to_group)
    assert (code, lines) == (EXPECT[sig][0], [EXPECT[sig][1]])
    assert _group_is_empty(p.pid), subprocess.run(["ps", "-o", "pid,stat,cmd", "-g", str(p.pid)],
                                                  capture_output=True, text=True).stdout
    _no_partial_files(tmp_path)
    assert len(list(tmp_path.rglob("result.json"))) == 2  # the runs were all kept
    if (tmp_path / "bounds.json").exists():  # written whole, after each solve
        json.loads((tmp_path / "bounds.json").read_text())


def test_an_experiment_interrupted_in_its_second_group_keeps_the_first_and_ends_its_pool(
        tmp_path: Path) -> None:
    """``experiment all`` runs every group in one pool of workers: a Ctrl-C in the second
    group ends that pool (no process left), writes nothing half, and the first group's
    runs are all there for the next command to resume."""
    args = ("experiment", "all", "--quick", "--limit-time", "10", "--bound", "off",
            "--out", str(tmp_path))
    p = _start(*args)
    _read_until(p, b"limit:")  # the second group's progress bar: the first is written
    os.killpg(p.pid, signal.SIGINT)
    code, lines = _finish(p)
    lines = [ln for ln in lines if not ln.startswith(("interval:", "limit:"))]
    assert (code, lines) == (130, ["swarm: interrupted (SIGINT)"])
    assert _group_is_empty(p.pid)
    _no_partial_files(tmp_path)
    first = ("experiment", "interval", *args[2:], "--quiet")  # the first group, again
    again = subprocess.run([*SWARM, *first], capture_output=True, text=True,
                           timeout=DEADLINE_S, cwd=REPO_ROOT)
    assert again.returncode == 0, again.stderr[-2000:]
    assert again.stdout.startswith("27/27 runs (27 resumed"), again.stdout
