"""Trust nothing unauthenticated: liveliness tokens, host names and the run id's claim
count only what carries the run's key (a token whose key holds a valid MAC, a signed
claim), so a session without the key changes nothing -- 30 host tokens and a world
token declared before the world starts leave the real host admitted and the real world
started -- and the claim of a run id is atomic: of two worlds that claim one id at once,
exactly one holds it, whatever the order of their steps.

Over the in-memory transport on a virtual clock (every interleaving of two claims, the
keyless tokens), then over real Zenoh sessions and processes (``slow``)."""

from __future__ import annotations

import asyncio
import itertools
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from scenarios.convert import world_setup
from scenarios.resolve import resolve_scenario
from swarm.runtime.backplane import host_token_key, world_token_key
from swarm.runtime.claim import ESTABLISHED, RunClaim, claim_key
from swarm.runtime.run import resolve_params
from swarm.runtime.security import Security
from swarm.runtime.spec import HostSpec
from swarm.runtime.worldnode import NetRuntime
from swarm.simulation import RunConfig, simulate
from swarm.testing import VirtualClockLoop
from tests.helpers import swarm_here
from transport.auth import SignedTransport, new_key
from transport.memory import MemoryTransport

RUN = "trust"


def _world(bus: MemoryTransport, loop: VirtualClockLoop, key: bytes, hosts: int = 2,
           run: str = RUN) -> NetRuntime:
    scen = resolve_scenario("random_10", 1)
    spec = HostSpec.of("greedy", resolve_params("greedy", {}, 30.0), 1, cell_km=8.0)
    return NetRuntime(spec, [a.id for a in scen.agents], local_hosts=hosts, transport=bus,
                      loop=loop, run_id=run, security=Security(key),
                      positions={a.id: (a.x, a.y) for a in scen.agents})


def _digest(rt: NetRuntime) -> list[object]:
    scen = resolve_scenario("random_10", 1)
    _, rec = simulate(world_setup(scen), RunConfig(limit_time=15.0), rt)
    return sorted((e, a, str(act)) for e, a, act in rec.commits)


def _clean() -> list[object]:
    loop = VirtualClockLoop()
    rt = _world(MemoryTransport(loop=loop), loop, new_key())
    try:
        return _digest(rt)
    finally:
        rt.close()
        loop.close()


# ------------------------------------------------------------------ keyless tokens
def test_keyless_host_and_world_tokens_change_nothing() -> None:
    """A stranger's tokens, plain and with a forged tag, for 30 would-be hosts (the
    world's local hosts' own names among them) and for the world, declared before the
    world starts: the world claims the id, admits its own hosts and runs the clean
    schedule; the forged tokens are counted."""
    clean = _clean()
    loop = VirtualClockLoop()
    bus = MemoryTransport(loop=loop)
    strangers = [bus.declare_token(host_token_key(RUN, f"h{k}")) for k in range(30)]
    strangers += [bus.declare_token(f"{host_token_key(RUN, f'x{k}')}/{'ab' * 16}")
                  for k in range(30)]
    strangers += [bus.declare_token(world_token_key(RUN)),
                  bus.declare_token(f"{world_token_key(RUN)}/{'cd' * 16}")]
    rt = _world(bus, loop, new_key())
    try:
        assert sorted(rt.hosts_alive) == ["h0", "h1"]
        assert _digest(rt) == clean
        assert rt.t.tokens_rejected >= 30  # the forged tags (plain keys are not even seen)
    finally:
        rt.close()
        for s in strangers:
            s.close()
        loop.close()


def test_a_keyless_claim_does_not_hold_the_run_id() -> None:
    """A stranger's queryable answering every claim ("established", in any shape) and a
    stranger's own claim make no world yield."""
    loop = VirtualClockLoop()
    bus = MemoryTransport(loop=loop)
    import msgpack

    fake = bus.declare_queryable(claim_key(RUN), lambda _p: msgpack.packb(
        [msgpack.packb(["answer", b"\x00", ESTABLISHED, b"\x00"]), "world", b"\x00" * 16]))
    rt = _world(bus, loop, new_key(), hosts=1)
    try:
        assert rt._claim.state == ESTABLISHED and rt._claim.foreign == 1
    finally:
        rt.close()
        fake.close()
        loop.close()


