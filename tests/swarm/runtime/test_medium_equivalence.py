"""Under a shared medium the schedule is the same in every runtime: what is delivered
depends only on positions, the seed and which frames are sent, never on measured CPU
time or arrival order. The default scenario under ``wifi`` in memory, over Zenoh in one
process and over Zenoh with four host processes; under ``lora-sf7`` (airtimes of tens of
milliseconds, half a second of broadcast jitter, waited out in real time at
``--time-scale 1``) in memory and over four processes. With the CPU left out of the
causal clock the critical path of every epoch is the same too."""

from __future__ import annotations

from typing import Any

import pytest

from swarm.runtime.run import RunSpec
from tools.runs.single import run_once

CAUSAL = {"agent_cpu_scale": 0.0, "hop_us": 50.0}
#: the networked runs' phase timeout: what is checked is the schedule, not this machine's
#: speed; on a shared 2-core machine (load 20+) four hosts that each decide the medium for
#: every frame can starve each other past the default 2 s (a timeout changes what is
#: delivered, which the memory runtime never sees); in virtual time none times out
NET = {"phase_timeout_ms": 30_000.0}


def _run(profile: str, limit: float, **kw: Any) -> dict[str, Any]:
    r = run_once(RunSpec(radio={"profile": profile}, limit_time=limit, **CAUSAL, **kw))
    assert r["phase_timeouts"] == 0 and r["agent_errors"] == 0
    return r


def _same(runs: dict[str, dict[str, Any]]) -> None:
    digests = {k: r["schedule_digest"] for k, r in runs.items()}
    assert len(set(digests.values())) == 1, digests
    critical = {k: [e["critical_s"] for e in r["epochs"]] for k, r in runs.items()}
    first = next(iter(critical.values()))
    assert all(c == first for c in critical.values()), "critical paths differ"


@pytest.mark.slow
def test_the_default_run_under_wifi_has_one_schedule_in_every_runtime() -> None:
    runs = {"memory": _run("wifi", 180.0, transport="memory"),
            "zenoh x1": _run("wifi", 180.0, transport="zenoh", **NET),
            "zenoh x4": _run("wifi", 180.0, transport="zenoh", processes=4, **NET)}
    _same(runs)
    assert runs["memory"]["tasks_completed"] > 0
    assert runs["memory"]["frames"]["frames_dropped"] > 0  # the medium lost some frames


@pytest.mark.slow
def test_lora_sf7_has_one_schedule_in_memory_and_over_four_processes() -> None:
    runs = {"memory": _run("lora-sf7", 15.0, transport="memory"),
            "zenoh x4": _run("lora-sf7", 15.0, transport="zenoh", processes=4, time_scale=1.0,
                             **NET)}
    _same(runs)
    # at --time-scale 1 the networked run waited out the emulated delays in real time
    net, mem = runs["zenoh x4"], runs["memory"]
    assert sum(e["wall_s"] for e in net["epochs"]) >= sum(e["critical_s"] for e in mem["epochs"])
