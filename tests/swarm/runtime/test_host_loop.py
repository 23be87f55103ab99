"""The one agent-host loop, driven by hand: buffering, the radio plan drawn once, waiting,
timeouts and late frames; and the networked runtime over the in-memory transport in
virtual time (deterministic: no Zenoh, no wall clock)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import pytest

from swarm.agent.actions import Action
from swarm.agent.algorithm import Algorithm, Params, Received, Step
from swarm.agent.views import EpochView
from swarm.radio import RadioConfig
from swarm.runtime.host import AgentHost
from swarm.runtime.spec import HostSpec
from swarm.simulation import RunConfig, simulate, simulate_in_memory
from swarm.testing.fakes import Echo, Ping
from tests.helpers import begun_host, host_spec, ids_of, net_in_virtual_time, virtual_bus, world_of
from transport.frame import Frame, encode_batch, encode_frame


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _host(radio: RadioConfig, clock: Clock | None = None, *,
          positions: Sequence[tuple[float, float]] = ((0, 0), (1, 0), (2, 0)),
          seed: int = 3) -> AgentHost:
    """Agents 0 and 1 are local; agent 2 is someone else's, in range of both. Frames are
    held their emulated delay in real time (time scale 1)."""
    return begun_host(HostSpec(Echo, Params(), 0, time_scale=1.0), [0, 1], positions, radio,
                      radio_seed=seed, clock=clock or Clock())


def _frame(sender: int, phase: int, epoch: int = 0) -> bytes:
    return encode_batch([encode_frame(Frame(epoch, phase, sender, ["Ping", phase]))])


def _feed(host: AgentHost, out: dict[str, list[bytes]]) -> None:
    for frames in out.values():
        host.receive(encode_batch(frames))


def test_a_frame_of_a_later_phase_is_buffered_and_delivered_in_its_phase() -> None:
    host = _host(RadioConfig())
    out = host.start()
    host.receive(_frame(2, 1))  # agent 2 is one phase ahead
    assert host.counters.frames_early == 1
    host.receive(_frame(2, 0))
    _feed(host, out)
    assert host.ready_at() == 0.0
    out = host.step()  # phase 0 delivered: everyone heard everyone
    assert host.logic[0].heard == [[1, 2]]  # type: ignore[attr-defined]
    _feed(host, out)
    assert host.waiting_for() == frozenset()  # 2's phase-1 frame was already in
    host.step()
    assert host.logic[0].heard[1] == [1, 2]  # type: ignore[attr-defined]


def test_stale_foreign_and_unheard_frames_are_counted_not_buffered() -> None:
    host = _host(RadioConfig(), positions=((0, 0), (1, 0), (2, 0), (50, 50)))
    host.start()
    host.receive(_frame(2, 0, epoch=1))  # another epoch
    host.receive(_frame(3, 0))  # on the air but out of every local agent's range
    host.receive(_frame(9, 0))  # not on the air at all
    host.receive(b"\x01garbage")
    c = host.counters
    # only the frame from nobody on the air is a rejection; the others are benign
    assert (c.frames_rejected, c.frames_ahead, c.frames_unheard, c.frames_invalid,
            c.frames_early) == (1, 1, 1, 1, 0)
    host.receive(_frame(2, 0))
    host.receive(_frame(2, 0))  # a replay overwrites, it does not grow the buffer
    assert host.waiting_for() == {0, 1}  # our own agents' frames, not yet looped back


def test_a_lost_frame_is_neither_awaited_nor_delivered() -> None:
    # with loss 0.5 the draw for (sender, receiver, epoch, phase) decides once, when the
    # phase is planned: the host does not wait for what the radio will drop
    host = _host(RadioConfig(loss=0.5))
    out = host.start()
    radio = host.radio
    lost = {(s, r): bool(radio.hear(np.array([s]), np.array([r]), 0).lost[0])
            for s in (0, 1, 2) for r in (0, 1) if s != r}
    assert any(lost.values()) and not all(lost.values())
    assert host.waiting_for() == {s for (s, _r), x in lost.items() if not x}
    _feed(host, out)
    host.receive(_frame(2, 0))
    host.step()
    for r in (0, 1):
        heard = host.logic[r].heard[0]  # type: ignore[attr-defined]
        assert heard == sorted(s for s in (0, 1, 2) if s != r and not lost[(s, r)])
    drops = sum(lost.values())
    assert host.counters.frames_dropped == drops
    assert host.counters.frames_delivered == len(lost) - drops


def test_the_host_is_ready_once_the_last_frame_has_its_latency_behind_it() -> None:
    clock = Clock()
    host = _host(RadioConfig(latency_ms=20.0), clock)
    out = host.start()
    _feed(host, out)
    assert host.ready_at() is None  # agent 2 has not spoken
    clock.now = 0.005
    host.receive(_frame(2, 0))
    assert host.ready_at() == pytest.approx(0.025)


def test_at_the_timeout_a_frame_still_in_flight_is_late_and_withheld() -> None:
    clock = Clock()
    host = _host(RadioConfig(latency_ms=20.0), clock)
    out = host.start()
    _feed(host, out)  # 0 and 1 arrive at t = 0: due at 0.02
    clock.now = 0.010
    host.receive(_frame(2, 0))  # due at 0.03
    clock.now = 0.025  # the driver gives up here
    host.step(timed_out=True)
    assert host.counters.phase_timeouts == 1
    assert host.counters.frames_late == 2  # 2 -> 0 and 2 -> 1
    assert host.logic[0].heard == [[1]]  # type: ignore[attr-defined]


def test_agents_undecided_at_the_phase_cap_stay_and_count() -> None:
    host = begun_host(HostSpec(Echo, Params(), 0, max_phases=2), [0, 1], [(0.0, 0.0), (1.0, 0.0)])
    out = host.start()
    while host.pending and not host.capped:
        _feed(host, out)
        out = host.step()
    assert host.capped and out == {}
    assert {a: c.action for a, c in host.commits.items()} == {0: Action.stay(), 1: Action.stay()}
    assert host.counters.phase_timeouts == 2


# ------------------------------------------------ the networked runtime in virtual time
def _net_run(radio: dict[str, Any], *, hosts: int = 3, drop: Any = None,
             timeout_s: float = 2.0, time_scale: float = 1.0
             ) -> tuple[list[dict[str, Any]], list[tuple[int, int, Action]]]:
    setup, bus = world_of("random_10", 1), virtual_bus(drop)
    rt = net_in_virtual_time(host_spec("hoas-paln", 1, limit_time=180.0, cell_km=8.0,
                                       radio=RadioConfig.model_validate(radio),
                                       phase_timeout_s=timeout_s, time_scale=time_scale),
                             setup, bus, hosts=hosts)
    try:
        _, rec = simulate(setup, RunConfig(limit_time=30.0), rt)
    finally:
        rt.close()
        bus.loop.close()  # type: ignore[union-attr]
    return rec.epochs, rec.commits


def _memory_commits(radio: dict[str, Any]) -> list[tuple[int, int, Action]]:
    _, rec = simulate_in_memory(world_of("random_10", 1),
                                host_spec("hoas-paln", 1, limit_time=180.0, cell_km=8.0,
                                          radio=RadioConfig.model_validate(radio)),
                                RunConfig(limit_time=30.0))
    return rec.commits


def test_the_networked_protocol_in_virtual_time_matches_lockstep_exactly() -> None:
    radio = {"loss": 0.2, "latency_ms": 4.0}
    epochs, commits = _net_run(radio, time_scale=1.0)
    assert sorted(commits) == sorted(_memory_commits(radio))
    for e in epochs:
        if e["agents"]:
            assert e["phase_timeouts"] == 0
            # every phase waits exactly one latency: the epoch's virtual wall time is that
            # many latencies (the last commit comes in the last phase stepped)
            assert e["wall_s"] == pytest.approx(0.004 * round(e["wall_s"] / 0.004), abs=1e-9)
    assert sum(e["wall_s"] > 0 for e in epochs) > 3
    # at time scale 0 nothing is held: the same schedule, and no virtual time passes
    fast, commits0 = _net_run(radio, time_scale=0.0)
    assert sorted(commits0) == sorted(commits)
    assert all(e["wall_s"] == 0 for e in fast)


def test_a_host_whose_frames_never_arrive_makes_the_others_time_out_exactly() -> None:
    # host h1's radio batches are lost by the transport: its neighbours on other hosts wait
    # for them until the phase timeout, then go on as if it were silent
    ids = sorted(ids_of(world_of("random_10", 1)))
    h1 = set(ids[1::3])

    def drop(key: str, data: bytes) -> bool:
        if "/radio/" not in key:
            return False
        from transport.auth import payload_of
        from transport.frame import decode_batch

        return any(f.sender in h1 for f in decode_batch(payload_of(data))[0])

    epochs, _ = _net_run({}, drop=drop, timeout_s=0.5)
    timed = [e for e in epochs if e.get("phase_timeouts")]
    assert timed, "some phase must have waited for h1"
    for e in timed:
        # virtual time: the epoch lasted a whole number of timeouts (nothing else takes time)
        assert e["wall_s"] == pytest.approx(0.5 * round(e["wall_s"] / 0.5), abs=1e-9)


def test_a_frame_whose_emulated_delay_outlasts_the_phase_timeout_is_waited_out() -> None:
    # every frame takes 30 ms and a phase times out after 5 ms: a frame that came is never
    # given up to the timeout, so no phase times out and the schedule is the lockstep one
    radio = {"latency_ms": 30.0}
    epochs, commits = _net_run(radio, timeout_s=0.005)
    assert sorted(commits) == sorted(_memory_commits(radio))
    assert not any(e.get("phase_timeouts") for e in epochs)
    assert max(e["wall_s"] for e in epochs) >= 0.03  # it did wait the 30 ms


class Steady(Algorithm):
    """Says Ping(phase) until phase 2; agents 1 and 2 then commit at phase 3 and say Ping(3)
    and Ping(2) in turn whatever they hear, declaring the pair standing (``standing=2``);
    agent 0 goes on saying its phase until it commits at phase 6. Records every inbox."""

    name: ClassVar[str] = "steady-test"
    messages: ClassVar[tuple[type, ...]] = (Ping,)

    def on_epoch_start(self, view: EpochView) -> Step:
        self.heard: list[list[tuple[int, int]]] = []
        return Step(send=Ping(0))

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        self.heard.append([(r.sender, r.msg.phase) for r in inbox])
        n = len(self.heard)
        if self.agent_id == 0 or n < 3:
            return Step(send=Ping(n), commit=Action.stay() if n == 6 else None)
        return Step(send=Ping(3 if n % 2 else 2), commit=Action.stay() if n == 3 else None,
                    standing=2 if n == 3 else 0)


def _steady_run(standing: bool, loss: float) -> tuple[AgentHost, list[int]]:
    """Three agents in one host, lockstep; the wire frames of each phase."""
    host = begun_host(HostSpec(Steady, Params(), 0, standing=standing), [0, 1, 2],
                      [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], RadioConfig(loss=loss), radio_seed=5)
    out = host.start()
    wire = []
    while host.pending and not host.capped:
        wire.append(sum(len(v) for v in out.values()))
        _feed(host, out)
        out = host.step()
    return host, wire


@pytest.mark.parametrize("loss", [0.0, 0.4])
def test_a_standing_frame_crosses_once_and_every_inbox_is_as_if_it_were_resent(
        loss: float) -> None:
    on, wire_on = _steady_run(True, loss)
    off, wire_off = _steady_run(False, loss)
    # agent 0 heard the same in every phase, through each phase's own loss draw
    assert on.logic[0].heard == off.logic[0].heard  # type: ignore[attr-defined]
    assert len(on.logic[0].heard) == 6  # type: ignore[attr-defined]
    if loss == 0:
        heard = on.logic[0].heard  # type: ignore[attr-defined]
        assert heard[3:] == [[(1, 3), (2, 3)], [(1, 2), (2, 2)], [(1, 3), (2, 3)]]
    c_on, c_off = on.counters, off.counters
    for name in ("frames_sent", "bytes_sent", "frames_delivered", "frames_dropped"):
        assert getattr(c_on, name) == getattr(c_off, name), name
    assert wire_off == [3] * 6 and wire_on == [3, 3, 3, 3, 1, 1]  # 1 and 2 stand from 3
    assert (c_on.frames_wire, c_off.frames_wire) == (3 * 4 + 1 * 3, 3 * 7)
    assert (c_on.agent_calls, c_off.agent_calls) == (3 * 4 + 3, 3 * 7)
    assert on.commits.keys() == off.commits.keys() == {0, 1, 2}


def test_the_deliveries_of_a_standing_sender_follow_each_phase_s_loss_draw() -> None:
    # agent 2 is someone else's and stands from phase 1: the host delivers its frame to
    # agents 0 and 1 in every later phase exactly when that phase's draw lets it through
    host = _host(RadioConfig(loss=0.5), seed=5)
    out = host.start()
    _feed(host, out)
    host.receive(_frame(2, 0))
    out = host.step()
    host.receive(encode_batch([encode_frame(Frame(0, 1, 2, ["Ping", 1], 0.0, ()))]))
    assert host.stands(2)
    radio = host.radio
    seen: list[tuple[bool, bool]] = []
    for phase in (1, 2, 3):
        assert 2 not in host.waiting_for()
        _feed(host, out)
        out = host.step()
        for r in (0, 1):
            heard = host.logic[r].heard[phase]  # type: ignore[attr-defined]
            lost = bool(radio.hear(np.array([2]), np.array([r]), phase).lost[0])
            waits = 2 in host.logic[r].table  # type: ignore[attr-defined]
            assert (2 in heard) == (waits and not lost)
            seen.append((waits, lost))
    assert (True, False) in seen and (True, True) in seen  # the draw decided both ways
    assert host.counters.frames_early == 0


class Hush(Algorithm):
    """Says Ping(phase) to whoever is in range; agent 1 commits at phase 2 and from then
    on says nothing and waits for nobody; agent 0 talks on and commits at phase 5.
    Counts its calls."""

    name: ClassVar[str] = "hush-test"
    messages: ClassVar[tuple[type, ...]] = (Ping,)

    def on_epoch_start(self, view: EpochView) -> Step:
        self.calls = 0
        return Step(send=Ping(0))

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        self.calls += 1
        n = self.calls
        if self.agent_id == 1 and n >= 2:
            return Step(commit=Action.stay() if n == 2 else None, expect=frozenset())
        return Step(send=Ping(n), commit=Action.stay() if n == 5 else None)


def _hush_run(standing: bool) -> AgentHost:
    host = begun_host(HostSpec(Hush, Params(), 0, standing=standing), [0, 1],
                      [(0.0, 0.0), (1.0, 0.0)], RadioConfig(), radio_seed=5)
    out = host.start()
    while host.pending and not host.capped:
        _feed(host, out)
        out = host.step()
    return host


def test_a_committed_agent_that_is_silent_and_deaf_is_not_called_again() -> None:
    # its silence stands (what it says can depend on nothing it hears): with standing on
    # it is called no more; with it off it is called every phase, and nothing else moves
    on, off = _hush_run(True), _hush_run(False)
    assert on.logic[1].calls == 2 and off.logic[1].calls == 5  # type: ignore[attr-defined]
    assert on.logic[0].calls == off.logic[0].calls == 5  # type: ignore[attr-defined]
    def decided(h: AgentHost) -> dict[int, tuple[Action, int]]:
        return {a: (c.action, c.phase) for a, c in h.commits.items()}

    assert decided(on) == decided(off) and on.commits.keys() == {0, 1}
    assert on.stands(1) and not off.stands(1)
    c_on, c_off = on.counters, off.counters
    for name in ("frames_sent", "bytes_sent", "frames_delivered", "frames_wire"):
        assert getattr(c_on, name) == getattr(c_off, name), name  # a silence crosses nothing
    assert c_off.agent_calls - c_on.agent_calls == 3


def test_a_networked_host_whose_agents_are_all_silent_and_deaf_steps_no_more(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # once a host's step sent nothing and every agent of it has decided and waits for
    # nobody, the frames the other hosts go on sending do not make it step again that epoch
    steps: list[tuple[int, int, int, bool]] = []  # (host, epoch, phase, idle and silent)
    step = AgentHost.step

    def spy(self: AgentHost, *, timed_out: bool = False) -> dict[str, list[bytes]]:
        out = step(self, timed_out=timed_out)
        steps.append((id(self), self.epoch, self.phase, not out and self.idle))
        return out

    monkeypatch.setattr(AgentHost, "step", spy)
    _, commits = _net_run({}, hosts=3)
    assert sorted(commits) == sorted(_memory_commits({}))
    quiet: set[tuple[int, int]] = set()
    after = 0
    for host, epoch, _phase, hushed in steps:
        after += (host, epoch) in quiet
        if hushed:
            quiet.add((host, epoch))
    assert quiet, "some host must have gone quiet before its epoch ended"
    assert after == 0