def test_a_host_token_names_its_signer() -> None:
    """A key holder signs only tokens of its own name; a tag is bound to the key, the run
    id and the token's key expression."""
    bus = MemoryTransport()
    key = new_key()
    h0 = SignedTransport(bus, RUN, key, "h0")
    seen: list[tuple[str, bool]] = []
    SignedTransport(bus, RUN, key, "world").subscribe_liveliness(
        host_token_key(RUN, "*"), lambda k, alive: seen.append((k, alive)))
    tok = h0.declare_token(host_token_key(RUN, "h0"))
    with pytest.raises(ValueError, match="is not 'h0'"):
        h0.declare_token(host_token_key(RUN, "h1"))
    other_run = SignedTransport(bus, "other", key, "h2")
    bus.declare_token(other_run.token_key(host_token_key(RUN, "h2")))  # tag of another run
    assert seen == [(host_token_key(RUN, "h0"), True)]
    tok.close()
    assert seen[-1] == (host_token_key(RUN, "h0"), False)


# ------------------------------------------------------------------ the claim
STEPS = ("declare", "ask", "decide")


def _play(claims: list[RunClaim], order: tuple[int, ...], ask_s: float
          ) -> tuple[dict[int, list[tuple[bytes, str]]], dict[int, bool]]:
    """Step the claims in ``order`` (each claim's steps in STEPS order): what each asking
    claim saw, and whether each holds the run id once it decided."""
    step = [0] * len(claims)
    seen: dict[int, list[tuple[bytes, str]]] = {}
    held: dict[int, bool] = {}
    for c in order:
        what = STEPS[step[c]]
        step[c] += 1
        if what == "declare":
            claims[c].declare()
        elif what == "ask":
            seen[c] = claims[c].ask(ask_s)
        else:
            held[c] = claims[c].decide(seen[c])
    return seen, held


def _interleavings(n: int) -> Iterator[tuple[int, ...]]:
    """Every order of ``n`` claimants' three steps (each claimant's in its own order)."""
    yield from set(itertools.permutations([c for c in range(n) for _ in STEPS]))


@pytest.mark.parametrize("nonces", [(b"\x01", b"\x02"), (b"\x02", b"\x01"),
                                    (b"\x03", b"\x01", b"\x02")])
def test_of_claims_made_at_once_exactly_one_holds_the_run_id(nonces: tuple[bytes, ...]) -> None:
    """Every interleaving of the claimants' declare / ask / decide (20 orders for two, 1680
    for three): exactly one is established, and a later claim yields to it."""
    key = new_key()
    orders = list(_interleavings(len(nonces)))
    assert len(orders) == {2: 20, 3: 1680}[len(nonces)]
    for order in orders:
        bus = MemoryTransport()
        claims = [RunClaim(bus, RUN, key, nonce=n) for n in nonces]
        _seen, held = _play(claims, order, 1.0)
        assert sum(held.values()) == 1, (order, held)
        late = RunClaim(bus, RUN, key, nonce=b"\x00")  # the smallest nonce, but late
        assert not late.claim(1.0), order
        for c in claims:
            c.close()


def test_a_yielded_claim_leaves_the_id_to_the_next_world() -> None:
    key = new_key()
    bus = MemoryTransport()
    first = RunClaim(bus, RUN, key)
    assert first.claim(1.0)
    second = RunClaim(bus, RUN, key, nonce=b"\x00")  # the smallest nonce, but late
    assert not second.claim(1.0) and second.state == "yielded"
    first.close()  # the world that held it ended (the yielded claim is still leaving)
    assert RunClaim(bus, RUN, key, nonce=b"\x01").claim(1.0)


