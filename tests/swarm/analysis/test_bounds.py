"""The bound is a theorem and the exact search is the world's optimum, on small instances.

On seeded small random instances: every registered method's completion <= the
exact optimum (every schedule replayed in the real world) <= the LP bound, in
both of its forms; the optimum's schedule replays to the same count in a fresh
world. The full count over 200+ instances is printed by ``bench/bounds_check.py``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from scenarios.resolve import resolve_run
from swarm.agent.actions import Action
from swarm.agent.views import Kind
from swarm.algorithms import registered
from swarm.analysis.bounds import first_decision, upper_bound
from swarm.analysis.exact import clone, exact_optimum, random_small_setup, replay, state_key
from swarm.limits import epoch_times
from swarm.world import AgentSpec, PointSpec, World, WorldSetup
from tests.helpers import uav, worker
from tools.bounds.cache import method_tasks
from tools.commands.cli import main
from tools.runs.compare import read_csv

SHAPES = [dict(uavs=1, workers=1, vehicles=0, tasks=2), dict(uavs=1, workers=1, vehicles=1, tasks=2),
          dict(uavs=2, workers=1, vehicles=0, tasks=2), dict(uavs=1, workers=2, vehicles=0, tasks=2)]
LIMIT, INTERVAL = 40.0, 10.0


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(8))
def test_methods_le_exact_le_bound(seed: int) -> None:
    setup = random_small_setup(seed, limit_time=LIMIT, **SHAPES[seed % len(SHAPES)])
    ex = exact_optimum(setup, limit_time=LIMIT, interval=INTERVAL)
    # the optimum's schedule, replayed in a fresh world, completes what the search says
    assert replay(setup, ex.schedule, limit_time=LIMIT, interval=INTERVAL).counters.tasks_done \
        == ex.tasks
    for routes, epochs in ((False, False), (False, True), (True, True)):
        b = upper_bound(setup, limit_time=LIMIT, interval=INTERVAL, routes=routes,
                        epochs=epochs)
        assert b.upper_bound_tasks >= ex.tasks, (routes, epochs, b.as_dict())
        assert b.upper_bound_weighted * b.total_weight >= ex.weight - 1e-9
    for name in registered():
        assert method_tasks(setup, name, LIMIT, INTERVAL) <= ex.tasks, name


def _setup(agents: list[AgentSpec], tasks: list[PointSpec],
           charges: list[PointSpec] | None = None) -> WorldSetup:
    return WorldSetup(10.0, 10.0, tuple(agents), tuple(tasks), tuple(charges or []))


def _uav(i: int, x: float, up: float = 0.0, down: float = 100.0, power: float = 20.0) -> AgentSpec:
    return uav(i, x, 0.0, power=power, full=20.0, radius=20.0, up=up, down=down)


def _worker(i: int, x: float, up: float = 0.0, down: float = 100.0) -> AgentSpec:
    return worker(i, x, 0.0, radius=20.0, up=up, down=down)


def test_bound_is_tight_where_the_world_allows_exactly_one_task() -> None:
    # task 0 is reachable by both in time; task 1 is 10 km from the worker (20 min at
    # 0.5 km/min) and the worker goes offline at 15
    s = _setup([_uav(0, 0.0), _worker(1, 0.0, down=15.0)],
               [PointSpec(0, 1.0, 0.0, cost=2.0), PointSpec(1, 10.0, 0.0, cost=2.0)])
    b = upper_bound(s, limit_time=40.0, interval=10.0)
    assert b.reachable_tasks == 1 and b.upper_bound_tasks == 1
    assert exact_optimum(s, limit_time=40.0, interval=10.0).tasks == 1


def test_bound_counts_the_first_decision_not_the_uptime() -> None:
    # online at 1, first decision at 10: the task (1 km away, 3 min) can end at 13 at
    # the earliest, after the UAV's downtime 12
    s = _setup([_uav(0, 0.0, up=1.0, down=12.0), _worker(1, 1.0)],
               [PointSpec(0, 1.0, 0.0, cost=3.0)])
    assert first_decision(1.0, 12.0, epoch_times(10.0, 60.0)) == 10.0
    assert upper_bound(s, limit_time=60.0, interval=10.0).upper_bound_tasks == 0
    assert exact_optimum(s, limit_time=60.0, interval=10.0).tasks == 0
    # with decisions every minute it is possible, and the bound says so
    assert upper_bound(s, limit_time=60.0, interval=1.0).upper_bound_tasks == 1


def test_bound_is_zero_when_no_agent_comes_online_before_the_limit() -> None:
    # no agent has a decision before LimitTime: the program has no rows at all
    s = _setup([_uav(0, 0.0, up=50.0, down=90.0), _worker(1, 1.0, up=50.0, down=90.0)],
               [PointSpec(0, 1.0, 0.0, cost=3.0)])
    b = upper_bound(s, limit_time=40.0, interval=10.0)
    assert (b.upper_bound_tasks, b.upper_bound, b.upper_bound_weighted) == (0, 0.0, 0.0)
    assert exact_optimum(s, limit_time=40.0, interval=10.0).tasks == 0


def test_the_decision_grid_counts_one_task_per_epoch_and_agent_where_budgets_allow_more(
        ) -> None:
    # three 1-minute tasks 0.5 km apart; the pair could do all three in 6 minutes, but
    # after each task both idle until the next epoch start: epochs at 0 and 10, so two
    s = _setup([_uav(0, 0.0), _worker(1, 0.0)],
               [PointSpec(k, 0.5 * (k + 1), 0.0, cost=1.0) for k in range(3)])
    plain = upper_bound(s, limit_time=20.0, interval=10.0, epochs=False)
    grid = upper_bound(s, limit_time=20.0, interval=10.0)
    assert plain.upper_bound_tasks == 3 and plain.epoch_columns == 0
    assert grid.upper_bound_tasks == 2 and grid.epoch_columns > 0
    assert exact_optimum(s, limit_time=20.0, interval=10.0).tasks == 2
    # with decisions every minute the grid allows all three again, and so does the world
    assert upper_bound(s, limit_time=20.0, interval=1.0).upper_bound_tasks == 3


def test_the_paths_in_time_charge_the_walk_to_a_far_cluster() -> None:
    # a worker halfway between two pairs of tasks 12 km away (24 minutes' walk each way),
    # a UAV at each pair, 40 minutes: the worker reaches one pair and does both of its
    # tasks; the other pair is 48 minutes' walk further. Per-task trips charge each task
    # only the 0.5 km hop from its neighbour, and with decisions every minute the grid
    # rows fit all four; the paths make the worker walk from its start first
    tasks = [PointSpec(k, x, 0.0, cost=1.0) for k, x in enumerate((27.0, 27.5, 3.0, 2.5))]
    s = WorldSetup(30.0, 10.0, (_uav(0, 27.0, down=40.0), _uav(1, 3.0, down=40.0),
                                _worker(2, 15.0, down=40.0)), tuple(tasks), ())
    old = upper_bound(s, limit_time=40.0, interval=1.0, paths=False)
    new = upper_bound(s, limit_time=40.0, interval=1.0)
    assert old.upper_bound_tasks == 4 and old.path_columns == 0
    assert new.upper_bound_tasks == 2 and new.path_columns > 0
    # and it is the optimum: the hindsight plan (its paths start) achieves it in the world
    from swarm.analysis.hindsight import plan
    assert plan(s, limit_time=40.0, interval=1.0, moves=0).tasks == 2


def test_bound_uses_uav_energy_and_charging() -> None:
    # 4 tasks of cost 4 next to each other, a UAV with 9 km: 2 tasks without a vehicle
    tasks = [PointSpec(k, 1.0 + 0.01 * k, 0.0, cost=4.0) for k in range(4)]
    base = [_uav(0, 1.0, power=9.0), _worker(1, 1.0)]
    b = upper_bound(_setup(base, tasks), limit_time=100.0, interval=5.0)
    assert b.upper_bound_tasks == 2 and b.binding.get("uav_energy") == 1
    # a vehicle at a charge point next door can refill it: the energy row no longer binds
    van = AgentSpec(2, Kind.VEHICLE, 1.0, 1.0, 0.5, 20.0, 0.0, 100.0, charge_rate=10.0)
    b2 = upper_bound(_setup([*base, van], tasks, [PointSpec(0, 1.0, 0.5)]), limit_time=100.0,
                     interval=5.0)
    assert b2.upper_bound_tasks == 4


def test_weighted_bound_and_bad_settings() -> None:
    s = _setup([_uav(0, 0.0), _worker(1, 0.0, down=15.0)],
               [PointSpec(0, 1.0, 0.0, cost=2.0, weight=3.0), PointSpec(1, 10.0, 0.0, cost=2.0)])
    b = upper_bound(s, limit_time=60.0, interval=5.0)
    assert math.isclose(b.upper_bound_weighted, 0.75, rel_tol=1e-6)
    assert b.upper_bound == 0.5
    with pytest.raises(ValueError, match="interval"):
        upper_bound(s, limit_time=60.0, interval=0.0)
    with pytest.raises(ValueError, match="limit_time"):
        upper_bound(s, limit_time=-1.0, interval=5.0)


def test_clone_is_independent_and_keyed_by_state() -> None:
    s = random_small_setup(3, uavs=1, workers=1, vehicles=1, tasks=2)
    w = World(s, limit_time=30.0)
    w.advance(10.0)
    c = clone(w)
    assert state_key(c) == state_key(w)
    c.apply({a.id: Action.charge(0) if a.kind == Kind.VEHICLE else Action.task(0)
             for a in s.agents})
    c.advance(20.0)
    assert state_key(c) != state_key(w)
    assert w.now == 10.0 and w.counters.tasks_done == 0



def test_compare_writes_the_bound_column_and_the_report_the_ratio(tmp_path: Path) -> None:
    assert main(["compare", "--algos", "greedy,oracle", "--scenarios", "random_10", "--seeds",
                 "0", "--limit-time", "20", "--jobs", "1", "--quiet", "--bound", "solve",
                 "--out", str(tmp_path)]) == 0
    rows = read_csv(tmp_path / "runs.csv")
    assert len(rows) == 2 and all(0 <= float(r["completion_rate"]) <= float(r["upper_bound"])
                                  for r in rows)
    assert len(json.loads((tmp_path / "bounds.json").read_text())) == 1  # once per setting
    assert "upper_bound_mean" in read_csv(tmp_path / "summary.csv")[0]
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r.md")]) == 0
    md = (tmp_path / "r.md").read_text()
    assert "ratio to bound" in md and "myopic centralized planner" in md and "gap" in md


def test_bound_command_prints_json_and_rejects_bad_input(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bound", "random_10", "--limit-time", "20"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert 0 <= doc["upper_bound"] <= 1 and doc["n_tasks"] > 0 and "binding" in doc
    assert main(["bound", "no-such.json"]) == 2
    assert main(["bound", "random_10", "--interval", "0"]) == 2
    err = capsys.readouterr().err
    assert "no such scenario file" in err and "interval must be" in err
    assert "Traceback" not in err


def test_bound_modes_off_cached_and_solve(tmp_path: Path) -> None:
    from tools.bounds import cache as cmd_bound
    from tools.runs.compare import Cell, run_grid

    cells = [Cell("greedy", "random_10", 0, "limit_time=20", (("limit_time", 20.0),))]
    off = run_grid(cells, tmp_path / "off", jobs=1, progress=False, bound="off")
    assert off.bounds_solved == 0 and off.bound_s == 0.0
    assert not (tmp_path / "off" / "bounds.json").exists()
    assert read_csv(tmp_path / "off" / "runs.csv")[0]["upper_bound"] == ""
    # another grid into the same folder reads those empty cells back: no crash, no mean
    more = [Cell("kwta", "random_10", 0, "limit_time=20", (("limit_time", 20.0),))]
    run_grid(more, tmp_path / "off", jobs=1, progress=False, bound="off")
    assert all(r["upper_bound_mean"] == "" for r in read_csv(tmp_path / "off" / "summary.csv"))
    cmd_bound._MEMO.clear()
    cached = run_grid(cells, tmp_path / "cached", jobs=1, progress=False, bound="cached")
    assert cached.bounds_solved == 0 and cached.bounds_missing == 1  # nothing cached: empty
    solved = run_grid(cells, tmp_path / "cached", jobs=1, progress=False)
    assert solved.bounds_solved == 1 and solved.bound_s > 0
    assert float(read_csv(tmp_path / "cached" / "runs.csv")[0]["upper_bound"]) >= 0
    again = run_grid(cells, tmp_path / "cached", jobs=1, progress=False, bound="cached")
    assert again.bounds_solved == 0 and again.bounds_missing == 0  # the grid's bounds.json
    with pytest.raises(ValueError, match="valid: solve, cached, off"):
        run_grid(cells, tmp_path / "bad", jobs=1, progress=False, bound="nope")


def test_shipped_bounds_are_taken_instead_of_solved(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    from tools.bounds import cache as cmd_bound
    from tools.runs.compare import Cell, run_grid

    cells = [Cell("greedy", "random_10", 0, "limit_time=15", (("limit_time", 15.0),))]
    key = cmd_bound.bound_key(resolve_run(cells[0].spec("memory")))
    cmd_bound._MEMO.pop(key, None)
    # marked: a solve would give the real value instead
    monkeypatch.setattr(cmd_bound, "shipped_bounds", lambda: {key: {"upper_bound": 0.5}})
    out = run_grid(cells, tmp_path, jobs=1, progress=False)
    assert out.bounds_solved == 0 and float(read_csv(tmp_path / "runs.csv")[0]["upper_bound"]) == 0.5
    cmd_bound._MEMO.pop(key, None)


def test_the_shipped_table_holds_every_shipped_setting_at_this_formulation() -> None:
    """A fresh clone solves no bound of the default scenario's grids or of the quick set."""
    from swarm.analysis.bounds import BOUND_VERSION
    from tools.bounds.cache import bound_key, shipped_bounds
    from tools.bounds.ship import shipped_runs

    table = shipped_bounds()
    keys = {bound_key(r) for r in shipped_runs()}
    assert keys <= set(table), f"{len(keys - set(table))} settings missing: python -m tools.bounds.ship"
    assert all(json.loads(k)[-1] == BOUND_VERSION for k in keys)
    assert all(0 <= v["upper_bound"] <= 1 for v in table.values())


