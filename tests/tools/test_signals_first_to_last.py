"""Signals from the first instant to the last: a Ctrl-C or SIGTERM at start-up is one line
and exit 130 / 143 even when it lands inside an import and comes out as another error
(``RuntimeError: Error calling __set_name__``, ``ImportError: initialization failed``),
and a finished run is never lost: a signal right after the last epoch leaves
``result.json`` (the finished run, or the epochs done marked interrupted, which
``--resume`` completes to the uninterrupted digest).

The slow tests start real processes and signal them on a marker of their output (no
sleeps), or at spread moments of their start-up (where it lands is the point)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
from pathlib import Path

import pytest

from tests.helpers import swarm_here
from tests.terminal import start  # (the entry point: signals handled from the first instant)
from tests.tools.test_interrupts import (
    EXPECT,
    _finish,
    _group_is_empty,
    _no_partial_files,
    _read_until,
)
from tools.outputs.result_schema import RunResult

#: plugins whose import is interrupted the ways a signal inside an import shows up
WRAPPED = {
    "set_name": '''
class Descriptor:
    def __set_name__(self, owner, name):
        raise KeyboardInterrupt  # what a Ctrl-C inside the class body's set-up raises


class ImportSpec:  # Python wraps it: RuntimeError: Error calling __set_name__ ...
    spec = Descriptor()
''',
    "init_failed": '''
try:
    raise KeyboardInterrupt  # landed in an extension module's initialisation
except KeyboardInterrupt:
    raise ImportError("initialization failed") from None
''',
    "term_in_import": '''
from swarm.infra.interrupts import Terminated

try:
    raise Terminated
except Terminated as err:
    raise RuntimeError("while importing") from err
''',
    "exit_in_import": '''
try:
    raise SystemExit(143)
except SystemExit:
    raise ValueError("a library turned the exit into an error")
''',
}
WANT = {"set_name": EXPECT[signal.SIGINT], "init_failed": EXPECT[signal.SIGINT],
        "term_in_import": EXPECT[signal.SIGTERM], "exit_in_import": EXPECT[signal.SIGTERM]}


@pytest.fixture
def plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    site = tmp_path / "site"
    site.mkdir()
    for name, code in WRAPPED.items():
        (site / f"wrapped_{name}.py").write_text(code)
    monkeypatch.syspath_prepend(str(site))
    # each test loads its own plugin only, and leaves none behind for later tests (the
    # command exports the plugins it loads; setenv is undone at teardown, delenv of an
    # unset variable would not be)
    monkeypatch.setenv("SWARM_PLUGINS", "")
    return site


@pytest.mark.parametrize("name", sorted(WRAPPED))
def test_an_error_raised_from_a_signal_at_start_up_is_that_signal(plugins: Path,
                                                                  name: str) -> None:
    p = swarm_here("algos", "--plugin", f"wrapped_{name}")
    code, line = WANT[name]
    assert p.returncode == code, (p.returncode, p.stderr)
    assert p.stderr.strip().splitlines() == [line], p.stderr


@pytest.mark.parametrize("name", sorted(WRAPPED))
def test_the_entry_point_turns_a_wrapped_signal_into_one_line(
        plugins: Path, name: str, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The same before the command line is imported (``tools.commands.entry``: the
    console script)."""
    import tools.commands.cli as cli
    from tools.commands import entry

    def importing() -> int:
        __import__(f"wrapped_{name}")
        return 0

    monkeypatch.setattr(cli, "main", importing)
    assert entry.main() == WANT[name][0]
    assert capsys.readouterr().err.strip().splitlines() == [WANT[name][1]]


