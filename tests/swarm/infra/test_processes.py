"""The one way child processes are started and ended (swarm.infra.processes): a pool's
answers come back keyed, a failed or dead call fails alone, an interrupt ends the workers
as the pool says, a signal that comes while a child starts is held, not lost, and every
child is reaped."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any

import pytest

from swarm.infra import interrupts, processes
from swarm.infra.processes import Workers


def _square(x: int) -> int:
    if x == 3:
        raise ValueError("three is refused")
    return x * x


def _die(x: int) -> int:
    if x == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def _wait_for(path: str) -> None:
    """No path: return at once; else mark that the call began (a file), then sit in it
    until ended from outside."""
    if not path:
        return
    Path(path).write_text(str(os.getpid()))
    while True:
        time.sleep(0.05)  # a call that runs until its process is ended


def _sigint_ignored() -> bool:
    return signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_one_job_runs_the_calls_here_with_the_same_answers() -> None:
    with Workers(1) as pool:
        got = list(pool.map(_square, ((x, (x,)) for x in range(5))))
    assert got == [(0, 0, None), (1, 1, None), (2, 4, None),
                   (3, None, "ValueError: three is refused"), (4, 16, None)]
    assert not multiprocessing.active_children()


def test_a_signal_while_a_child_starts_is_held_then_raised() -> None:
    for sig, kind in ((signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, interrupts.Terminated)):
        started: list[int] = []
        with interrupts.installed(), pytest.raises(kind), processes._signals_held():
            os.kill(os.getpid(), sig)  # lands "while the child starts"
            started.append(1)  # (nothing raised inside the start)
        assert started == [1]


@pytest.mark.slow
def test_a_pool_answers_every_call_and_a_failed_one_fails_alone() -> None:
    with Workers(2) as pool:
        got = sorted(pool.map(_square, ((x, (x,)) for x in range(6))), key=lambda a: a[0])
    assert got == [(0, 0, None), (1, 1, None), (2, 4, None),
                   (3, None, "ValueError: three is refused"), (4, 16, None), (5, 25, None)]
    assert not multiprocessing.active_children()


@pytest.mark.slow
def test_a_worker_that_dies_fails_its_call_only() -> None:
    with Workers(2) as pool:
        got = dict((k, (v, e)) for k, v, e in pool.map(_die, ((x, (x,)) for x in range(4))))
    assert got[1] == (None, "WorkerDied: the worker process was killed by SIGKILL")
    assert {k: v for k, (v, _) in got.items() if k != 1} == {0: 0, 2: 2, 3: 3}
    assert not multiprocessing.active_children()


def _pid_after(wait_s: float) -> int:
    time.sleep(wait_s)  # (a call still in progress when its map is left)
    return os.getpid()


@pytest.mark.slow
def test_a_pool_serves_map_after_map_in_the_same_workers_and_a_map_left_early_in_none() -> None:
    """The workers of one map answer the next (``swarm experiment all``: every group in one
    pool); a map left while a call is still in progress leaves that worker out of every
    later map, so no later call gets the earlier call's answer."""
    with Workers(2) as pool:
        first = {v for _k, v, _e in pool.map(_pid_after, ((k, (0.0,)) for k in range(4)))}
        second = {v for _k, v, _e in pool.map(_pid_after, ((k, (0.0,)) for k in range(4)))}
        assert first == second and len(first) == 2 and os.getpid() not in first
        left = pool.map(_pid_after, [("fast", (0.0,)), ("slow", (3.0,))])
        key, pid, _e = next(left)  # the fast call's answer; the slow one is still running
        assert key == "fast"
        left.close()  # the caller stops reading
        after = list(pool.map(_pid_after, ((k, (0.0,)) for k in range(4))))
        assert {k for k, _v, _e in after} == {0, 1, 2, 3}
        assert all(isinstance(v, int) and e is None for _k, v, e in after), after
        busy_one = (first - {pid}).pop()  # the worker left in the slow call
        assert busy_one not in {v for _k, v, _e in after}
    assert not multiprocessing.active_children()


