"""The decision deadline and the messaging clock (docs/latency.md): each agent's messaging
clock follows the emulated link delays alone (no computation, no per-hop cost); an agent
that has not committed when it would pass the deadline commits, at the deadline, what its
algorithm commits at its round cap. Hand-computed on the three-agent chain of
test_critical_path, then on whole runs."""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import numpy as np
import pytest

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Algorithm, Params, Received, Step
from swarm.agent.views import EpochView, Kind
from swarm.radio import RadioConfig, make_radio
from swarm.runtime.base import OnAir
from swarm.runtime.host import AgentHost
from swarm.runtime.spec import HostSpec
from swarm.testing import me, view
from swarm.testing.fakes import Echo, Ping
from tests.swarm.runtime.test_critical_path import HOP, LAT, MS, FakeMeter, Wall, _run
from tools.runs.single import RunSpec, run_once
from transport.frame import MESSAGE_CLOCK_BYTES, Frame, decode_frame, encode_frame


class Patient(Algorithm):
    """Talks every phase and commits stay at phase 10; at a deadline it commits task 7."""

    name: ClassVar[str] = "patient-test"
    messages: ClassVar[tuple[type, ...]] = (Ping,)

    def on_epoch_start(self, view: EpochView) -> Step:
        self.n, self.done = 0, False
        return Step(send=Ping(0))

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        self.n += 1
        commit = Action.stay() if self.n == 10 and not self.done else None
        return Step(send=Ping(self.n), commit=commit)

    def on_deadline(self) -> Action:
        self.done = True
        return Action(ActionKind.TASK, 7)


def _chain(algo: type[Algorithm], radio: RadioConfig, *, deadline: float | None = None,
           timeout_s: float = 2.0) -> AgentHost:
    spec = HostSpec(algo, Params(), 0, cpu_scale=1.0, hop_s=HOP, phase_timeout_s=timeout_s,
                    decision_deadline_s=deadline)
    host = AgentHost(spec, [0, 1, 2], make_radio(radio, 1), cpu_meter=FakeMeter(), clock=Wall())
    xy = [(0.0, 0.0), (5.0, 0.0), (10.0, 0.0)]  # radius 6: 0 - 1 - 2, 0 and 2 apart
    views = [view(me(a, Kind.WORKER, x, y, radius=6.0), [], []) for a, (x, y) in enumerate(xy)]
    host.begin_epoch(0, OnAir(np.arange(3), np.array(xy), np.full(3, 6.0)), views)
    return host


def test_the_messaging_clock_is_the_chain_of_emulated_delays() -> None:
    host = _chain(Echo, RadioConfig(latency_ms=LAT / MS))
    critical = _run(host)
    # three phases of 10 ms each on the messaging clock; CPU and the 0.5 ms hop only on
    # the critical path (39.5, 41.5, 41.5 ms: test_critical_path)
    assert {a: c.message_s for a, c in host.commits.items()} == pytest.approx(
        {0: 30 * MS, 1: 30 * MS, 2: 30 * MS}, abs=1e-12)
    assert critical == pytest.approx({0: 39.5 * MS, 1: 41.5 * MS, 2: 41.5 * MS}, abs=1e-12)


def test_a_phase_timeout_counts_on_the_messaging_clock() -> None:
    host = _chain(Echo, RadioConfig(latency_ms=LAT / MS), timeout_s=50 * MS)
    _run(host, withhold=(0, 2))
    # 1 waits 50 ms for 2's beacon (m1 = 50), then listens to 0 only:
    # p1 10 50 10, p2 60 50 60, p3 60 70 60 (ms)
    assert {a: c.message_s for a, c in host.commits.items()} == pytest.approx(
        {0: 60 * MS, 1: 70 * MS, 2: 60 * MS}, abs=1e-12)