def test_bound_command_reports_its_stages_on_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bound", "random_10", "--limit-time", "40"]) == 0
    cap = capsys.readouterr()
    assert "model built" in cap.err and "LP relaxation: 6.000" in cap.err
    assert "integral solve" in cap.err and "incumbent 5.0, dual bound 5.0" in cap.err
    assert json.loads(cap.out)["upper_bound"] >= 0
    assert main(["bound", "random_10", "--limit-time", "20", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_bound_answers_from_the_shipped_table_unless_asked_to_solve(
        capsys: pytest.CaptureFixture[str]) -> None:
    # Random_10 at one hour ships (docs/results.md's setting): no solve, said on stderr
    assert main(["bound", "random_10", "--limit-time", "60", "--no-hindsight"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert doc["shipped"] is True and doc["upper_bound_tasks"] == 15 and doc["path_columns"] > 0
    assert "shipped with the package" in cap.err and "LP relaxation" not in cap.err
    # --solve solves a setting that ships (seed 2: its program solves in a few seconds),
    # to the shipped value
    assert main(["bound", "random_10", "--seed", "2", "--limit-time", "60", "--no-hindsight",
                 "--quiet"]) == 0
    shipped = json.loads(capsys.readouterr().out)
    assert shipped["shipped"] is True
    assert main(["bound", "random_10", "--seed", "2", "--limit-time", "60", "--no-hindsight",
                 "--quiet", "--solve"]) == 0
    solved = json.loads(capsys.readouterr().out)
    assert "shipped" not in solved
    assert solved["upper_bound_tasks"] == shipped["upper_bound_tasks"] == 11
