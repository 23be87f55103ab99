"""The hindsight optimum (swarm/analysis/hindsight.py) and its row (swarm/algorithms/hindsight.py):
plans are achieved by the real world, replay in a real run to the same count, are
reproducible, are never below the myopic planner, equal the exact optimum where the exact
search fits, and never exceed the sound bound."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm.agent.registry import make_params
from swarm.algorithms import get_algorithm
from swarm.analysis.bounds import upper_bound
from swarm.analysis.exact import exact_optimum, random_small_setup
from swarm.analysis.hindsight import plan, planned_params, replay_entries
from tests.helpers import world_of
from tools.commands.cli import main
from tools.runs.single import RunSpec, run_once

SHAPES = [dict(uavs=1, workers=1, vehicles=0, tasks=2), dict(uavs=1, workers=1, vehicles=1, tasks=2),
          dict(uavs=2, workers=1, vehicles=0, tasks=2), dict(uavs=1, workers=2, vehicles=0, tasks=3)]


# (seed 3, two workers and three tasks, is the largest exact search of these: 4 s)
@pytest.mark.parametrize("seed", [0, 1, 2, pytest.param(3, marks=pytest.mark.slow), 4, 5])
def test_on_small_instances_hindsight_is_the_exact_optimum_and_below_the_bound(seed: int) -> None:
    setup = random_small_setup(seed, limit_time=40.0, **SHAPES[seed % len(SHAPES)])
    p = plan(setup, limit_time=40.0, interval=10.0)
    ex = exact_optimum(setup, limit_time=40.0, interval=10.0)
    assert p.method == "exact" and p.tasks == ex.tasks
    # the entries, driven as the row drives them, complete what the plan says
    assert replay_entries(setup, p.entries, limit_time=40.0,
                          interval=10.0).counters.tasks_done == p.tasks
    assert p.tasks <= upper_bound(setup, limit_time=40.0, interval=10.0).upper_bound_tasks


@pytest.mark.slow
def test_a_planned_run_achieves_the_plan_beats_the_myopic_planner_and_is_reproducible() -> None:
    # Random_10's instance 1 at 50 minutes: small enough for the paths-in-time program over
    # the whole run (a few seconds), whose plan beats every rollout start there
    setup = world_of("random_10", 1)
    kw = {"limit_time": 50.0, "interval": 5.0, "seed": 1, "moves": 2}
    p = plan(setup, **kw)
    assert p.method == "lns" and p.moves == 2 and p.entries
    assert p.start == "paths" and p.capped == 0  # node-limited programs, not timed ones
    assert plan(setup, **kw).entries == p.entries
    spec = {"scenario": "random_10", "seed": 1, "limit_time": 50.0}
    run = run_once(RunSpec(algorithm="hindsight", algo_params={"moves": 2}, **spec))
    assert run["tasks_completed"] == p.tasks  # the real world engine achieves it
    assert run["agent_errors"] == 0 and run["invalid_commits"] == 0
    oracle = run_once(RunSpec(algorithm="oracle", **spec))
    assert p.tasks > oracle["tasks_completed"]
    assert p.tasks <= upper_bound(setup, limit_time=50.0, interval=5.0).upper_bound_tasks
    # the plan reaches other processes as plain JSON lists (a Zenoh host's parameters)
    algo = get_algorithm("hindsight")
    params = planned_params(algo, make_params(algo, {"moves": 2}), setup, limit_time=50.0,
                            interval=5.0, seed=1)
    again = make_params(algo, json.loads(json.dumps(params.model_dump())))
    assert again == params


def test_an_empty_plan_stays_and_a_bad_plan_is_refused() -> None:
    algo = get_algorithm("hindsight")
    with pytest.raises(Exception, match="plan"):
        make_params(algo, {"plan": [[0, 1, 9, 2, 5]]})
    assert make_params(algo, {}).plan == ()  # type: ignore[attr-defined]


def test_bound_prints_the_interval_that_holds_the_optimum(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bound", "random_10", "--limit-time", "40", "--quiet"]) == 0
    doc = json.loads(capsys.readouterr().out)
    lo, hi = doc["optimum_in"]
    assert lo == doc["hindsight"] <= hi == doc["upper_bound"]
    assert doc["proven_tight"] == (doc["hindsight_tasks"] >= doc["upper_bound_tasks"])
    assert main(["bound", "random_10", "--limit-time", "40", "--quiet", "--no-hindsight"]) == 0
    assert "hindsight" not in json.loads(capsys.readouterr().out)


def test_the_report_gives_each_rows_ratio_to_hindsight_and_the_interval(tmp_path: Path) -> None:
    from tools.outputs.tables import markdown
    from tools.runs.compare import RUN_COLUMNS, write_csv

    rows = [{"algorithm": a, "scenario": "random_1", "setting": "default", "seed": s,
             "completion_rate": c, "upper_bound": 1.0, **{k: 0.0 for k in (
                 "weighted_completion_rate", "epoch_wall_s_mean", "agent_wall_s_p99",
                 "critical_s_p50", "critical_s_p99", "cpu_s_total", "rounds_mean",
                 "frames_sent", "mean_moving_distance_km", "charging_events")}}
            for a, cs in (("greedy", (0.4, 0.6)), ("hindsight", (0.8, 0.75)))
            for s, c in enumerate(cs)]
    write_csv(tmp_path / "runs.csv", RUN_COLUMNS, rows)
    md = markdown(tmp_path, "swarm compare ...", ("greedy", "hindsight"))
    assert "ratio to hindsight" in md
    greedy = next(line for line in md.splitlines() if line.startswith("| greedy |"))
    assert greedy.rstrip(" |").endswith("0.650")  # (0.4 / 0.8 + 0.6 / 0.75) / 2
    assert "Best row: greedy, 50.0 %" in md  # the reference row is not an online row
    assert "[hindsight, bound] = [77.5 %, 100.0 %]" in md