def test_an_agent_past_the_deadline_commits_at_the_deadline_what_its_algorithm_says() -> None:
    host = _chain(Patient, RadioConfig(latency_ms=LAT / MS), deadline=25 * MS)
    critical = _run(host)
    # the phase-3 inbox would take every messaging clock to 30 ms: all three are cut there
    assert host.counters.deadline_cuts == 3
    assert all(c.action == Action(ActionKind.TASK, 7) for c in host.commits.values())
    assert {a: c.message_s for a, c in host.commits.items()} == pytest.approx(
        dict.fromkeys(range(3), 25 * MS), abs=1e-12)
    # the critical path at the cut: the later of the agent's clock then and the deadline
    # (after phase 2's call: 27, 28, 29 ms)
    assert critical == pytest.approx({0: 27 * MS, 1: 28 * MS, 2: 29 * MS}, abs=1e-12)
    assert all(c.phase == 3 for c in host.commits.values())


def test_without_a_rule_the_agent_stays_and_past_its_commit_nothing_is_cut() -> None:
    host = _chain(Echo, RadioConfig(latency_ms=LAT / MS), deadline=15 * MS)
    _run(host)
    assert host.counters.deadline_cuts == 3  # at phase 2 (20 ms > 15 ms)
    assert all(c.action == Action.stay() and c.phase == 2 for c in host.commits.values())
    late = _chain(Echo, RadioConfig(latency_ms=LAT / MS), deadline=30 * MS)
    _run(late)  # committed at phase 3, at 30 ms: not past a 30 ms deadline
    assert late.counters.deadline_cuts == 0


def test_a_frame_carries_its_message_clock_and_the_radio_counts_no_bytes_for_it() -> None:
    plain = encode_frame(Frame(1, 2, 3, b"x", 0.5))
    both = encode_frame(Frame(1, 2, 3, b"x", 0.5, None, 0.25))
    assert len(both) == len(plain) + MESSAGE_CLOCK_BYTES
    f = decode_frame(both)
    assert (f.clock, f.mclock) == (0.5, 0.25)
    assert decode_frame(plain).mclock == 0.5
    stand = decode_frame(encode_frame(Frame(1, 2, 3, b"x", 0.5, (b"y",), 0.25)))
    assert (stand.standing, stand.mclock) == ((b"y",), 0.25)
    # the same clock twice is written once
    assert encode_frame(Frame(1, 2, 3, b"x", 0.5, None, 0.5)) == plain


# ------------------------------------------------------------------ whole runs
#: the critical paths are compared too: computation left out of them
LATE = {"radio": {"latency_ms": 50.0, "jitter_ms": 20.0}, "limit_time": 40.0,
        "transport": "memory", "agent_cpu_scale": 0.0}


def _digest(**kw: object) -> dict[str, object]:
    r = run_once(RunSpec(**{**LATE, **kw}))  # type: ignore[arg-type]
    return {"digest": r["schedule_digest"], "cuts": r["frames"]["deadline_cuts"],
            "bytes": r["frames"]["bytes_sent"], "completed": r["tasks_completed"],
            "critical": [e["critical_s"] for e in r["epochs"]],
            "negotiation": r["decision"]["negotiation_min_per_agent"]}


def test_off_and_a_deadline_no_negotiation_reaches_give_the_same_run() -> None:
    off = _digest(decision_deadline_s="off")
    assert off["cuts"] == 0
    for d in ("interval", 600.0):
        assert _digest(decision_deadline_s=d) == off
    cut = _digest(decision_deadline_s=0.5)
    assert cut["cuts"] > 0 and cut["digest"] != off["digest"]
    # the radio's bytes do not depend on the frames' message clocks (cpu scale 1: every
    # frame carries one; 0: none does): the same frames, the same bytes
    timed = _digest(decision_deadline_s="off", agent_cpu_scale=1.0)
    assert (timed["digest"], timed["bytes"]) == (off["digest"], off["bytes"])


def test_a_cut_freezes_honestly_every_agent_called_or_standing() -> None:
    on = _digest(decision_deadline_s=0.5, algorithm="hoas-paln")
    assert on == _digest(decision_deadline_s=0.5, algorithm="hoas-paln", standing=False)


@pytest.mark.parametrize("algo", ["cbba", "grape", "hoas-mgm", "kwta", "greedy", "hoas-raln"])
def test_every_decentralized_row_is_cut_by_a_short_deadline(algo: str) -> None:
    off = _digest(algorithm=algo, decision_deadline_s="off")
    cut = _digest(algorithm=algo, decision_deadline_s=0.12)
    assert cut["cuts"] > 0, algo
    assert cut == _digest(algorithm=algo, decision_deadline_s=0.12, standing=False)
    assert max(cut["critical"]) < max(off["critical"])  # type: ignore[type-var]