@pytest.mark.parametrize("run_id", ["*", "a/b", "**", "", "x" * 65, "a b", "$x", "-lead"])
def test_a_run_id_or_host_name_that_is_not_one_key_chunk_is_one_line(
        run_id: str, tmp_path: Path) -> None:
    p = swarm_here("run", "random_10", "--transport", "memory", "--limit-time", "10",
                   f"--run-id={run_id}", "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert p.stderr.startswith(f"swarm: error: --run-id {run_id!r}: 1 to 64 letters"), p.stderr
    key = tmp_path / "k"
    key.write_text("ab" * 32 + "\n")
    key.chmod(0o600)
    for args in ([f"--run-id={run_id}"], ["--run-id", "ok", f"--name={run_id}"]):
        p = swarm_here("host", "--connect", "tcp/127.0.0.1:9", "--key-file", str(key), *args)
        assert p.returncode == 2 and "1 to 64 letters" in p.stderr, p.stderr


@pytest.mark.parametrize("value", ["inf", "nan", "0", "-1", "1e300"])
def test_a_join_timeout_that_is_not_finite_and_positive_is_one_line(value: str,
                                                                   tmp_path: Path) -> None:
    key = tmp_path / "k"
    key.write_text("ab" * 32 + "\n")
    key.chmod(0o600)
    for p in (swarm_here("host", "--connect", "tcp/127.0.0.1:9", "--run-id", "r",
                         "--key-file", str(key), "--join-timeout", value),
              swarm_here("run", "--processes", "1", "--join-timeout", value, "--out",
                         str(tmp_path / "out"))):
        assert p.returncode == 2 and p.stderr.strip().splitlines()[-1].startswith(
            "swarm: error: --join-timeout must be > 0 and at most 86400 seconds"), p.stderr
        assert "Traceback" not in p.stderr
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ over Zenoh
SWARM = [sys.executable, "-m", "tools.commands.cli"]


def _zenoh_pair(n: int) -> tuple[list[object], asyncio.AbstractEventLoop]:
    from transport.zenoh_transport import ZenohConfig, ZenohTransport, free_tcp_endpoint

    ep = free_tcp_endpoint()
    loop = asyncio.new_event_loop()
    router = ZenohTransport(ZenohConfig(mode="router", listen=(ep,)), loop)
    clients = [ZenohTransport(ZenohConfig(mode="client", connect=(ep,)), loop)
               for _ in range(n)]
    return [router, *clients], loop


@pytest.mark.slow
@pytest.mark.parametrize("order", [
    (0, 1, 0, 1, 0, 1),  # both declared before either asks: each sees the other
    (0, 0, 1, 1, 0, 1),  # A asks before B declared: B sees A; A learns of B from its query
    (0, 0, 0, 1, 1, 1),  # A established before B claims
    (1, 1, 0, 0, 1, 0),
])
def test_two_worlds_claiming_at_once_over_zenoh_leave_one(order: tuple[int, ...]) -> None:
    sessions, loop = _zenoh_pair(2)
    key = new_key()
    try:
        claims = [RunClaim(t, RUN, key, nonce=n)  # type: ignore[arg-type]
                  for t, n in zip(sessions[1:], (b"\x05", b"\x02"), strict=True)]
        seen, held = _play(claims, order, 5.0)
        assert sum(held.values()) == 1, (order, held, seen)
        for c in claims:
            c.close()
    finally:
        for t in reversed(sessions):
            t.close()  # type: ignore[attr-defined]
        loop.close()


def _keyless_session(endpoint: str) -> object:
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "60000")  # the router may still be starting
    return zenoh.open(conf)


