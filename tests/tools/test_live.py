"""`swarm view --live` beside a real run over Zenoh, in headless chromium: real processes
(a router, the run, one or two viewers), a real browser, nothing mocked.

The run is a client of a `swarm router`; the viewer is too, so it is up before the run
starts and sees it from epoch 0 (the late-join test starts its second viewer only after
epoch 5). The run's radio latency (``--latency-ms``) makes its epochs last long enough to
be watched. With SWARM_SCREENSHOTS=1 the live test writes docs/img/viewer-live.png.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from scenarios.resolve import resolve_scenario
from tests.browser import Browser
from tests.helpers import REPO_ROOT, free_port
from tests.tools.test_viewer import screenshot
from tools.runs.single import RunSpec, run_once
from transport.zenoh_transport import free_tcp_endpoint

SWARM = [str(Path(sys.executable).parent / "swarm")]
ROOT = REPO_ROOT
#: the watched run: 18 epochs of Random_1, each slowed by the radio latency
LIMIT, INTERVAL, LATENCY_MS = 90.0, 5.0, 20.0
LAST = int(LIMIT / INTERVAL) - 1


def _get(port: int, path: str) -> Any:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as r:
        return json.loads(r.read())


def _until(what: str, cond: Callable[[], Any], timeout: float = 60.0) -> Any:
    """Poll ``cond`` until it returns something truthy (a condition, not a fixed sleep)."""
    end = time.monotonic() + timeout
    while True:
        with contextlib.suppress(OSError, urllib.error.URLError, ValueError):
            v = cond()
            if v:
                return v
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


class Stack:
    """The processes of one watched run; every one in its own process group."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.endpoint = free_tcp_endpoint()
        self.run_id = f"live{os.getpid()}x{free_port()}"
        self.key = tmp / "run.key"
        self.key.write_text(os.urandom(32).hex() + "\n")
        self.key.chmod(0o600)
        self.procs: list[subprocess.Popen[bytes]] = []
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.env = env
        self.start("router", "router", "--listen", self.endpoint)
        port = int(self.endpoint.rsplit(":", 1)[1])
        _until("the router", lambda: socket.create_connection(("127.0.0.1", port), 1).close()
               or True)

    def start(self, name: str, *args: str) -> subprocess.Popen[bytes]:
        log = (self.tmp / f"{name}.log").open("wb")
        p = subprocess.Popen([*SWARM, *args], stdout=log, stderr=subprocess.STDOUT,
                             env=self.env, cwd=ROOT, start_new_session=True)
        self.procs.append(p)
        return p

    def viewer(self, name: str) -> int:
        port = free_port()
        self.start(name, "view", "--live", "--connect", self.endpoint, "--run-id",
                   self.run_id, "--key-file", str(self.key), "--port", str(port))
        _until(f"viewer {name}", lambda: _get(port, "/state"))
        return port

    def run(self) -> subprocess.Popen[bytes]:
        return self.start("run", "run", "random_1", "--connect", self.endpoint, "--run-id",
                          self.run_id, "--key-file", str(self.key), "--limit-time", str(LIMIT),
                          "--latency-ms", str(LATENCY_MS), "--time-scale", "1",  # real time
                          "--quiet", "--out",
                          str(self.tmp / "out"))

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text(errors="replace")

    def stop(self) -> list[int | None]:
        codes = []
        for p in reversed(self.procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
            try:
                codes.append(p.wait(20))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                codes.append(p.wait(20))
        return codes

    def leftovers(self) -> list[int]:
        """Process groups of ours with a process still in them (waited for a little)."""
        def alive() -> list[int]:
            out = []
            for p in self.procs:
                try:
                    os.killpg(p.pid, 0)
                    out.append(p.pid)
                except ProcessLookupError:
                    pass
            return out
        with contextlib.suppress(AssertionError):
            _until("the processes to end", lambda: not alive(), 10)
        return alive()


@pytest.fixture
def stack(tmp_path: Path) -> Iterator[Stack]:
    s = Stack(tmp_path)
    try:
        yield s
    finally:
        s.stop()


@pytest.fixture(scope="module")
def unwatched_digest() -> str:
    """The same run with nobody watching (in this process, over Zenoh)."""
    res = run_once(RunSpec(scenario="random_1", limit_time=LIMIT, interval=INTERVAL,
                           transport="zenoh", radio={"latency_ms": LATENCY_MS}))
    return str(res["schedule_digest"])


def _digest(stack: Stack) -> str:
    return str(json.loads((stack.tmp / "out" / "result.json").read_text())["schedule_digest"])


@pytest.mark.slow
def test_the_live_page_follows_a_running_run_and_outlives_it(
        stack: Stack, browser: Browser, unwatched_digest: str) -> None:
    port = stack.viewer("viewer")
    assert _get(port, "/state")["epoch"] is None  # nothing yet: the run has not started
    run = stack.run()
    # while the run is going: an epoch past the first and before the last
    mid = _until("an epoch > 0 while running",
                 lambda: (s := _get(port, "/state"))["epoch"] and not s["ended"] and s, 120)
    assert 0 < mid["epoch"] < LAST and run.poll() is None
    assert mid["verified"] and mid["tasks_total"] == 80 and mid["t_min"] == INTERVAL * mid["epoch"]
    assert {"id", "kind", "x_km", "y_km"} <= set(mid["agents"][0])
    assert len(mid["agents"]) == len(resolve_scenario("random_1", 0).agents)
    page = browser.new_page(f"http://127.0.0.1:{port}/")

    def same_epoch() -> Any:  # the page shows the epoch /state has, while the run goes on
        s = _get(port, "/state")
        p = page.state()
        ok = not s["ended"] and p.get("epoch") == s["epoch"] and s["epoch"] < LAST
        return ok and (s, p, page.eval("document.getElementById('f-epoch').textContent"))
    s, p, shown = _until("the page at /state's epoch", same_epoch, 60)
    assert {a: (x, y, on) for a, x, y, on in p["positions"]} == {
        a["id"]: (a["x_km"], a["y_km"], a["online"]) for a in s["agents"]}
    assert shown == f"{s['epoch']} of 0-{LAST}"  # one numbering: result.json's, from 0
    # pause: new epochs come in, the page stays; a step back; then follow the run again
    page.click("#play")
    at = page.state()
    assert at["live"]["paused"] and page.eval("document.getElementById('play').textContent") \
        == "follow"
    page.wait_for(f"JSON.parse(document.getElementById('state').textContent).live.epochs > "
                  f"{at['live']['epochs']}", 60)
    assert page.state()["index"] == at["index"]
    page.click("#back")
    assert page.state()["index"] == at["index"] - 1
    page.click("#play")  # follow: to the latest epoch, and on with the run
    assert not page.state()["live"]["paused"]
    page.wait_for("(() => { const s = JSON.parse(document.getElementById('state').textContent); "
                  "return s.index === s.live.epochs - 1; })()")
    # the picture: half-way through the run (the page keeps following it)
    page.wait_for(f"JSON.parse(document.getElementById('state').textContent).epoch >= {LAST // 2}")
    screenshot(page, "viewer-live")
    assert run.wait(180) == 0, stack.log("run")
    # after the run: the last epoch, in /state and on the page, and on a reloaded page
    end = _until("the end of the run", lambda: (s := _get(port, "/state"))["ended"] and s, 30)
    assert end["epoch"] == LAST
    page.wait_for(f"JSON.parse(document.getElementById('state').textContent).epoch === {LAST}")
    page.goto(f"http://127.0.0.1:{port}/")
    page.wait_for(f"JSON.parse(document.getElementById('state').textContent).epoch === {LAST}")
    assert len(_get(port, "/epochs")) == LAST + 1
    result = json.loads((stack.tmp / "out" / "result.json").read_text())
    assert end["tasks_done"] == result["epochs"][-1]["tasks_done"]
    assert page.errors == [] and page.eval("document.getElementById('errors').textContent") == ""
    # watching changed nothing: the schedule is the unwatched run's
    assert _digest(stack) == unwatched_digest
    codes = stack.stop()
    assert codes[0] == 0, stack.log("viewer")  # the viewer stops cleanly on SIGTERM
    assert stack.leftovers() == []


@pytest.mark.slow
def test_a_late_viewer_gets_the_epochs_it_missed(stack: Stack, unwatched_digest: str) -> None:
    first = stack.viewer("first")
    run = stack.run()
    _until("epoch 5", lambda: (_get(first, "/state")["epoch"] or 0) >= 5, 120)
    assert run.poll() is None, "the run ended before the late viewer could join"
    late = stack.viewer("late")
    have = _until("the late viewer's state so far",
                  lambda: (eps := _get(late, "/epochs")) and len(eps) >= 6 and eps, 30)
    assert [e["epoch"] for e in have[:6]] == [0, 1, 2, 3, 4, 5]
    assert have[0]["t_min"] == 0.0 and have[5]["t_min"] == 5 * INTERVAL
    assert run.wait(180) == 0, stack.log("run")
    _until("the late viewer to see the end", lambda: _get(late, "/state")["ended"], 30)
    epochs = _get(late, "/epochs")
    assert [e["epoch"] for e in epochs] == list(range(LAST + 1))
    assert epochs == _get(first, "/epochs")  # the same epochs, whenever one joined
    assert _digest(stack) == unwatched_digest
    assert stack.stop()[:2] == [0, 0]  # both viewers stop cleanly
    assert stack.leftovers() == []


async def test_the_viewer_keeps_only_epochs_the_runs_world_signed() -> None:
    """Over a real Zenoh router in this process: a summary signed with the run key as the
    world is kept; one signed with another key, one signed by a host of the run, and
    garbage are dropped (counted), and none of them stops the viewer."""
    import msgpack

    from swarm.runtime.worldnode import view_key
    from tools.viewer.live import Follower, LiveState
    from transport.auth import SignedTransport, new_key
    from transport.zenoh_transport import ZenohConfig, ZenohTransport

    loop = asyncio.get_running_loop()
    endpoint = free_tcp_endpoint()
    router = ZenohTransport(ZenohConfig(mode="router", listen=(endpoint,)), loop)
    key, run = new_key(), "signed"
    state = LiveState(run, verified=True)
    follower = Follower(endpoint, run, key, state, loop)
    try:
        def summary(epoch: int) -> bytes:
            return msgpack.packb({"epoch": epoch, "t_min": 5.0 * epoch,
                                  "agents": [[1, 0.5, 0.5, 1.0, True, 0]], "completed": [],
                                  "row": {"epoch": epoch, "tasks_done": 0}})
        k = view_key(run, "epoch")
        wrong = SignedTransport(router, run, new_key(), "world")
        host = SignedTransport(router, run, key, "h0")
        world = SignedTransport(router, run, key, "world")
        end = loop.time() + 30
        # again until the real one is in: the client's subscription reaches the router
        # a moment after it is declared
        while 0 not in state.epochs and loop.time() < end:
            wrong.publish(k, summary(1))  # signed with another key
            host.publish(k, summary(2))  # a host of the run is not the world
            router.publish(k, b"\x93garbage")  # not a signed payload at all
            world.publish(k, msgpack.packb([1, 2]))  # signed, but not a summary
            world.publish(k, summary(0))  # the real one
            await asyncio.sleep(0.1)
        assert list(state.epochs) == [0]
        # the subscription may have come in between the forgeries and the real one: once
        # the real one is in, every later one arrives (in order, over the one link)
        signed = follower.signed
        assert signed is not None
        wrong.publish(k, summary(1))
        host.publish(k, summary(2))
        world.publish(k, msgpack.packb([1, 2]))
        while (signed.rejected < 2 or state.invalid < 1) and loop.time() < end:
            await asyncio.sleep(0.01)
        assert signed.rejected >= 2 and state.invalid >= 1, (signed.rejected, state.invalid)
        assert list(state.epochs) == [0]
    finally:
        follower.close()
        router.close()


def _summary(epoch: int) -> dict[str, Any]:
    return {"epoch": epoch, "t_min": 5.0 * epoch, "agents": [[1, 0.5, 0.5, 1.0, True, 0]],
            "completed": [[5.0 * epoch, epoch]], "row": {"epoch": epoch, "tasks_done": epoch}}


def test_a_page_that_cannot_keep_up_loses_frames_of_its_view_only() -> None:
    from tools.viewer.live import LiveState

    state = LiveState("r", verified=True)
    slow: asyncio.Queue[tuple[str, str] | None] = asyncio.Queue(2)  # a page that never reads
    state.clients.add(slow)
    for e in range(5):
        assert state.add(_summary(e))
    assert slow.qsize() == 2 and state.dropped == 3  # its queue is bounded: the rest dropped
    assert sorted(state.epochs) == [0, 1, 2, 3, 4]  # the viewer itself keeps every epoch
    assert not state.add(_summary(4)) and not state.add({"epoch": "x"}) and state.invalid == 1
    assert state.state()["epoch"] is None  # nothing to show before the run's map is in
    state.merge({"meta": {"agents": [{"id": 1, "kind": "uav", "radius": 1.0}],
                          "tasks_total": 3}, "epochs": [_summary(5)]})
    s = state.state()
    assert s["epoch"] == 5 and s["tasks_done"] == 5 and s["agents"] == [
        {"id": 1, "kind": "uav", "x_km": 0.5, "y_km": 0.5, "online": True, "status": "idle"}]


@pytest.mark.parametrize(("args", "error"), [
    (["--live"], "--live needs --connect ENDPOINT and --run-id ID"),
    (["--live", "--connect", "tcp/127.0.0.1:1", "--run-id", "a/b"], "one key chunk"),
    (["--live", "--connect", "tcp/127.0.0.1:1", "--run-id", "x", "--port", "70000"],
     "not a TCP port"),
    # (a key file not there yet is waited for: the run writes it; one that is there and is
    # not a key is an error; {dir} is the test's folder, {garbage} a file in it)
    (["--live", "--connect", "tcp/127.0.0.1:1", "--run-id", "x", "--key-file", "{dir}"],
     "--key-file {dir}: Is a directory"),
    (["--live", "--connect", "tcp/127.0.0.1:1", "--run-id", "x", "--key-file", "{garbage}"],
     "--key-file {garbage}: not a key (64 hex digits)"),
])
def test_bad_live_options_are_one_line_errors(
        args: list[str], error: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    from tools.commands.cli import main

    garbage = tmp_path / "garbage.key"
    garbage.write_text("not hex\n")
    garbage.chmod(0o600)
    where = {"dir": str(tmp_path), "garbage": str(garbage)}
    args = [a.format(**where) for a in args]
    error = error.format(**where)
    assert main(["view", *args]) == 2
    err = capsys.readouterr().err
    assert error in err and "Traceback" not in err


def test_an_epoch_summary_carries_its_links_and_collisions_checked() -> None:
    from tools.viewer.live import _summary

    base = {"epoch": 2, "t_min": 10.0, "agents": [[1, 0.5, 0.5, 3.0, True, 0]],
            "completed": [], "row": {"epoch": 2}}
    ch = {"links": [[3, 1, 10, 7], [1, 3, 10, 9]], "collisions": [[1, 2]]}
    got = _summary({**base, "channel": ch})
    assert got is not None and got["channel"] == {"links": sorted(ch["links"]),
                                                  "collisions": [[1, 2]]}
    assert "channel" not in (_summary(base) or {})  # an older world: none, and fine
    for bad in ({"links": [[3, 1, -1, 0]], "collisions": []}, {"links": "x", "collisions": []},
                {"links": [[1, 2, 3]], "collisions": []}):
        assert _summary({**base, "channel": bad}) is None
