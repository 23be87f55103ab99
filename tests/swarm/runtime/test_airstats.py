"""The channel section of a run (swarm.runtime.airstats, docs/channel-runs.md): the tallies'
arithmetic, then what a run under the ideal radio, wifi and a bursty wifi reports."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from swarm.radio.channel.profiles import shipped_document
from swarm.runtime.airstats import (
    DISTANCE_BINS,
    LOST_CAUSES,
    BurstRuns,
    ChannelTally,
    queue_bin,
    queue_bin_value,
)
from tools.outputs.result_schema import RunResult
from tools.runs.single import RunSpec, run_once


def test_a_queueing_percentile_is_within_three_percent_of_the_delay() -> None:
    rng = np.random.default_rng(0)
    waits = 10 ** rng.uniform(-6, 3, 10_000)
    got = np.array([queue_bin_value(int(k)) for k in queue_bin(waits)])
    assert np.all(np.abs(got / waits - 1) < 0.03)
    assert queue_bin(np.array([0.0, 1e-7]))[0] == 0 and queue_bin_value(0) == 0.0


def _tally(seed: int) -> ChannelTally:
    rng = np.random.default_rng(seed)
    t = ChannelTally()
    t.add_distance(rng.integers(0, DISTANCE_BINS + 1, 200), rng.random(200) < 0.7)
    for phase in range(5):
        t.add_air(phase, rng.random(7))
    t.add_queue(rng.random(50) * 1e-3)
    t.add_bursts(list(rng.integers(1, 9, 20)))
    return t


def test_tallies_merge_the_same_in_any_grouping_and_survive_the_wire() -> None:
    a, b, c = _tally(1), _tally(2), _tally(3)
    left = ChannelTally().merge(a).merge(b).merge(c).fold()
    right = ChannelTally().merge(c).merge(ChannelTally().merge(b).merge(a)).fold()
    assert left.summary("x", {}) == right.summary("x", {})
    back = ChannelTally.from_wire(a.to_wire())
    assert back.summary("x", {}) == a.summary("x", {})


@pytest.mark.parametrize("bad", [
    "not a map", {"pairs": [0] * 3}, {**ChannelTally().to_wire(), "queue": [[99_999, 1]]},
    {**ChannelTally().to_wire(), "folded": [float("nan"), 0, 0, 0, 0]},
    {**ChannelTally().to_wire(), "bursts": [[1, -4]]}])
def test_a_tally_off_the_wire_is_checked(bad: Any) -> None:
    with pytest.raises(ValueError, match="channel tally"):
        ChannelTally.from_wire(bad)


def test_burst_runs_end_where_a_link_gets_a_frame_through() -> None:
    runs = BurstRuns()
    k = np.array([1, 2], dtype=np.int64)
    yes, no = np.array([True, True]), np.array([False, False])
    assert runs.step(k, np.array([True, False]), no) == []
    assert runs.step(k, yes, no) == []
    assert runs.step(k, no, no) == []  # lost to another cause: the runs go on
    assert runs.step(k, np.array([False, True]), np.array([True, False])) == [2]
    assert sorted(runs.close_all()) == [2]


# ------------------------------------------------------------------ whole runs
def _run(radio: dict[str, Any], **kw: Any) -> dict[str, Any]:
    r = run_once(RunSpec(radio=radio, limit_time=40.0, seed=0, transport="memory", **kw))
    RunResult.model_validate({k: v for k, v in r.items() if not k.startswith("_")})
    return r


def _consistent(r: dict[str, Any]) -> dict[str, Any]:
    ch, fr = r["channel"], r["frames"]
    assert ch["frames_delivered"] == fr["frames_delivered"]
    assert sum(ch[k] for k in LOST_CAUSES) == fr["frames_dropped"]
    assert sum(b["pairs"] for b in ch["delivered_by_distance"]) <= (
        fr["frames_delivered"] + fr["frames_dropped"])
    return ch  # type: ignore[no-any-return]


def test_a_clean_ideal_run_reports_zeros_not_missing_fields() -> None:
    ch = _consistent(_run({}))
    assert ch["profile"] == "ideal"
    assert all(ch[k] == 0 for k in LOST_CAUSES) and ch["collision_share"] == 0.0
    assert ch["airtime_s_per_phase"] == {"busiest_mean": 0.0, "busiest_max": 0.0,
                                         "mean": 0.0, "phases": 0}
    assert ch["queueing_s"]["p50"] == ch["queueing_s"]["p99"] == 0.0
    assert ch["burst_lengths"]["runs"] == 0 and ch["delivered_beyond_radius"] == 0
    assert all(b["fraction"] in (1.0, None) for b in ch["delivered_by_distance"])
    lossy = _consistent(_run({"loss": 0.3}))
    assert lossy["frames_lost_cut"] > 0 and lossy["frames_lost_collision"] == 0


def test_wifi_fills_the_channel_section_and_delivery_falls_with_distance() -> None:
    r = _run({"profile": "wifi"})
    ch = _consistent(r)
    assert ch["profile"] == "wifi"
    frac = [b["fraction"] for b in ch["delivered_by_distance"]]
    assert all(f is not None for f in frac)
    assert frac[0] > frac[4] > frac[-1]  # the budget's 50 % point sits at the Radius
    assert ch["collision_share"] > 0 and ch["frames_lost_snr"] > 0
    crowded = [e for e in r["epochs"] if e["agents"] > 20]
    assert crowded and any(e["frames_lost_collision"] > 0 for e in crowded)
    air = ch["airtime_s_per_phase"]
    # a 27-byte frame (63 on the air) at 6 Mbps takes 104 us: a phase of many frames more
    assert 0 < air["mean"] <= air["busiest_mean"] <= air["busiest_max"]
    assert air["busiest_max"] > 104e-6
    assert 0 < ch["queueing_s"]["p50"] <= ch["queueing_s"]["p99"]
    assert ch["burst_lengths"]["runs"] == 0  # wifi has no Gilbert-Elliott chain


def test_bursts_come_in_runs_of_about_their_mean_length() -> None:
    doc = shipped_document("wifi") | {"name": "wifi-bursty",
                                      "bursts": {"mean_loss": 0.1, "mean_burst": 5.0}}
    ch = _consistent(_run({"profile": doc}))
    assert ch["profile"] == "wifi-bursty"
    b = ch["burst_lengths"]
    assert ch["frames_lost_burst"] > 0 and b["runs"] > 50
    # a link's frames come once per phase and the chain steps once per phase: runs of
    # about 5 frames (a run ends early where the link stops sending)
    assert 2.0 < b["mean"] < 7.0 and b["max"] >= b["p99"] >= b["p50"] >= 1
