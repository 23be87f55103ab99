"""An agent host's process runs Zenoh's runtimes on one worker thread unless its
environment says otherwise (transport.zenoh_threads); the router keeps Zenoh's defaults."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.helpers import free_port
from transport.zenoh_threads import ONE_THREAD, VARIABLE, one_thread_unless_set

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


def test_the_world_keeps_zenohs_threads() -> None:
    """The command itself (the world, the router of a multi-process run) sets nothing."""
    clean = {k: v for k, v in os.environ.items() if k != VARIABLE}
    out = subprocess.run([sys.executable, "-c", "import os, sys; sys.argv = ['swarm', "
                          "'--version']\nfrom tools.commands import entry\ntry:\n"
                          "    entry.main()\nexcept SystemExit:\n    pass\n"
                          "print(os.environ.get('ZENOH_RUNTIME'))"],
                         env=clean, capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.split()[-1] == "None"