def test_a_signal_that_a_library_folds_into_another_error_is_still_that_signal(
        plugins: Path) -> None:
    # pydantic-core, building a model's schema when SIGINT lands, turns the
    # KeyboardInterrupt into the text of a SchemaError with nothing to follow back to it
    # (seen in CI once among the start-up test's 40 signals, and here once in about 100 on
    # a loaded machine): the handler remembered it, so it is still the signal
    (plugins / "folded.py").write_text("""
import signal


class SchemaError(Exception):
    pass


try:
    signal.raise_signal(signal.SIGINT)  # the command's handler runs, and raises
except KeyboardInterrupt:
    pass  # (swallowed, as the library's native code does)
raise SchemaError("Error building `literal` serializer: KeyboardInterrupt: ")
""")
    p = swarm_here("algos", "--plugin", "folded")
    assert p.returncode == 130, (p.returncode, p.stderr)
    assert p.stderr.strip().splitlines() == ["swarm: interrupted (SIGINT)"], p.stderr


def test_an_ordinary_error_at_start_up_is_still_an_error(
        plugins: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (plugins / "plain_bad.py").write_text("raise ValueError('not a signal')\n")
    p = swarm_here("algos", "--plugin", "plain_bad")
    assert p.returncode == 2 and "130" not in p.stderr and "SIGINT" not in p.stderr


def _said(lines: list[str]) -> list[str]:
    """What a signalled run said after its opening line (``swarm run ... -> FOLDER``, on
    standard error even with --quiet), which it prints once its input is resolved: a
    signal landing after that line is one line more."""
    if lines and lines[0].startswith("swarm run "):
        return lines[1:]
    return lines


# ------------------------------------------------------------------ real signals
@pytest.mark.slow
def test_signals_spread_over_the_start_up_are_one_line_each(tmp_path: Path) -> None:
    """30 SIGINTs (and 10 SIGTERMs) at moments spread over the first two seconds, to the
    whole process group: every one is one line and exit 130 / 143 (or, landing before the
    interpreter set any handler, the signal's own death), never a traceback."""
    moments = [0.3 + 1.7 * k / 29 for k in range(30)]
    tries = [(signal.SIGINT, t) for t in moments] + [(signal.SIGTERM, t) for t in moments[::3]]
    for sig, at in tries:
        out = tmp_path / f"o{sig}-{at:.3f}"
        p = start("run", "random_1", "--transport", "memory", "--quiet", "--out", str(out))
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(at)  # the moment comes (or the command ends first)
        if p.poll() is None:
            os.killpg(p.pid, sig)
        code, lines = _finish(p)
        assert "Traceback" not in "\n".join(lines), (sig, at, lines)
        lines = _said(lines)
        if code == 0:  # (it had finished before the moment came)
            continue
        assert code in (EXPECT[sig][0], -sig), (sig, at, code, lines)
        if code > 0:
            assert len(lines) == 1 and lines[0].startswith(EXPECT[sig][1]), (sig, at, lines)
        assert _group_is_empty(p.pid)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_host_processes_start_is_one_line(tmp_path: Path,
                                                         sig: signal.Signals) -> None:
    for k, at in enumerate((0.6, 1.0, 1.4)):
        out = tmp_path / f"o{k}"
        p = start("run", "random_1", "--processes", "2", "--limit-time", "20", "--quiet",
                  "--out", str(out))
        try:
            p.wait(at)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, sig)
        code, lines = _finish(p)
        assert "Traceback" not in "\n".join(lines), (at, lines)
        lines = _said(lines)
        assert code in (0, EXPECT[sig][0], -sig), (at, code, lines)
        if code > 0:
            assert len(lines) == 1 and lines[0].startswith(EXPECT[sig][1]), (at, lines)
        assert _group_is_empty(p.pid)
        _no_partial_files(out)


