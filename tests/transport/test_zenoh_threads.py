"""An agent host's process runs Zenoh's runtimes on one worker thread unless its
environment says otherwise (transport.zenoh_threads); the router keeps Zenoh's defaults."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import SWARM, free_port
from transport.zenoh_threads import ONE_THREAD, VARIABLE, one_thread_unless_set, problem

#: a host's entry point up to its session (its coroutine replaced by one that notes the
#: variable), then a router session and a client of it, which start every one of Zenoh's
#: runtimes (accepting, sending, receiving) as a run does: the variable as the host had
#: it, whether a sample crossed, and the names of the process's threads
PROBE = """
import asyncio, json, os, sys, time
where = sys.argv[1]
from swarm.runtime import launch
seen = []
async def noted():
    seen.append(os.environ.get("ZENOH_RUNTIME"))
launch._host_main = lambda *args: noted()
launch.host_process_main(None, "run", "h0", None)
import zenoh

def config(mode, key, value):
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5(key, json.dumps([value]))
    return c

router = zenoh.open(config("router", "listen/endpoints", where))
client = zenoh.open(config("client", "connect/endpoints", where))
got = []
sub = router.declare_subscriber("probe/**", lambda s: got.append(1))
deadline = time.monotonic() + 20
while not got and time.monotonic() < deadline:
    client.put("probe/x", b"x")
    time.sleep(0.05)
names = sorted({open(f"/proc/self/task/{t}/comm").read().strip().rstrip("0123456789")
                for t in os.listdir("/proc/self/task")})
