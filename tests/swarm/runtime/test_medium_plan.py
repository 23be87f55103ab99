"""The host's radio plan over a shared medium, on small hand-built scenes: the plan
delivers what the medium decides for every frame of the phase on the air (wanted or not),
each delivery's delay enters the receiver's causal clock as ``--latency-ms`` does, a host
waits for every frame (or silence) of its context before it decides, failures and
partitions come on top of the medium, and hosts that know only their context (in virtual
time) plan what one host of everyone plans."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import pytest

from scenarios.convert import world_setup
from scenarios.generate import generate
from swarm.agent.actions import Action
from swarm.agent.algorithm import Algorithm, Params, Received, Step
from swarm.agent.views import EpochView, Kind
from swarm.radio import Partition, RadioConfig, RadioFailure, make_radio
from swarm.radio.channel import Medium, Receivers, Transmissions, load_profile
from swarm.radio.channel.budget import tx_power_for_radius
from swarm.radio.channel.profiles import shipped_document
from swarm.runtime.base import OnAir
from swarm.runtime.host import AgentHost
from swarm.runtime.memory import MemoryRuntime
from swarm.runtime.spec import HostSpec
from swarm.runtime.worldnode import NetRuntime
from swarm.simulation import RunConfig, simulate
from swarm.testing import VirtualClockLoop, me, view
from swarm.testing.fakes import Ping
from transport.frame import Frame, decode_batch, encode_batch, encode_frame
from transport.memory import MemoryTransport

SEED = 4
RADIUS = 1.0  # km
#: wifi with every frame ready at the phase start and no fading: the post-idle rule makes
#: frames of one phase start together, so two equally strong ones collide for certain
SYNC = shipped_document("wifi") | {"name": "wifi-sync", "broadcast_jitter_s": 0.0,
                                   "fading": {"model": "none"}}


class Chatter(Algorithm):
    """Says Ping(phase) every phase unless it is ``quiet`` (then it says nothing, without
    standing); listens to ``wants`` (default: anyone); commits stay at phase 3."""

    name: ClassVar[str] = "chatter-test"
    messages: ClassVar[tuple[type, ...]] = (Ping,)
    quiet: ClassVar[frozenset[int]] = frozenset()
    wants: ClassVar[dict[int, frozenset[int]]] = {}

    def on_epoch_start(self, view: EpochView) -> Step:
        self.heard: list[list[int]] = []
        return self._say(0)

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        self.heard.append([r.sender for r in inbox])
        return self._say(len(self.heard))

    def _say(self, n: int) -> Step:
        return Step(send=None if self.agent_id in self.quiet else Ping(n),
                    expect=self.wants.get(self.agent_id),
                    commit=Action.stay() if n == 3 else None)


def _chatter(quiet: Sequence[int] = (), wants: dict[int, frozenset[int]] | None = None
             ) -> type[Chatter]:
    return type("C", (Chatter,), {"quiet": frozenset(quiet), "wants": wants or {}})


def _hosts(algo: type[Algorithm], radio: RadioConfig, xy: Sequence[tuple[float, float]],
           shards: Sequence[Sequence[int]]) -> tuple[list[AgentHost], list[dict[int, Any]]]:
    """One host per shard, every agent on the air at ``xy`` (km), radius RADIUS; the CPU
    is left out of the causal clock. Returns the hosts and, per host, the plan of each
    phase as {phase: {(receiver, sender), ...}}."""
    spec = HostSpec(algo, Params(), SEED, radio=radio, cpu_scale=0.0, hop_s=0.0)
    ids = np.arange(len(xy), dtype=np.int64)
    on_air = OnAir(ids, np.array(xy, dtype=float), np.full(len(xy), RADIUS))
    views = [view(me(int(a), Kind.WORKER, x, y, radius=RADIUS), [], [])
             for a, (x, y) in zip(ids, xy, strict=True)]
    hosts, plans = [], []
    for shard in shards:
        plan: dict[int, Any] = {}

        def trace(_e: int, phase: int, agent: int | None, what: object,
                  plan: dict[int, Any] = plan) -> None:
            if agent is None:
                plan[phase] = set(what)  # type: ignore[call-overload]

        h = AgentHost(spec, shard, make_radio(radio, SEED), trace=trace)
        h.begin_epoch(0, on_air, views)
        hosts.append(h)
        plans.append(plan)
    return hosts, plans


def _lockstep(hosts: list[AgentHost]) -> list[list[dict[str, list[bytes]]]]:
    """Every host's frames to every host, phase by phase; what each host sent, by phase."""
    outs = [h.start() for h in hosts]
    sent = [[o] for o in outs]
    while any(h.pending for h in hosts) and not all(h.capped for h in hosts):
        for out in outs:
            for frames in out.values():
                for h in hosts:
                    h.receive(encode_batch(frames))
        outs = [h.step() for h in hosts]
        for k, o in enumerate(outs):
            sent[k].append(o)
    return sent