#: plugins that send a Ctrl-C (SIGINT to the whole process group) at a known point of the
#: host processes' start, in the main process only (the hosts load the plugin too)
AT_START = {
    # between the first host's start and the second's: the first is the world's to reap
    "between_hosts": '''
import multiprocessing, os, signal
from swarm.infra import processes

if multiprocessing.parent_process() is None:
    real_start, count = processes.start, []

    def start(*args, **kwargs):
        proc = real_start(*args, **kwargs)
        count.append(proc)
        if len(count) == 1:
            os.killpg(os.getpgid(0), signal.SIGINT)
        return proc

    processes.start = start
''',
    # while the first start runs the resource tracker up: no host known yet (a second
    # thread in the world, so that its hosts are spawned, not forked: a forked child
    # needs no tracker, swarm.infra.processes)
    "in_tracker_start": '''
import multiprocessing, os, signal, threading, time
from multiprocessing import resource_tracker

if multiprocessing.parent_process() is None:
    threading.Thread(target=time.sleep, args=(3600,), daemon=True).start()
    real = resource_tracker.ensure_running

    def ensure_running():
        real()
        os.killpg(os.getpgid(0), signal.SIGINT)
        resource_tracker.ensure_running = real

    resource_tracker.ensure_running = ensure_running
''',
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(AT_START))
def test_a_ctrl_c_among_the_host_starts_leaves_no_process(
        plugins: Path, tmp_path: Path, name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A Ctrl-C that lands at a set point of the hosts' start (after the first host
    started, before the second; inside the first start of spawned hosts, once
    multiprocessing's resource tracker runs): one line, exit 130, and the moment the
    command has exited nothing of
    its process group is left, no host, no tracker. (A tracker started by an interrupted
    first start used to be stopped by nobody: it outlived the command for a moment, and
    a check of the group right after the exit failed, once in a CI run.)"""
    (plugins / f"ctrl_c_{name}.py").write_text(AT_START[name])
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(plugins), *filter(None, [os.environ.get("PYTHONPATH")])]))
    out = tmp_path / "o"
    p = start("run", "random_1", "--processes", "2", "--limit-time", "20", "--quiet",
              "--plugin", f"ctrl_c_{name}", "--out", str(out))
    code, lines = _finish(p)
    lines = _said(lines)
    assert (code, lines) == (130, [EXPECT[signal.SIGINT][1]]), (code, lines)
    assert _group_is_empty(p.pid)
    _no_partial_files(out)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> str:
    p = swarm_here("run", "random_1", "--transport", "memory", "--quiet", "--out",
                   str(tmp_path_factory.mktemp("u")))
    assert p.returncode == 0, p.stderr
    return p.stdout.split("digest ")[1][:12]


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "tries", "transport"), [
    (signal.SIGTERM, 10, "memory"), (signal.SIGINT, 5, "memory"), (signal.SIGTERM, 5, "zenoh")])
def test_a_signal_right_after_the_last_epoch_never_loses_the_run(
        tmp_path: Path, uninterrupted: str, sig: signal.Signals, tries: int,
        transport: str) -> None:
    """SIGTERM right after the last epoch's progress line: result.json is there in 10 of
    10 tries, whole; a finished run has the uninterrupted digest, the epochs done of an
    interrupted one resume to it. Over Zenoh too (where the same moment always gave the
    interrupted run of 36 epochs done)."""
    import os

    statuses = []
    for k in range(tries):
        out = tmp_path / f"o{k}"
        p = start("run", "random_1", "--transport", transport, "--out", str(out))
        _read_until(p, b"epoch  36/36")
        os.kill(p.pid, sig)
        code, lines = _finish(p)
        assert code in (0, EXPECT[sig][0]), (k, code, lines)
        assert "Traceback" not in "\n".join(lines), lines
        assert (out / "result.json").is_file(), (k, code, lines)
        doc = json.loads((out / "result.json").read_text())
        RunResult.model_validate(doc)
        _no_partial_files(out)
        statuses.append(doc["status"])
        if doc["status"] == "complete":
            assert doc["schedule_digest"][:12] == uninterrupted
            if code:
                assert lines == [f"{EXPECT[sig][1]}; the run had finished: its result is in "
                                 f"{out / 'result.json'}"], lines
        else:
            assert doc["epochs_done"] <= 36 and "resume" in doc
            if "interrupted" in statuses[:-1]:
                continue  # (one resume shows it: the same code resumes every one)
            r = swarm_here("run", "random_1", "--transport", transport, "--quiet", "--out",
                           str(out), "--resume")
            assert r.returncode == 0 and f"digest {uninterrupted}" in r.stdout, r.stderr
    assert len(statuses) == tries
