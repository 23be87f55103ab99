"""Every registered algorithm gives one schedule in every runtime: in memory (lockstep),
over Zenoh in one process (two hosts) and over Zenoh with four agent-host processes; and,
with the CPU left out of the causal clock (``agent_cpu_scale`` 0) and a 2 ms radio
latency, exactly the same critical-path decision latency of every epoch.

The digests are pinned: they were recorded before the host loop was unified, so a change
of the loop, the radio plan or a transport that alters any decision fails here. Two of
them are pinned at a loss of 0.3 as well (recorded before standing frames), and in memory
every setting gives the same digest, radio counts and critical paths with standing frames
honoured and with every agent called every phase (``standing`` off).
"""

from __future__ import annotations

from typing import Any

import pytest

from swarm.algorithms import registered
from tests.llm_server import Scripted
from tools.runs.single import RunSpec, run_once

SETTINGS = {"random_1": 25.0, "random_10": 30.0}  # scenario -> LimitTime (seed 2)
PINNED = {
    "cbba|random_1": ("260157060be482e4", 2),
    "cbba|random_10": ("9f30abbe304e6efc", 0),
    "global-nash|random_1": ("f03fdee76d5c6031", 1),
    "global-nash|random_10": ("9f30abbe304e6efc", 0),
    "grape|random_1": ("260157060be482e4", 2),
    "grape|random_10": ("9f30abbe304e6efc", 0),
    "greedy|random_1": ("dfe55e4a3b6dbc7b", 1),
    "greedy|random_10": ("9f30abbe304e6efc", 0),
    "greedy-paper|random_1": ("682f68a62a68548f", 1),
    "greedy-paper|random_10": ("9f30abbe304e6efc", 0),
    # the myopic planner's schedule is the best start of these short plans: its digests
    "hindsight|random_1": ("260157060be482e4", 2),
    "hindsight|random_10": ("0ca50d9947049849", 0),
    "hoas-5d|random_1": ("7c47a8b204c542b0", 1),
    "hoas-5d|random_10": ("9f30abbe304e6efc", 0),
    "hoas-mgm|random_1": ("3a2b759ef6dbc756", 1),
    "hoas-mgm|random_10": ("9f30abbe304e6efc", 0),
    "hoas-paln|random_1": ("025c45feb4291113", 1),
    "hoas-paln|random_10": ("9f30abbe304e6efc", 0),
    "hoas-raln|random_1": ("9fbe8895892b4203", 0),
    "hoas-raln|random_10": ("651ae236a281d01e", 0),
    "kwta|random_1": ("0d693562f9d210ef", 1),
    "kwta|random_10": ("9f30abbe304e6efc", 0),
    "kwta-paper|random_1": ("682f68a62a68548f", 1),
    "kwta-paper|random_10": ("9f30abbe304e6efc", 0),
    # the scripted server's answers (seed 0) to the shipped prompt: a new template re-pins
    "llm|random_1": ("a8f61d2ee6906527", 0),
    "llm|random_10": ("103e684a81a6af56", 0),
    "madl|random_1": ("4bf3a2021be9465f", 2),
    "madl|random_10": ("9f30abbe304e6efc", 0),
    "oracle|random_1": ("260157060be482e4", 2),
    "oracle|random_10": ("0ca50d9947049849", 0),
    "qmix|random_1": ("86c4bfba55bd46d6", 1),
    "qmix|random_10": ("7e965ea8ea5b5f20", 0),
}
CASES = [(a, s) for a in sorted(registered()) for s in SETTINGS]
#: (algorithm, scenario) -> (digest, tasks) at radio loss 0.3
LOSSY = {("hoas-paln", "random_1"): ("79e6220bdabbf3f7", 1),
         ("greedy", "random_1"): ("5736806bf213030a", 1)}
#: algorithms that need a service, and the fixture giving their parameters: ``llm`` asks the
#: scripted chat-completions server (tests/llm_server.py, seed 0) once, in memory; its cache
#: replays the answers and their times over Zenoh (same schedule, same critical path)
SERVICES = {"llm": "llm_params"}


@pytest.fixture(scope="module")
def llm_params(scripted_llm: Scripted) -> dict[str, Any]:
    return {"endpoint": scripted_llm.url, "model": "scripted",
            "cache": str(scripted_llm.log.parent / "cache")}


def _params(algo: str, request: pytest.FixtureRequest) -> dict[str, Any]:
    return request.getfixturevalue(SERVICES[algo]) if algo in SERVICES else {}