def _frames(out: dict[str, list[bytes]]) -> list[Frame]:
    return [f for v in out.values() for f in decode_batch(encode_batch(v))[0]]


def test_the_plan_delivers_what_the_medium_decides_and_the_delay_enters_the_clock() -> None:
    xy = [(0.0, 0.0), (0.4, 0.0), (0.8, 0.1), (0.2, 0.7), (1.1, 0.9), (0.5, -0.9)]
    hosts, plans = _hosts(_chatter(), RadioConfig(profile="wifi"), xy, [range(6)])
    sent = _lockstep(hosts)
    # phase 0 by hand: every agent's Ping(0) is on the air, ready at its keyed jitter
    prof = load_profile("wifi")
    medium = Medium(prof, SEED, radius_km=RADIUS)
    ids = np.arange(6, dtype=np.int64)
    x_m, y_m = np.array(xy)[:, 0] * 1e3, np.array(xy)[:, 1] * 1e3
    nbytes = np.array([len(encode_frame(Frame(0, 0, a, ["Ping", 0], 0.0))) for a in range(6)])
    tx = Transmissions(ids, x_m, y_m, nbytes, medium.broadcast_jitter_s(0, 0, ids),
                       np.full(6, tx_power_for_radius(prof, RADIUS)))
    out = medium.run(0, 0, tx, Receivers(ids, x_m, y_m))
    want = {(int(r), int(ids[t])) for t, r, d in zip(out.tx, out.receiver, out.delivered,
                                                       strict=True) if d}
    assert plans[0][0] == want
    assert 0 < len(want) < 30  # this scene loses some frames, not all
    # each receiver's clock after phase 1 (the clock its phase-1 frame carries): the latest
    # reception end of the frames it consumed (no CPU, no hop)
    end: dict[int, float] = {}
    for r, d, e in zip(out.receiver, out.delivered, out.end_s, strict=True):
        if d:
            end[int(r)] = max(end.get(int(r), 0.0), float(e))
    clocks = {f.sender: f.clock for f in _frames(sent[0][1])}
    assert clocks == {a: end.get(a, 0.0) for a in range(6)}
    assert max(clocks.values()) > prof.airtime_s(int(nbytes[0]))


@pytest.mark.parametrize("two_hosts", [False, True])
def test_a_frame_the_receiver_does_not_want_still_collides_with_the_one_it_wants(
        two_hosts: bool) -> None:
    # 0 listens to 1 only; 1 and 2 are equally far from it and start together: they collide
    xy = [(0.0, 0.0), (-0.5, 0.0), (0.5, 0.0)]
    shards = [[0, 1], [2]] if two_hosts else [[0, 1, 2]]
    wants = {0: frozenset({1})}
    radio = RadioConfig(profile=SYNC)
    _h, both = _hosts(_chatter(quiet=[0], wants=wants), radio, xy, shards)
    _lockstep(_h)
    _h, alone = _hosts(_chatter(quiet=[0, 2], wants=wants), radio, xy, shards)
    _lockstep(_h)
    for phase in (1, 2):  # 0 listens to 1 alone from phase 1 on
        assert (0, 1) not in both[0][phase]
        assert (0, 1) in alone[0][phase]


def test_a_host_decides_only_once_it_knows_every_frame_or_silence_of_its_context() -> None:
    xy = [(0.0, 0.0), (-0.5, 0.0), (0.5, 0.0)]
    hosts, plans = _hosts(_chatter(quiet=[0, 2]), RadioConfig(profile=SYNC), xy,
                          [[0, 1], [2]])
    outs = [h.start() for h in hosts]
    for frames in outs[0].values():
        hosts[0].receive(encode_batch(frames))
    assert hosts[0].ready_at() is None  # 2's phase-0 frame (or silence) is not in yet
    assert hosts[0].waiting_for() == frozenset()  # nobody it is waiting for speaks
    silence = _frames(outs[1])
    assert [(f.sender, f.body) for f in silence] == [(2, None)]  # says it is silent
    assert hosts[1].counters.frames_sent == 0 and hosts[1].counters.frames_wire == 1
    for frames in outs[1].values():
        hosts[0].receive(encode_batch(frames))
    assert hosts[0].ready_at() is not None
    assert plans[0][0] == {(0, 1)}  # and 1 alone is on the air: 0 hears it


