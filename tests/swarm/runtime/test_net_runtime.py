"""The networked runtime over Zenoh reproduces the lockstep schedule and survives a lost host
(the protocol itself is pinned deterministically in virtual time in test_host_loop.py)."""

from __future__ import annotations

import asyncio
import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest

from swarm.runtime.worldnode import NetRuntime
from swarm.simulation import RunConfig, simulate
from tests.helpers import host_spec, ids_of, world_of
from tools.outputs.result_schema import build_result
from tools.runs.single import RunSpec, run_once, write_results
from transport.base import Transport
from transport.memory import MemoryTransport
from transport.networks import NETWORKS, Link, Network

SMALL = dict(scenario="random_10", seed=1, limit_time=30.0)


def _summary(res: dict[str, Any]) -> tuple[str, int, int]:
    return res["schedule_digest"], res["tasks_completed"], res["phase_timeouts"]


def test_one_process_zenoh_matches_lockstep_memory() -> None:
    mem = run_once(RunSpec(**SMALL, transport="memory"))
    net = run_once(RunSpec(**SMALL, transport="zenoh", local_hosts=2))
    assert _summary(net) == _summary(mem)
    assert mem["phase_timeouts"] == 0
    assert net["decision"]["floor_one_way_s"] > 0


class LoopMemory(Network):
    """A networked transport of the tests' own: the in-memory bus, delivering through the
    event loop (one process only: a run alone, hosts as objects)."""

    def open(self, link: Link, loop: asyncio.AbstractEventLoop, *,
             echo: bool = True) -> Transport:
        assert link.role == "alone"
        return MemoryTransport(loop=loop)

    def free_endpoint(self) -> str:
        raise AssertionError("alone: no endpoint")


def test_a_networked_transport_plugs_in_by_its_name(monkeypatch: pytest.MonkeyPatch) -> None:
    # its module and its line in NETWORKS: the runtime takes it from the factory
    monkeypatch.setitem(NETWORKS, "loop-memory", f"{__name__}:LoopMemory")
    mem = run_once(RunSpec(**SMALL, transport="memory"))
    net = run_once(RunSpec(**SMALL, transport="loop-memory", local_hosts=2))
    assert _summary(net) == _summary(mem)
    assert net["params"]["transport"] == "loop-memory"
    with pytest.raises(ValueError, match="unknown networked transport 'pigeon'; valid: zenoh"):
        Link("pigeon")


def test_equivalence_holds_under_loss_latency_and_jitter() -> None:
    radio = {"loss": 0.2, "latency_ms": 1.0, "jitter_ms": 1.0}
    mem = run_once(RunSpec(**SMALL, transport="memory", radio=radio))
    net = run_once(RunSpec(**SMALL, transport="zenoh", local_hosts=3, radio=radio))
    assert _summary(net) == _summary(mem)
    assert sum(e["frames_dropped"] for e in net["epochs"]) > 0


@pytest.mark.slow
def test_four_host_processes_match_lockstep_memory() -> None:
    mem = run_once(RunSpec(**SMALL, transport="memory"))
    net = run_once(RunSpec(**SMALL, transport="zenoh", processes=4))
    assert _summary(net) == _summary(mem)
    assert net["epochs"][-1]["hosts_alive"] == 4


@pytest.mark.slow
def test_a_killed_host_takes_its_agents_offline_and_the_run_goes_on(tmp_path: Path) -> None:
    setup = world_of("random_10", 1)
    rt = NetRuntime(host_spec("hoas-paln", 1, cell_km=8.0, phase_timeout_s=1.0), ids_of(setup),
                    processes=2)
    killed: list[int] = []

    def kill_after_epoch(epoch: int, _total: int, _entry: dict[str, Any]) -> None:
        if epoch == 1:
            os.kill(rt.procs[0].pid, signal.SIGKILL)
            killed.extend(rt.agents_of["h0"])

    try:
        world, rec = simulate(setup, RunConfig(limit_time=40.0), rt, progress=kill_after_epoch)
    finally:
        rt.close()
    doc = build_result(world, rec, scenario="random_10-s1", algorithm="hoas-paln", seed=1,
                       params={}, wall_total_s=0.0)
    write_results(doc, tmp_path)
    doc = json.loads((tmp_path / "result.json").read_text())  # whole, and valid JSON
    assert len(doc["epochs"]) == 8 and doc["schedule_digest"]
    late = {a for e, a, _ in rec.commits if e >= 2}
    assert late and not late & set(killed)  # h0's agents never decide again
    assert {a for e, a, _ in rec.commits if e <= 1} & set(killed)  # they did before
    assert all(e["hosts_alive"] == 1 for e in doc["epochs"][2:] if "hosts_alive" in e)


@pytest.mark.slow
def test_a_run_whose_every_host_is_lost_stops_keeping_its_epochs() -> None:
    # with no host left nobody decides: the run stops (run_once then writes it as
    # interrupted, its epochs kept for a --resume with new hosts) instead of running its
    # remaining epochs without a swarm
    from swarm.simulation import RunState

    setup = world_of("random_10", 1)
    rt = NetRuntime(host_spec("hoas-paln", 1, cell_km=8.0, phase_timeout_s=1.0), ids_of(setup),
                    processes=2)
    state = RunState()

    def kill_after_epoch(epoch: int, _total: int, _entry: dict[str, Any]) -> None:
        if epoch == 1:
            for p in rt.procs:
                os.kill(p.pid, signal.SIGKILL)

    try:
        with pytest.raises(RuntimeError, match=r"^every agent host was lost \(h0, h1\) "
                                               r"before epoch \d+: no agent is left to decide$"):
            simulate(setup, RunConfig(limit_time=40.0), rt, progress=kill_after_epoch,
                     state=state)
    finally:
        rt.close()
    assert state.rec is not None and 2 <= len(state.rec.epochs) < 8  # (8: the whole run)


def test_agents_forced_at_the_phase_cap_count_as_timeouts_in_both_runtimes() -> None:
    from tools.runs.single import RunSpec, run_once

    got = {t: run_once(RunSpec(scenario="random_10", limit_time=30, seed=1, transport=t,
                               max_phases=3)) for t in ("memory", "zenoh")}
    assert got["memory"]["phase_timeouts"] == got["zenoh"]["phase_timeouts"] > 0
    assert got["memory"]["schedule_digest"] == got["zenoh"]["schedule_digest"]