def test_world_decision_time_delays_the_commits_and_is_reproducible() -> None:
    slow = {"radio": {"latency_ms": 500.0, "jitter_ms": 200.0}, "limit_time": 60.0}
    instant = _digest(**slow)
    world = _digest(decision_time="world", **slow)
    assert world == _digest(decision_time="world", **slow)
    assert instant["negotiation"] == 0
    assert world["negotiation"] > 0  # type: ignore[operator]
    assert world["digest"] != instant["digest"]


# ------------------------------------------------------------------ across runtimes
def _res(**kw: object) -> dict[str, object]:
    return run_once(RunSpec(**kw))  # type: ignore[arg-type]


@pytest.mark.slow
def test_deadline_cuts_are_the_same_in_memory_and_over_zenoh() -> None:
    # the CPU counts on the critical path (scale 1) but not on the messaging clock: the
    # cuts, and so the schedule, are the runtime's business in no way
    spec = {"radio": {"latency_ms": 50.0, "jitter_ms": 20.0}, "limit_time": 40.0,
            "decision_deadline_s": 0.5}
    mem = _res(transport="memory", **spec)
    assert mem["frames"]["deadline_cuts"] > 0  # type: ignore[index]
    for kw in ({"local_hosts": 2}, {"processes": 4}):
        net = _res(transport="zenoh", **spec, **kw)
        assert net["schedule_digest"] == mem["schedule_digest"], kw
        assert net["frames"]["deadline_cuts"] == mem["frames"]["deadline_cuts"], kw  # type: ignore[index]


@pytest.mark.slow
def test_wifi_over_four_processes_gives_one_digest_at_every_time_scale() -> None:
    spec = {"radio": {"profile": "wifi"}, "limit_time": 60.0, "transport": "zenoh",
            "processes": 4, "agent_cpu_scale": 0.0, "hop_us": 0.0}
    held = _res(time_scale=1.0, **spec)
    fast = _res(time_scale=0.0, **spec)
    assert held["schedule_digest"] == fast["schedule_digest"]
    # and the critical path, with the CPU left out, is the same too
    assert [e["critical_s"] for e in held["epochs"]] == [  # type: ignore[attr-defined]
        e["critical_s"] for e in fast["epochs"]]  # type: ignore[attr-defined]


@pytest.mark.slow
def test_lora_sf12_ends_with_its_cuts_counted_one_digest_in_memory_and_over_zenoh() -> None:
    spec = {"radio": {"profile": "lora-sf12"}, "time_scale": 0.0, "agent_cpu_scale": 0.0}
    mem = _res(transport="memory", **spec)
    assert mem["frames"]["deadline_cuts"] > 0  # type: ignore[index]
    assert mem["decision"]["critical_s_p50"] <= 300.0  # type: ignore[index]
    net = _res(transport="zenoh", processes=4, **spec)
    assert net["schedule_digest"] == mem["schedule_digest"]
    if not net["phase_timeouts"]:  # a timed-out phase's wait is on the messaging clock too
        assert net["frames"]["deadline_cuts"] == mem["frames"]["deadline_cuts"]  # type: ignore[index]


@pytest.mark.slow
def test_lora_sf7_decisions_in_the_world_change_completion_and_are_reproducible() -> None:
    spec = {"radio": {"profile": "lora-sf7"}, "transport": "memory"}
    instant = _res(**spec)
    world = _res(decision_time="world", **spec)
    again = _res(decision_time="world", **spec)
    assert world["schedule_digest"] == again["schedule_digest"]
    # the world sees the decisions late: another schedule (at seed 0 the same 61 tasks
    # done, docs/channel-runs.md), and the minutes it cost are reported
    assert world["schedule_digest"] != instant["schedule_digest"]
    assert world["decision"]["negotiation_min_per_agent"] > 0  # type: ignore[index]
    assert instant["decision"]["negotiation_min_per_agent"] == 0  # type: ignore[index]