@pytest.mark.slow
def test_children_ignore_sigint() -> None:
    with Workers(2) as pool:
        assert [v for _k, v, _e in pool.map(_sigint_ignored, ((k, ()) for k in range(2)))] == [
            True, True]


@pytest.mark.slow
@pytest.mark.parametrize(("on_interrupt", "code"), [
    ("terminate", processes.EXIT_INTERRUPTED),  # the call unwinds, the worker says so
    ("kill", -signal.SIGKILL)])
def test_an_interrupt_ends_the_workers_as_the_pool_says(tmp_path: Path, on_interrupt: str,
                                                        code: int) -> None:
    mark = tmp_path / "began"
    pool = Workers(2, on_interrupt=on_interrupt)  # type: ignore[arg-type]
    with pytest.raises(KeyboardInterrupt), pool:
        for key, _value, _failed in pool.map(_wait_for, [(0, ("",)), (1, (str(mark),))]):
            assert key == 0  # the first answered; the second sits in its call
            _wait_out(mark)
            procs = [w.proc for w in pool._workers]
            raise KeyboardInterrupt  # what Ctrl-C raises in the caller
    assert [p.exitcode for p in procs] == [code, code]  # the idle one and the busy one
    assert not multiprocessing.active_children()


def _swallow_one(path: str) -> None:
    """Mark that the call began, swallow the first Terminated (as numpy can), then send
    this process a second SIGTERM and say (a file) whether it was raised again."""
    try:
        Path(path).write_text("began")
        while True:
            time.sleep(0.05)  # until SIGTERM ends the call
    except interrupts.Terminated:
        pass
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)
    except interrupts.Terminated:
        Path(path + ".again").write_text("raised again")


def _wait_out(path: str | Path) -> None:
    end = time.monotonic() + 60.0
    while not Path(path).exists() and time.monotonic() < end:
        time.sleep(0.02)  # polling for the call to begin, with a deadline


def _terminated(target: Callable[[str], None], tmp_path: Path) -> tuple[BaseProcess, str]:
    """``target(mark)`` in a child that raises on SIGTERM; once it has marked that its call
    began, one SIGTERM (as a pool sends), then the child reaped. The child and the mark."""
    mark = str(tmp_path / "began")
    p = processes.start(target, (mark,), name="probe", on_sigterm="raise")
    try:
        _wait_out(mark)
        p.terminate()
        p.join(30.0)
    finally:
        processes.stop([p], grace_s=0.0)
    return p, mark


@pytest.mark.slow
def test_a_swallowed_terminated_is_raised_again_by_the_next_sigterm(tmp_path: Path) -> None:
    p, mark = _terminated(_swallow_one, tmp_path)
    assert Path(mark + ".again").exists() and p.exitcode == 0  # (it then returned)


def _second_sigterm_in_the_handling(path: str) -> None:
    """From now on, every call this child makes to ``signal.signal`` or
    ``interrupts.note_interrupt`` is where a second SIGTERM lands (sent first, so its
    handler runs right there); then mark that the call began and sit until the first
    SIGTERM ends it."""
    def landing(fn: Any) -> Any:
        def call(*args: Any, **kwargs: Any) -> Any:
            if sys._getframe(1).f_code.co_name != "_remember":  # (not the handler's own)
                os.kill(os.getpid(), signal.SIGTERM)  # (delivered before kill returns)
            return fn(*args, **kwargs)
        return call

    signal.signal = landing(signal.signal)  # type: ignore[assignment]
    interrupts.note_interrupt = landing(interrupts.note_interrupt)  # type: ignore[assignment]
    Path(path).write_text("began")
    while True:
        time.sleep(0.05)  # until SIGTERM ends the call


