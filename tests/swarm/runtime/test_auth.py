"""Authenticated runs: signed frames, who may say what, a second world on a run id, the
run key's file, the refusal to listen beyond loopback without a key. The networked
runtime runs in virtual time over the in-memory transport, with a hostile publisher on
the same bus that forges, re-signs and replays what it hears."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import msgpack
import pytest

from swarm.agent.actions import Action
from swarm.runtime.backplane import (
    CommitRecord,
    commits_to_wire,
    ctl_key,
    small_to_wire,
    world_token_key,
)
from swarm.runtime.security import Security, is_loopback, key_from_file, read_key_file
from swarm.runtime.worldnode import NetRuntime
from swarm.simulation import RunConfig, simulate
from tests.helpers import (
    SWARM,
    host_spec,
    net_in_virtual_time,
    positions_of,
    stop_processes,
    virtual_bus,
    world_of,
)
from tools.runs.single import RunSpec, run_once
from transport.auth import AuthError, SignedTransport, new_key, payload_of, seal, signer_key
from transport.frame import Frame, decode_batch, encode_batch, encode_frame
from transport.memory import MemoryTransport

RUN = "auth"


# ------------------------------------------------------------------ the wrapper
def test_a_signed_payload_verifies_and_names_its_signer() -> None:
    bus = MemoryTransport()
    key = new_key()
    a = SignedTransport(bus, RUN, key, "h0")
    b = SignedTransport(bus, RUN, key, "h1")
    got: list[tuple[str, bytes, str]] = []
    b.subscribe_signed("x/**", lambda k, d, s: got.append((k, d, s)))
    a.publish("x/1", b"hello")
    bus.flush()
    assert got == [("x/1", b"hello", "h0")] and b.rejected == 0


@pytest.mark.parametrize("wire", [
    b"\xc1garbage", msgpack.packb([1, 2, 3]), msgpack.packb([b"p", "h0"]),
    msgpack.packb([b"p", "", b"t"]), msgpack.packb([b"p", "h0", b"\x00" * 16]),
])
def test_anything_unsigned_or_malformed_is_rejected_before_the_handler(wire: bytes) -> None:
    bus = MemoryTransport()
    b = SignedTransport(bus, RUN, new_key(), "h1")
    got: list[bytes] = []
    b.subscribe("x/**", lambda _k, d: got.append(d))
    bus.publish("x/1", wire)
    bus.flush()
    assert got == [] and b.rejected == 1


def test_the_tag_covers_key_run_signer_and_payload() -> None:
    key = new_key()
    sk = signer_key(key, "h0")
    bus = MemoryTransport()
    b = SignedTransport(bus, RUN, key, "h1")
    got: list[bytes] = []
    b.subscribe("x/**", lambda _k, d: got.append(d))
    genuine = seal(sk, "x/1", RUN, "h0", b"p")
    payload, signer, tag = msgpack.unpackb(genuine)
    for k, w in [("x/2", genuine),  # moved to another key
                 ("x/1", seal(sk, "x/1", "other-run", "h0", b"p")),  # another run
                 ("x/1", msgpack.packb([payload, "h2", tag])),  # claims another signer
                 ("x/1", msgpack.packb([b"q", signer, tag])),  # another payload
                 ("x/1", seal(signer_key(new_key(), "h0"), "x/1", RUN, "h0", b"p"))]:
        bus.publish(k, w)
    bus.publish("x/1", genuine)
    bus.flush()
    assert got == [b"p"] and b.rejected == 5


def test_a_control_message_counts_only_from_the_expected_signer() -> None:
    bus = MemoryTransport()
    key = new_key()
    host = SignedTransport(bus, RUN, key, "h0")
    got: list[bytes] = []
    host.subscribe_from("ctl/stop", "world", lambda _k, d: got.append(d))
    SignedTransport(bus, RUN, key, "h1").publish("ctl/stop", b"from a host")
    SignedTransport(bus, RUN, key, "world").publish("ctl/stop", b"from the world")
    bus.flush()
    assert got == [b"from the world"] and host.rejected == 1


def test_keys_must_be_32_bytes() -> None:
    with pytest.raises(AuthError, match="32 bytes"):
        SignedTransport(MemoryTransport(), RUN, b"short", "h0")


# ------------------------------------------------------------------ key files
def test_the_key_file_is_written_private_once_and_then_reused(tmp_path: Path) -> None:
    path = tmp_path / "run.key"
    key = key_from_file(path)
    assert len(key) == 32 and stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert key_from_file(path) == key == read_key_file(path)


def test_a_bad_key_file_is_one_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.key"
    bad.write_text("not hex\n")
    with pytest.raises(AuthError, match=r"--key-file .*bad.key: not a key"):
        read_key_file(bad)
    with pytest.raises(AuthError, match="No such file"):
        read_key_file(tmp_path / "missing.key")
    bad.write_text("ab" * 8)
    with pytest.raises(AuthError, match="64 hex digits"):
        read_key_file(bad)


def test_loopback_endpoints() -> None:
    assert is_loopback("tcp/127.0.0.1:7447") and is_loopback("tcp/[::1]:7447")
    assert is_loopback("tls/localhost:7447")
    assert not is_loopback("tcp/0.0.0.0:7447") and not is_loopback("tcp/10.213.0.1:7447")
    assert not is_loopback("tcp/example.org:7447")


def test_a_run_refuses_to_listen_beyond_loopback_without_a_key() -> None:
    with pytest.raises(ValueError, match=r"tcp/0.0.0.0:7447 is not a loopback .*--key-file"):
        run_once(RunSpec(scenario="random_10", transport="zenoh", processes=1,
                         listen="tcp/0.0.0.0:7447"))


def test_tls_listen_needs_a_certificate(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="needs --tls-cert"):
        run_once(RunSpec(scenario="random_10", transport="zenoh", processes=1,
                         listen="tls/0.0.0.0:7447", key_file=tmp_path / "k"))


# ------------------------------------------------ the networked runtime in virtual time
def _net(bus: MemoryTransport, *, key: bytes, run: str = RUN, hosts: int = 3) -> NetRuntime:
    setup = world_of("random_10", 1)
    return net_in_virtual_time(host_spec("hoas-paln", 1, limit_time=180.0, cell_km=8.0), setup,
                               bus, hosts=hosts, run_id=run, security=Security(key),
                               positions=positions_of(setup))


def _run(hostile: Any = None) -> tuple[list[tuple[int, int, Action]], dict[str, Any], Any]:
    bus = virtual_bus()
    key = new_key()
    spy = hostile(bus, key) if hostile is not None else None
    rt = _net(bus, key=key)
    if spy is not None:
        spy.skip = set(rt.agents_of["h0"])
    try:
        _, rec = simulate(world_of("random_10", 1), RunConfig(limit_time=30.0), rt)
    finally:
        rt.close()
        bus.loop.close()  # type: ignore[union-attr]
    totals = {"rejected": rec.totals.frames_rejected, "invalid": rec.totals.frames_invalid,
              "forged": sum(e.get("control_forged", 0) for e in rec.epochs)}
    return rec.commits, totals, spy


class Hostile:
    """On the run's bus, without the key (and once with a genuine host's key, which it
    should not have, to check that a host may speak only for its own agents): forges,
    re-signs and replays what it hears."""

    def __init__(self, bus: MemoryTransport, key: bytes) -> None:
        self.bus = bus
        self.wrong = signer_key(new_key(), "h0")
        self.h0 = signer_key(key, "h0")  # a leaked host key: still only h0's agents
        self.heard: list[tuple[str, bytes]] = []
        self.sent = 0
        self.mine: set[bytes] = set()  # what it published itself (it hears that too)
        self.skip: set[int] = set()  # h0's own agents: h0's key may commit those
        bus.subscribe(f"swarm/{RUN}/**", self._on)

    def _put(self, key: str, wire: bytes) -> None:
        self.sent += 1
        self.mine.add(wire)
        self.bus.publish(key, wire)

    def _on(self, key: str, wire: bytes) -> None:
        if wire in self.mine or self.sent > 20_000:
            return
        payload, signer, _tag = msgpack.unpackb(wire)
        if "/radio/" in key:
            frames, _ = decode_batch(payload)
            busy = [encode_frame(Frame(f.epoch, f.phase, f.sender, _busy(f.body), f.clock))
                    for f in frames]
            nan = [encode_frame(Frame(f.epoch, f.phase, f.sender,
                                      ["beacon", float("nan"), float("nan")], f.clock))
                   for f in frames]
            future = [encode_frame(Frame(f.epoch + 1 + i, f.phase, f.sender, f.body, f.clock))
                      for f in frames for i in range(3)]
            for batch in (busy, nan, future):
                self._put(key, seal(self.wrong, key, RUN, signer, encode_batch(batch)))
                self._put(key, msgpack.packb([encode_batch(batch), "mallory", b""]))
            self._put(key, os.urandom(40))
            self._put(key, msgpack.packb({"wrong": "schema"}))
            self.heard.append((key, wire))
            if len(self.heard) > 30:  # replay something genuine from a while ago
                self._put(*self.heard[-30])
        elif key.endswith("/ctl/go"):
            (epoch,) = msgpack.unpackb(payload)
            everyone = [CommitRecord(a, Action.stay(), 0.0, 0, 0) for a in range(200)
                        if a not in self.skip]
            self._put(ctl_key(RUN, "commit"), seal(self.wrong, ctl_key(RUN, "commit"), RUN,
                                                   "h0", commits_to_wire("h0", epoch, everyone)))
            # with h0's key: h0 may not commit the others' agents
            self._put(ctl_key(RUN, "commit"), seal(self.h0, ctl_key(RUN, "commit"), RUN, "h0",
                                                   commits_to_wire("h0", epoch, everyone)))
            self._put(ctl_key(RUN, "stop"), seal(self.wrong, ctl_key(RUN, "stop"), RUN,
                                                 "world", small_to_wire()))
            self._put(ctl_key(RUN, "stop"), seal(self.h0, ctl_key(RUN, "stop"), RUN, "h0",
                                                 small_to_wire()))


def _busy(body: Any) -> Any:
    return [*body[:-1], True] if isinstance(body, list) and body else body


@pytest.mark.slow
def test_a_hostile_publisher_on_the_bus_changes_nothing() -> None:
    clean, clean_totals, _ = _run()
    attacked, totals, spy = _run(Hostile)
    assert spy.sent > 1000
    assert attacked == clean  # the same schedule, commit for commit
    # (a clean run rejects too: frames from senders no local agent can hear)
    assert totals["rejected"] - clean_totals["rejected"] > spy.sent // 4
    assert totals["forged"] > 0  # h0's commits for other hosts' agents were refused


def test_payload_of_unwraps_without_verifying() -> None:
    assert payload_of(seal(signer_key(new_key(), "h"), "k", RUN, "h", b"x")) == b"x"


def test_a_second_world_on_a_run_id_in_use_refuses_to_start() -> None:
    bus = virtual_bus()
    key = new_key()
    first = _net(bus, key=key, hosts=1)
    try:
        seen = SignedTransport(bus, RUN, key, "probe")
        assert seen.alive_tokens(world_token_key(RUN)) == [world_token_key(RUN)]
        with pytest.raises(ValueError, match=r"run id 'auth' is in use: another world"):
            _net(bus, key=key, hosts=1)
        # a world of another key is a stranger: it neither sees the claim nor is refused
        other = _net(bus, key=new_key(), hosts=1)
        assert first._claim.foreign >= 1  # its query did not verify: not answered
        other.close()
    finally:
        first.close()
        bus.loop.close()  # type: ignore[union-attr]


# ------------------------------------------------------------------ over Zenoh


def test_zenoh_answers_a_liveliness_query() -> None:
    import asyncio

    from transport.zenoh_transport import ZenohConfig, ZenohTransport, free_tcp_endpoint

    ep = free_tcp_endpoint()
    loop = asyncio.new_event_loop()
    a = ZenohTransport(ZenohConfig(mode="router", listen=(ep,)), loop)
    b = ZenohTransport(ZenohConfig(mode="client", connect=(ep,)), loop)
    try:
        a.declare_token(world_token_key("q1"))
        assert b.alive_tokens(world_token_key("q1"), 5.0) == [world_token_key("q1")]
        assert b.alive_tokens(world_token_key("q2"), 5.0) == []
    finally:
        b.close()
        a.close()
        loop.close()


def _world(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen([*SWARM, "run", "random_10", "--seed", "1", "--limit-time", "30",
                             "--quiet", *args], text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)


def _wait_for_token(endpoint: str, run: str) -> None:
    """Until the world of ``run`` holds its token (a liveliness query, retried)."""
    import asyncio

    from transport.base import TransportError
    from transport.zenoh_transport import ZenohConfig, ZenohTransport

    loop = asyncio.new_event_loop()
    for _ in range(12):  # the world may still be starting (a loaded machine): try again
        try:
            t = ZenohTransport(ZenohConfig(mode="client", connect=(endpoint,)), loop)
            break
        except TransportError:
            continue
    else:
        raise AssertionError(f"no router at {endpoint}")
    try:
        for _ in range(100):  # (the world's token is signed: its key ends in a MAC)
            if t.alive_tokens(f"{world_token_key(run)}/*", 0.2):
                return
        raise AssertionError(f"no world token for {run} at {endpoint}")
    finally:
        t.close()
        loop.close()


@pytest.mark.slow
def test_a_second_world_through_one_router_refuses_the_run_id(tmp_path: Path) -> None:
    from transport.zenoh_transport import free_tcp_endpoint

    ep = free_tcp_endpoint()
    first = _world(["--listen", ep, "--remote-hosts", "1", "--run-id", "busy",
                    "--key-file", str(tmp_path / "k"), "--out", str(tmp_path / "a")])
    try:
        _wait_for_token(ep, "busy")
        second = subprocess.run([*SWARM, "run", "random_10", "--connect", ep, "--run-id", "busy",
                                 "--key-file", str(tmp_path / "k"), "--out", str(tmp_path / "b")],
                                capture_output=True,
                                text=True, timeout=120)
        assert second.returncode == 2
        assert "run id 'busy' is in use: another world" in second.stderr
        assert "Traceback" not in second.stderr
        assert not (tmp_path / "b").exists()
    finally:
        first.kill()
        first.communicate(timeout=30)


def _certificates(tmp_path: Path) -> None:
    """A test CA, a server certificate for 127.0.0.1 signed by it, and a password file."""
    def ssl(*args: str) -> None:
        subprocess.run(["openssl", *args], check=True, capture_output=True, cwd=tmp_path,
                       timeout=60)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.crt",
        "-days", "1", "-subj", "/CN=swarm test CA")
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "srv.key", "-out", "srv.csr",
        "-subj", "/CN=localhost")
    (tmp_path / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n"
                                      "basicConstraints=CA:FALSE\n")
    ssl("x509", "-req", "-in", "srv.csr", "-CA", "ca.crt", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "srv.crt", "-days", "1", "-extfile", "ext.cnf")
    (tmp_path / "pw").write_text("s3cret\n")


def _tls_run(tmp_path: Path) -> tuple[str, Path, list[str]]:
    """Certificates and a password in ``tmp_path``, a free tls/ endpoint, the run's key
    file, and the options a connecting side gives (CA, user, password file)."""
    from transport.zenoh_transport import free_tcp_endpoint

    _certificates(tmp_path)
    port = free_tcp_endpoint().rsplit(":", 1)[1]
    key = tmp_path / "run.key"
    key_from_file(key)
    return (f"tls/127.0.0.1:{port}", key,
            ["--tls-ca", str(tmp_path / "ca.crt"), "--auth-user", "swarm",
             "--auth-password-file", str(tmp_path / "pw")])


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")
def test_a_run_over_tls_with_a_remote_host_gets_the_memory_digest(tmp_path: Path) -> None:
    ep, key, sec = _tls_run(tmp_path)
    world = _world(["--listen", ep, "--remote-hosts", "1", "--run-id", "tls", "--key-file",
                    str(key), "--tls-cert", str(tmp_path / "srv.crt"), "--tls-key",
                    str(tmp_path / "srv.key"), *sec, "--out", str(tmp_path / "out")])
    host = subprocess.Popen([*SWARM, "host", "--connect", ep, "--run-id", "tls", "--key-file",
                             str(key), *sec], text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    try:
        _, err = world.communicate(timeout=240)
        assert world.returncode == 0, err[-2000:]
        host.wait(timeout=60)
    finally:
        for p in (world, host):
            if p.poll() is None:
                p.kill()
                p.communicate(timeout=30)
    res = json.loads((tmp_path / "out" / "result.json").read_text())
    mem = run_once(RunSpec(scenario="random_10", seed=1, limit_time=30))
    assert res["schedule_digest"] == mem["schedule_digest"]


@pytest.mark.slow
def test_a_router_refuses_a_tls_listen_without_a_certificate(tmp_path: Path) -> None:
    r = subprocess.run([*SWARM, "router", "--listen", "tls/127.0.0.1:7447"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "needs --tls-cert and --tls-key" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")
def test_a_run_through_a_tls_router_with_passwords_gets_the_memory_digest(
        tmp_path: Path) -> None:
    # the router alone listens (TLS, user/password); world and a remote host connect to it
    ep, key, sec = _tls_run(tmp_path)
    dictionaries = set(Path(tempfile.gettempdir()).glob("swarm-usrpwd-*"))
    router = subprocess.Popen([*SWARM, "router", "--listen", ep, "--tls-cert",
                               str(tmp_path / "srv.crt"), "--tls-key", str(tmp_path / "srv.key"),
                               *sec], text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    world = host = None
    try:
        world = _world(["--connect", ep, "--remote-hosts", "1", "--run-id", "via-router",
                        "--key-file", str(key), *sec, "--out", str(tmp_path / "out")])
        host = subprocess.Popen([*SWARM, "host", "--connect", ep, "--run-id", "via-router",
                                 "--key-file", str(key), *sec], text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        _, err = world.communicate(timeout=240)
        assert world.returncode == 0, err[-2000:]
        host.wait(timeout=60)
    finally:
        stop_processes((world, host, router))
    assert router.returncode == 0  # SIGTERM: a clean stop, the password file removed
    assert set(Path(tempfile.gettempdir()).glob("swarm-usrpwd-*")) <= dictionaries
    res = json.loads((tmp_path / "out" / "result.json").read_text())
    mem = run_once(RunSpec(scenario="random_10", seed=1, limit_time=30))
    assert res["schedule_digest"] == mem["schedule_digest"]


def test_a_hold_counts_once_per_host_and_phase_and_a_garbled_one_is_counted() -> None:
    """A hold (ctl/hold) pushes the phase timeout past a host's emulated wait; it is
    signed, so a replay is genuine: each (host, phase) counts once, and a hold that does
    not validate (garbage, a phase beyond the cap, an absurd wait) is counted and ignored."""
    import numpy as np

    from swarm.runtime.base import OnAir
    from swarm.runtime.host import make_host
    from swarm.runtime.hostnode import HostNode
    from swarm.runtime.spec import HostSpec

    bus = virtual_bus()
    loop = bus.loop
    assert loop is not None
    node = HostNode(bus, loop, RUN, "h0", new_key())
    try:
        node.cfg = HostSpec.of("hoas-paln", {}, 0, max_phases=50)
        node.host, node._cells = make_host(node.cfg, [0], node.t, run=RUN, clock=loop.time)
        node.host.begin_epoch(3, OnAir(np.zeros(0, dtype=np.int64), np.zeros((0, 2)),
                                       np.zeros(0)), [])
        now = loop.time()
        node._on_hold("k", small_to_wire(3, 1, 5.0), "h1")
        assert node._hold_end == pytest.approx(now + 5.0)
        node._on_hold("k", small_to_wire(3, 1, 50.0), "h1")  # the same host and phase again
        node._on_hold("k", small_to_wire(2, 4, 90.0), "h1")  # an earlier epoch's
        assert node._hold_end == pytest.approx(now + 5.0)
        node._on_hold("k", small_to_wire(3, 2, 7.0), "h1")
        assert node._hold_end == pytest.approx(now + 7.0)
        for bad in (b"garbage", small_to_wire(3, 50, 1.0), small_to_wire(3, 5, -1.0),
                    small_to_wire(3, 5, 1e9), small_to_wire(3, "5", 1.0)):
            node._on_hold("k", bad, "h1")
        assert node.control_invalid == 5 and node._hold_end == pytest.approx(now + 7.0)
    finally:
        node.close()
        loop.close()