def test_a_failed_radio_is_off_the_air_but_a_partitioned_one_still_interferes() -> None:
    xy = [(0.0, 0.0), (-0.5, 0.0), (0.5, 0.0)]
    algo = _chatter(quiet=[0])
    failed = RadioConfig(profile=SYNC, failures=(RadioFailure(agent=2, from_epoch=0,
                                                              to_epoch=1),))
    _h, plan = _hosts(algo, failed, xy, [[0, 1, 2]])
    _lockstep(_h)
    assert (0, 1) in plan[0][0]  # 2 sends nothing: 1 gets through
    cut = RadioConfig(profile=SYNC, partitions=(Partition(from_epoch=0, to_epoch=1,
                                                          agents=(2,)),))
    _h, plan = _hosts(algo, cut, xy, [[0, 1, 2]])
    _lockstep(_h)
    assert (0, 1) not in plan[0][0] and (0, 2) not in plan[0][0]  # 2's frame is still there


def _net_vs_memory(profile: str, *, scale: float, hosts: int, limit: float,
                   timeout_s: float = 2.0, time_scale: float = 1.0
                   ) -> tuple[Any, Any, NetRuntime]:
    scen = generate("random_1", 0, scale=scale)
    spec = HostSpec.of("hoas-paln", {}, 0, radio=RadioConfig(profile=profile),
                       cell_km=8.0, phase_timeout_s=timeout_s, cpu_scale=0.0, hop_s=0.0,
                       time_scale=time_scale)
    ids = [a.id for a in scen.agents]
    _, mem = simulate(world_setup(scen), RunConfig(limit_time=limit), MemoryRuntime(spec, ids))
    loop = VirtualClockLoop()
    rt = NetRuntime(spec, ids, local_hosts=hosts, transport=MemoryTransport(loop=loop),
                    loop=loop, positions={a.id: (a.x, a.y) for a in scen.agents})
    try:
        _, net = simulate(world_setup(scen), RunConfig(limit_time=limit), rt)
    finally:
        rt.close()
        loop.close()
    return mem, net, rt


def test_hosts_that_know_only_their_context_plan_what_one_host_of_everyone_plans() -> None:
    # 400 agents on 60 km under LoRa (the knowledge range is 21 km): four hosts in virtual
    # time, each subscribed to the cells of its context only
    mem, net, rt = _net_vs_memory("lora-sf7", scale=4, hosts=4, limit=20)
    assert sorted(net.commits) == sorted(mem.commits) and len(mem.commits) > 50
    # with the CPU left out, every delivery's delay alike: the same critical paths
    assert [e["critical_s"] for e in net.epochs] == [e["critical_s"] for e in mem.epochs]
    assert not any(e.get("phase_timeouts") for e in net.epochs)
    ctx = [len(n.host.listen_cells() or ()) for n in rt.local if n.host is not None]
    on_air = net.epochs[-1]["agents"]
    assert all(0 < len(n.host._remote) < on_air for n in rt.local if n.host is not None)
    assert all(c > 0 for c in ctx)


def test_an_emulated_delay_far_beyond_the_phase_timeout_never_times_out() -> None:
    # lora-sf12: up to 256 s of broadcast jitter and 1.6 s of airtime per frame, a 0.5 s
    # phase timeout: every wait is a hold the hosts announce, no phase times out, and the
    # world's safety cap on an epoch (every phase timing out) counts from the last hold
    mem, net, _rt = _net_vs_memory("lora-sf12", scale=1, hosts=3, limit=20, timeout_s=0.5)
    assert sorted(net.commits) == sorted(mem.commits)
    assert [e["critical_s"] for e in net.epochs] == [e["critical_s"] for e in mem.epochs]
    assert not any(e.get("phase_timeouts") for e in net.epochs)
    assert max(e["wall_s"] for e in net.epochs) > 8.0  # virtual seconds: it did wait
    # at time scale 0 nothing is waited for: the same commits and critical paths, and no
    # virtual time passes
    _mem, fast, _rt0 = _net_vs_memory("lora-sf12", scale=1, hosts=3, limit=20, timeout_s=0.5,
                                      time_scale=0.0)
    assert sorted(fast.commits) == sorted(mem.commits)
    assert [e["critical_s"] for e in fast.epochs] == [e["critical_s"] for e in mem.epochs]
    assert max(e["wall_s"] for e in fast.epochs) == 0.0