@pytest.mark.slow
def test_a_sigterm_landing_while_a_child_handles_its_interrupt_ends_it_quietly(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    # the group's SIGTERM, then the pool's own, close together: the second landed inside
    # the first's handling and escaped as multiprocessing's traceback (seen in CI)
    p, _mark = _terminated(_second_sigterm_in_the_handling, tmp_path)
    err = capfd.readouterr().err
    assert "Traceback" not in err, err[-3000:]
    assert p.exitcode == processes.EXIT_INTERRUPTED


def _interrupt_becomes_another_error(path: str) -> None:
    """Mark that the call began, sit until SIGTERM, and let the Terminated come out as
    another error, as one that lands inside an import or a class body can."""
    try:
        Path(path).write_text("began")
        while True:
            time.sleep(0.05)
    except interrupts.Terminated as err:
        raise RuntimeError("Error calling __set_name__ on '_Field' instance") from err


@pytest.mark.slow
def test_an_interrupt_that_came_out_as_another_error_ends_the_child_quietly(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    p, _mark = _terminated(_interrupt_becomes_another_error, tmp_path)
    err = capfd.readouterr().err
    assert "Traceback" not in err, err[-3000:]
    assert p.exitcode == processes.EXIT_INTERRUPTED


#: set by the parent before it starts a child: a forked child sees it, a spawned one not
MARK = "module"


def _report(path: str) -> None:
    """Write what this child inherited, then sit until ended from outside."""
    again = signal.set_wakeup_fd(-1)  # (the descriptor the child has: -1 once cleared)
    Path(path + ".tmp").write_text(json.dumps({
        "mark": MARK, "sigint_ignored": _sigint_ignored(),
        "sigterm_default": signal.getsignal(signal.SIGTERM) is signal.SIG_DFL,
        "wakeup_fd": again}))
    os.replace(path + ".tmp", path)
    while True:
        time.sleep(0.05)  # until SIGTERM ends it (its default action)


PARENT = """
import json, os, signal, socket, sys, threading, time
from pathlib import Path
from swarm.infra import interrupts, processes
import tests.swarm.infra.test_processes as here
here.MARK = "parent"
a, b = socket.socketpair()
a.setblocking(False)
signal.set_wakeup_fd(a.fileno())  # as an event loop's would be
if sys.argv[1] == "thread":
    threading.Thread(target=time.sleep, args=(30,), daemon=True).start()
out = []
with interrupts.installed():  # the parent's own SIGTERM handler, as a run has it
    p = processes.start(here._report, (sys.argv[2],), name="probe", fork=True)
    t = time.monotonic() + 60
    while not Path(sys.argv[2]).is_file() and time.monotonic() < t:
        time.sleep(0.02)  # (polling for the child's report, with a deadline)
    p.terminate()
    p.join(30)
print(json.dumps({"exitcode": p.exitcode, "child": json.loads(Path(sys.argv[2]).read_text())}))
"""


@pytest.mark.slow
@pytest.mark.parametrize(("threads", "forked"), [("one", True), ("thread", False)])
def test_a_child_is_forked_only_from_a_single_threaded_process_and_keeps_the_promises(
        tmp_path: Path, threads: str, forked: bool) -> None:
    root = Path(__file__).resolve().parents[3]
    out = subprocess.run([sys.executable, "-c", PARENT, threads, str(tmp_path / "report")],
                         capture_output=True, text=True, timeout=120, cwd=root,
                         env={**os.environ, "PYTHONPATH": str(root)})
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["child"]["mark"] == ("parent" if forked else "module")
    # whichever way it started: Ctrl-C is the parent's, SIGTERM ends it (the default), and
    # the parent's event-loop wake-up descriptor is not the child's
    assert got["child"]["sigint_ignored"] and got["child"]["sigterm_default"]
    assert got["child"]["wakeup_fd"] == -1
    assert got["exitcode"] == -signal.SIGTERM


def test_the_exit_collection_says_nothing_of_a_coroutine_an_interrupt_left_unawaited() -> None:
    # a task cancelled between making a coroutine and awaiting it leaves the coroutine in
    # a cycle; the collection at exit printed "coroutine '...' was never awaited" and a
    # tracemalloc hint after the interrupt's one line (once in CI)
    import warnings

    async def wait() -> None:
        return None

    class Holder:
        pass

    h = Holder()
    h.me = h  # type: ignore[attr-defined]
    h.coro = wait()  # type: ignore[attr-defined]  # (never awaited)
    del h
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        processes._collect_quietly()
        other = Holder()  # any other warning still shows
        other.me = other  # type: ignore[attr-defined]
        warnings.warn("another", RuntimeWarning, stacklevel=1)
    assert [str(w.message) for w in got] == ["another"]