print(json.dumps([seen[0], bool(got), names]))
sub.undeclare()
client.close()
router.close()
"""


def _probe(**env: str) -> list[object]:
    clean = {k: v for k, v in os.environ.items() if k != VARIABLE}
    out = subprocess.run([sys.executable, "-c", PROBE, f"tcp/127.0.0.1:{free_port()}"],
                         env={**clean, **env}, capture_output=True, text=True, check=True,
                         timeout=120)
    return list(json.loads(out.stdout.strip().splitlines()[-1]))


def test_a_host_process_runs_zenoh_on_one_runtime_thread() -> None:
    runtime, delivered, names = _probe()
    assert runtime == ONE_THREAD and delivered
    zenoh_threads = [n for n in names if isinstance(n, str) and n.endswith("-")]
    assert zenoh_threads == ["app-"], names  # no rx-, tx-, acc- or net- thread


def test_zenoh_runtimes_someone_set_are_kept() -> None:
    runtime, delivered, names = _probe(**{VARIABLE: "(rx: (worker_threads: 1))"})
    assert runtime == "(rx: (worker_threads: 1))" and delivered
    assert "rx-" in names and "tx-" in names, names  # (the probe sees Zenoh's threads)
    env: dict[str, str] = {VARIABLE: "(app: (worker_threads: 2))"}
    one_thread_unless_set(env)
    assert env == {VARIABLE: "(app: (worker_threads: 2))"}
    empty: dict[str, str] = {}
    one_thread_unless_set(empty)
    assert empty == {VARIABLE: ONE_THREAD}


def test_the_command_itself_sets_no_runtimes() -> None:
    """The command's process (the world, the router of a multi-process run) leaves the
    variable unset, so its session keeps Zenoh's threads."""
    clean = {k: v for k, v in os.environ.items() if k != VARIABLE}
    out = subprocess.run([sys.executable, "-c", "import os, sys; sys.argv = ['swarm', "
                          "'--version']\nfrom tools.commands import entry\ntry:\n"
                          "    entry.main()\nexcept SystemExit:\n    pass\n"
                          "print(os.environ.get('ZENOH_RUNTIME'))"],
                         env=clean, capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.split()[-1] == "None"


@pytest.mark.parametrize("value", [
    ONE_THREAD, "()", "(rx: (worker_threads: 1))", "(app: (worker_threads: 2,),)",
    "AbstractRuntimeParam(rx: RuntimeParamHelper(handover: app))",
    "  (\n rx: (handover: app),\n app: (worker_threads: 2, max_blocking_threads: 4)\n)\n"])
def test_values_zenoh_reads_pass_the_check(value: str) -> None:
    assert problem({VARIABLE: value}) is None
    assert problem({}) is None


@pytest.mark.parametrize(("value", "says"), [
    ("garbage", "expected '('"), ("", "expected '('"),
    ("(rx: (handover: foo))", "handover names one of"),
    ("(rx: (worker_threads: 0))", "worker_threads is a whole number in [1, 4096]"),
    ("(rx: (max_blocking_threads: 99999999999999999999999))", "got '99999999999999999999'"),
    ("(rx: (threads: 1))", "'threads' is not a runtime parameter"),
    ("(rx: (handover: app)", "expected ')' at the end"),
    ("(rx: (handover: app)) x", "after the closing ')'"),
    ("(rx: (), rx: ())", "rx is given twice"),
    ("(rx: (handover: app, handover: tx))", "handover is given twice"),
    ("(rx: RuntimeParam(handover: app))", "expected '('"),
    ("(gpu: ())", "'gpu' is not one of Zenoh's runtimes"),
])
def test_values_zenoh_cannot_read_are_named(value: str, says: str) -> None:
    got = problem({VARIABLE: value})
    assert got is not None and got.startswith(f"{VARIABLE}=") and says in got, got


@pytest.mark.parametrize("how", [["--transport", "zenoh"], ["--processes", "2"]])
def test_a_run_with_a_value_zenoh_cannot_read_is_one_line(how: list[str],
                                                           tmp_path: Path) -> None:
    """Zenoh parses the variable with an unwrap: without the check, a Rust panic and its
    backtrace from the world and from every host."""
    env = {**os.environ, VARIABLE: "(rx: (worker_threads: 0))", "RUST_BACKTRACE": "1"}
    p = subprocess.run([*SWARM, "run", *how, "--limit-time", "20", "--out",
                        str(tmp_path / "run")], env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2, p.stderr[-2000:]
    errors = [line for line in p.stderr.splitlines() if line.startswith("swarm: error:")]
    assert errors == [f"swarm: error: {VARIABLE}='(rx: (worker_threads: 0))': worker_threads "
                      f"is a whole number in [1, 4096], got '0'; unset it for Zenoh's "
                      f"defaults"]
    assert "panicked" not in p.stderr and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert not (tmp_path / "run" / "result.json").exists()
    # (the world says it before it starts any host: a host started first failed on it too,
    # and multiprocessing's traceback of it, cut short by the world's SIGTERM, came out in
    # 3 of 10 runs beside a busy process)
    assert "swarm-host" not in p.stderr, p.stderr[-2000:]


#: a host started as a run starts it, whose own session cannot open (the variable set in
#: its environment only, after the world's check): its exit code and what it said
SPAWNED = """
import os
from swarm.runtime.launch import spawn_hosts
from swarm.runtime.security import Security
from transport.auth import new_key
from transport.networks import Link
os.environ["ZENOH_RUNTIME"] = "(rx: (worker_threads: 0))"
procs = []
spawn_hosts(["h0"], Link("zenoh", "member", connect=("tcp/127.0.0.1:1",)), "run",
            Security(new_key()), procs)
procs[0].join(60)
print(procs[0].exitcode)
"""


def test_a_spawned_host_whose_session_cannot_open_says_one_line() -> None:
    clean = {k: v for k, v in os.environ.items() if k != VARIABLE}
    p = subprocess.run([sys.executable, "-c", SPAWNED], env=clean, capture_output=True,
                       text=True, timeout=120)
    assert p.stdout.split() == ["2"], (p.stdout, p.stderr[-2000:])
    assert p.stderr.splitlines() == [
        f"host h0: ERROR {VARIABLE}='(rx: (worker_threads: 0))': worker_threads is a whole "
        f"number in [1, 4096], got '0'; unset it for Zenoh's defaults"], p.stderr[-2000:]