CAUSAL = {"radio": {"latency_ms": 2.0}, "agent_cpu_scale": 0.0, "hop_us": 50.0}
_memory: dict[tuple[str, str, float], list[float]] = {}


def _run(algo: str, scenario: str, params: dict[str, Any], loss: float = 0.0,
         check_standing: bool = True, **kw: Any) -> tuple[str, int]:
    """The run's (digest, tasks); in memory, with ``check_standing``, the same run with
    standing off must match it (the memory tests check that; the other runtimes' tests
    only need memory's critical paths to compare with, one run)."""
    causal = {**CAUSAL, "radio": {**CAUSAL["radio"], "loss": loss}}  # type: ignore[dict-item]

    def once(**more: Any) -> dict[str, Any]:
        return run_once(RunSpec(scenario=scenario, algorithm=algo, seed=2, algo_params=params,
                                limit_time=SETTINGS[scenario], **causal,  # type: ignore[arg-type]
                                **kw, **more))

    r = once()
    assert r["phase_timeouts"] == 0 and r["agent_errors"] == 0
    critical = [e["critical_s"] for e in r["epochs"]]
    if kw.get("transport") == "memory":
        _memory[(algo, scenario, loss)] = critical
        if not check_standing:
            return r["schedule_digest"][:16], r["tasks_completed"]
        off = once(standing=False)  # every agent called every phase: the very same run
        assert off["schedule_digest"] == r["schedule_digest"]
        assert [e["critical_s"] for e in off["epochs"]] == critical
        for k in ("frames_sent", "frames_delivered", "frames_dropped", "bytes_sent"):
            assert off["frames"][k] == r["frames"][k], k
        assert off["frames"]["frames_wire"] >= r["frames"]["frames_wire"]
    else:
        if (algo, scenario, loss) not in _memory:
            _run(algo, scenario, params, loss, check_standing=False, transport="memory")
        assert critical == _memory[(algo, scenario, loss)], "critical path differs from memory's"
    return r["schedule_digest"][:16], r["tasks_completed"]


def test_every_registered_algorithm_is_pinned() -> None:
    assert {f"{a}|{s}" for a, s in CASES} <= set(PINNED), "pin the new algorithm's digests"


@pytest.mark.parametrize(("algo", "scenario"), [c for c in CASES if f"{c[0]}|{c[1]}" in PINNED])
def test_memory_runtime_gives_the_pinned_schedule(algo: str, scenario: str,
                                                  request: pytest.FixtureRequest) -> None:
    assert (_run(algo, scenario, _params(algo, request), transport="memory")
            == PINNED[f"{algo}|{scenario}"])


@pytest.mark.slow
@pytest.mark.parametrize(("algo", "scenario"), [c for c in CASES if f"{c[0]}|{c[1]}" in PINNED])
def test_zenoh_in_one_process_gives_the_pinned_schedule(algo: str, scenario: str,
                                                        request: pytest.FixtureRequest) -> None:
    assert (_run(algo, scenario, _params(algo, request), transport="zenoh", local_hosts=2)
            == PINNED[f"{algo}|{scenario}"])


@pytest.mark.slow
@pytest.mark.parametrize(("algo", "scenario"), [c for c in CASES if f"{c[0]}|{c[1]}" in PINNED])
def test_zenoh_with_four_processes_gives_the_pinned_schedule(
        algo: str, scenario: str, request: pytest.FixtureRequest) -> None:
    assert (_run(algo, scenario, _params(algo, request), transport="zenoh", processes=4)
            == PINNED[f"{algo}|{scenario}"])


@pytest.mark.parametrize(("algo", "scenario"), sorted(LOSSY))
def test_memory_runtime_gives_the_pinned_schedule_at_loss_0_3(algo: str, scenario: str) -> None:
    assert _run(algo, scenario, {}, 0.3, transport="memory") == LOSSY[(algo, scenario)]


@pytest.mark.slow
@pytest.mark.parametrize(("algo", "scenario"), sorted(LOSSY))
def test_zenoh_gives_the_pinned_schedule_at_loss_0_3(algo: str, scenario: str) -> None:
    assert _run(algo, scenario, {}, 0.3, transport="zenoh", local_hosts=2) == LOSSY[(algo, scenario)]
    assert _run(algo, scenario, {}, 0.3, transport="zenoh", processes=4) == LOSSY[(algo, scenario)]
