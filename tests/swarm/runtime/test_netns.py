"""Multi-host for real: a router, the world and two agent hosts, each in a network
namespace of its own, joined by veth pairs to a bridge (in a fifth namespace), on a
private test subnet of namespaces this test creates and deletes. The run over that
network gets the in-memory runtime's digest; cutting one host's link mid-run still ends
the run with a whole result.json.

Needs root and a working ``ip netns`` (iproute2); skipped otherwise.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarm.runtime.security import key_from_file
from tests.helpers import SWARM, stop_processes
from tools.runs.single import RunSpec, run_once

SUBNET = "10.213.7"  # the namespaces' own addresses; nothing outside them is touched
ROUTER = f"tcp/{SUBNET}.1:7447"
SCEN = ["random_10", "--seed", "1", "--limit-time", "60"]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=20)


def _netns_usable() -> str | None:
    if os.geteuid() != 0:
        return "needs root (network namespaces)"
    if shutil.which("ip") is None:
        return "needs iproute2 (`ip`)"
    probe = f"sw10probe{os.getpid()}"
    try:
        _ip("netns", "add", probe)
    except (subprocess.SubprocessError, OSError) as err:
        return f"`ip netns add` does not work here: {err}"
    _ip("netns", "del", probe)
    return None


_why = _netns_usable()
#: (one xdist group: over two test processes, the namespace tests run in one, in turn)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("netns"),
              pytest.mark.skipif(_why is not None, reason=_why or "")]


@pytest.fixture
def net() -> Iterator[dict[str, str]]:
    """Namespaces router / world / h1 / h2, each with one veth to a bridge in ``hub``."""
    tag = f"sw{os.getpid() % 100000}"
    hub = f"{tag}hub"
    names = {role: f"{tag}{role}" for role in ("r", "w", "h1", "h2")}
    made: list[str] = []
    try:
        for ns in (hub, *names.values()):
            _ip("netns", "add", ns)
            made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        _ip("-n", hub, "link", "add", "br0", "type", "bridge")
        _ip("-n", hub, "link", "set", "br0", "up")
        for i, ns in enumerate(names.values()):
            _ip("-n", hub, "link", "add", f"vb{i}", "type", "veth", "peer", "name", "ve0",
                "netns", ns)
            _ip("-n", hub, "link", "set", f"vb{i}", "master", "br0", "up")
            _ip("-n", ns, "addr", "add", f"{SUBNET}.{i + 1}/24", "dev", "ve0")
            _ip("-n", ns, "link", "set", "ve0", "up")
        yield {"hub": hub, **names}
    finally:
        for ns in reversed(made):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=20)


def _in(ns: str, *cmd: str, **kw: object) -> subprocess.Popen[str]:
    return subprocess.Popen(["ip", "netns", "exec", ns, *SWARM, *cmd], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)  # type: ignore[call-overload]


def _world_and_hosts(net: dict[str, str], tmp: Path, run: str, cut_after_epoch: int | None
                     ) -> tuple[int, dict[str, object], str]:
    key = tmp / "run.key"
    key_from_file(key)  # the hosts read it: it must exist before they start
    out = tmp / run
    procs: list[subprocess.Popen[str]] = []
    try:
        procs.append(_in(net["r"], "router", "--listen", ROUTER))
        world = _in(net["w"], "run", *SCEN, "--connect", ROUTER, "--remote-hosts", "2",
                    "--run-id", run, "--key-file", str(key), "--out", str(out))
        procs.append(world)
        for h in ("h1", "h2"):
            procs.append(_in(net[h], "host", "--connect", ROUTER, "--run-id", run,
                             "--key-file", str(key), "--name", h))
        log: list[str] = []
        assert world.stderr is not None
        deadline = time.monotonic() + 150
        for line in world.stderr:  # ends when the world exits
            log.append(line)
            if cut_after_epoch is not None and line.strip().startswith(
                    f"epoch {cut_after_epoch + 1:3d}/"):
                _ip("-n", net["hub"], "link", "set", "vb3", "down")  # h2's cable, pulled
                cut_after_epoch = None
            if time.monotonic() > deadline:
                break
        rc = world.wait(timeout=30)
        doc = json.loads((out / "result.json").read_text()) if rc == 0 else {}
        return rc, doc, "".join(log)
    finally:
        stop_processes(procs, timeout_s=10.0)


def test_a_run_across_namespaces_gets_the_memory_digest(net: dict[str, str],
                                                         tmp_path: Path) -> None:
    rc, doc, log = _world_and_hosts(net, tmp_path, "nsrun", None)
    assert rc == 0, log[-2000:]
    mem = run_once(RunSpec(scenario="random_10", seed=1, limit_time=60))
    assert doc["schedule_digest"] == mem["schedule_digest"]
    assert doc["params"]["transport"] == "zenoh"  # type: ignore[index]


def test_cutting_a_hosts_link_mid_run_still_ends_with_a_whole_result(
        net: dict[str, str], tmp_path: Path) -> None:
    rc, doc, log = _world_and_hosts(net, tmp_path, "nscut", 2)
    assert rc == 0, log[-2000:]
    epochs = doc["epochs"]
    assert isinstance(epochs, list) and len(epochs) == 12  # 60 min / 5 min: every epoch
    alive = [e["hosts_alive"] for e in epochs if "hosts_alive" in e]  # epochs with agents
    assert alive[0] == 2 and alive[-1] == 1, alive
    assert any(e.get("agents_lost_with_host", 0) > 0 for e in epochs)
    assert "is gone" in log
    assert "warning: agent hosts were lost during the run: " in log
