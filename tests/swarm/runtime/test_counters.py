"""Counters that mean one thing: ``frames.frames_rejected`` counts only frames that failed
authentication or validation, so a run nobody attacks rejects none, in every runtime;
frames from senders in a heard cell but out of every local agent's range are counted
apart (``frames.unheard``), as are frames of a later epoch (``frames.ahead``)."""

from __future__ import annotations

import pytest

from tools.runs.single import RunSpec, run_once


@pytest.mark.parametrize("runtime", [
    {"transport": "memory"},
    pytest.param({"transport": "zenoh", "processes": 2}, marks=pytest.mark.slow),
])
def test_a_clean_run_rejects_no_frame(runtime: dict[str, object]) -> None:
    res = run_once(RunSpec(scenario="random_1", seed=0, limit_time=30.0,
                           **runtime))  # type: ignore[arg-type]
    fr = res["frames"]
    assert fr["frames_rejected"] == 0, fr
    # the frames that used to be counted as rejected: benign, and now on their own
    assert fr["frames_unheard"] > 0, fr
    assert sum(e.get("frames_rejected", 0) for e in res["epochs"]) == 0