def _start(*args: str, log: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen([*SWARM, *args], stdout=log.open("wb"), stderr=subprocess.STDOUT,
                            start_new_session=True)


@pytest.mark.slow
def test_a_stock_zenoh_session_without_the_key_changes_nothing(tmp_path: Path) -> None:
    """The issue's denial of service, with real processes: a router; a stock Zenoh client
    (no key) declares 30 host tokens and the world's token of the run id; then the world
    (waiting for one remote host) and the host start. The world starts, the host joins,
    the run ends with the digest of the same run in memory."""
    from transport.zenoh_transport import free_tcp_endpoint

    ep = free_tcp_endpoint()
    key = tmp_path / "run.key"
    key.write_text(os.urandom(32).hex() + "\n")
    key.chmod(0o600)
    router = _start("router", "--listen", ep, log=tmp_path / "router.log")
    procs = [router]
    try:
        stranger = _keyless_session(ep)
        lv = stranger.liveliness()  # type: ignore[attr-defined]
        tokens = [lv.declare_token(f"swarm/dos/alive/host/r{k}") for k in range(30)]
        tokens.append(lv.declare_token("swarm/dos/alive/world"))
        tokens.append(lv.declare_token("swarm/dos/alive/world/" + "ef" * 16))
        world = _start("run", "random_10", "--seed", "1", "--limit-time", "15", "--quiet",
                       "--connect", ep, "--run-id", "dos", "--key-file", str(key),
                       "--remote-hosts", "1", "--out", str(tmp_path / "out"),
                       log=tmp_path / "world.log")
        host = _start("host", "--connect", ep, "--run-id", "dos", "--key-file", str(key),
                      "--name", "r1", log=tmp_path / "host.log")
        procs += [world, host]
        assert world.wait(240) == 0, (tmp_path / "world.log").read_text()
        assert host.wait(60) == 0, (tmp_path / "host.log").read_text()
        for t in tokens:
            t.undeclare()
        stranger.close()  # type: ignore[attr-defined]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(30)
    doc = json.loads((tmp_path / "out" / "result.json").read_text())
    mem = swarm_here("run", "random_10", "--seed", "1", "--limit-time", "15", "--quiet",
                     "--transport", "memory", "--out", str(tmp_path / "mem"))
    assert f"digest {doc['schedule_digest'][:12]}" in mem.stdout
    assert doc["status"] == "complete" and doc["epochs"][-1]["hosts_alive"] == 1


@pytest.mark.slow  # a minute: both sides wait their default 60 s
def test_a_host_with_another_key_says_so(tmp_path: Path) -> None:
    """A host whose --key-file is not the run's never takes the world's token for one
    (its MAC does not verify): it warns at once, and at its join timeout it exits 2
    naming the key, instead of exiting 0 with "the world went away". When the world gives
    up first (as under the defaults: both wait 60 s, and the world started first; here
    10 s and 15 s) both say why: the host names its key, the world the host tokens of
    another key it saw."""
    from transport.zenoh_transport import free_tcp_endpoint

    ep = free_tcp_endpoint()
    keys = []
    for name in ("world.key", "host.key"):
        k = tmp_path / name
        k.write_text(os.urandom(32).hex() + "\n")
        k.chmod(0o600)
        keys.append(k)
    world = _start("run", "random_10", "--limit-time", "15", "--quiet", "--listen", ep,
                   "--run-id", "wk", "--key-file", str(keys[0]), "--remote-hosts", "1",
                   "--join-timeout", "10", "--out", str(tmp_path / "out"),
                   log=tmp_path / "world.log")
    try:
        host = subprocess.run([*SWARM, "host", "--connect", ep, "--run-id", "wk",
                               "--key-file", str(keys[1]), "--join-timeout", "15"],
                              capture_output=True, text=True, timeout=240)
        assert world.wait(120) == 2
    finally:
        if world.poll() is None:
            world.kill()
            world.wait(30)
    lines = host.stderr.strip().splitlines()
    assert host.returncode == 2, host.stderr
    assert "Traceback" not in host.stderr
    assert any("is not signed with this --key-file" in ln for ln in lines[:-1]), lines
    assert lines[-1].startswith("swarm: error: host ") and "its token is not signed with " \
        "this --key-file: the key is not that run's" in lines[-1], lines
    said = (tmp_path / "world.log").read_text().strip().splitlines()
    assert said[-1].startswith("swarm: error: only 0 of 1 agent hosts joined run wk within "
                               "10 s") and "1 host token(s) not signed with this run's key " \
        "were seen (a host started with another --key-file?)" in said[-1], said
    assert "Traceback" not in "\n".join(said)


def _first_to_end(procs: list[subprocess.Popen[bytes]], timeout_s: float) -> int:
    """The index of the first of ``procs`` to end (each waited for in turn, briefly)."""
    for _ in range(int(timeout_s / 0.2)):
        for i, p in enumerate(procs):
            try:
                p.wait(0.1)
                return i
            except subprocess.TimeoutExpired:
                continue
    raise AssertionError("none ended")


@pytest.mark.slow
def test_two_worlds_started_together_on_one_router_leave_one(tmp_path: Path) -> None:
    """Two `swarm run` of one run id and key through one router, started together (three
    times), each waiting for one remote host: one says the id is in use and ends; the host
    joins the other, which runs to its end. (Before, both ran: the second never got a
    host, or both got frames they rejected.)"""
    from transport.zenoh_transport import free_tcp_endpoint

    ep = free_tcp_endpoint()
    key = tmp_path / "run.key"
    key.write_text(os.urandom(32).hex() + "\n")
    key.chmod(0o600)
    router = _start("router", "--listen", ep, log=tmp_path / "router.log")
    procs = [router]
    try:
        for k in range(3):
            run = f"twin{k}"
            worlds = [_start("run", "random_10", "--limit-time", "10", "--quiet", "--connect",
                             ep, "--run-id", run, "--key-file", str(key), "--remote-hosts",
                             "1", "--out", str(tmp_path / f"o{k}{j}"),
                             log=tmp_path / f"w{k}{j}.log") for j in range(2)]
            procs += worlds
            lost = _first_to_end(worlds, 240)
            log = (tmp_path / f"w{k}{lost}.log").read_text()
            assert worlds[lost].returncode == 2 and f"run id '{run}' is in use" in log, log
            host = _start("host", "--connect", ep, "--run-id", run, "--key-file", str(key),
                          log=tmp_path / f"h{k}.log")
            procs.append(host)
            won = worlds[1 - lost]
            assert won.wait(240) == 0, (tmp_path / f"w{k}{1 - lost}.log").read_text()
            assert host.wait(60) == 0, (tmp_path / f"h{k}.log").read_text()
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(30)
