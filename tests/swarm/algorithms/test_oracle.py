"""The oracle: exact optimum on hand-built instances, caching, and never below any method."""

from __future__ import annotations

from dataclasses import replace

import pytest

from swarm.agent.actions import Action
from swarm.agent.views import Kind, SelfState, SensedPoint
from swarm.algorithms import oracle, registered
from swarm.algorithms.common import beacon_of
from swarm.algorithms.oracle import Oracle, OracleParams, Problem, solve
from swarm.testing.fakes import charge, drive, me, task, view
from tools.runs.single import RunSpec, run_once

TASKS = (task(0, 0.0, 0.0), task(1, 4.0, 0.0))
CHARGES = (charge(0, 2.0, 0.0),)


def _problem(agents: list[SelfState], tasks: tuple[SensedPoint, ...] = TASKS,
             charges: tuple[SensedPoint, ...] = CHARGES, t: float = 0.0) -> Problem:
    return Problem(t, tuple(sorted((beacon_of(a) for a in agents), key=lambda b: b.id)),
                   tasks, charges)


# UAV 2 has the power for task 0 only (1 + 3 + 2 km back = 6); worker 4 goes offline at
# minute 10, so it can finish task 1 (arrive 5, done 8) but not task 0 (arrive 20.6).
# Nearest-first would give UAV 1 and worker 3 task 0 and leave one match; the optimum is two.
AGENTS = [me(1, Kind.UAV, 1.0, 0.0), me(2, Kind.UAV, -1.0, 0.0, power=6.0),
          me(3, Kind.WORKER, 0.0, 1.0, down=100.0), me(4, Kind.WORKER, 4.0, 1.0, down=10.0)]


def test_oracle_finds_the_known_optimum_of_a_hand_built_instance() -> None:
    sol = solve(_problem(AGENTS))
    assert sol.status == 0
    assert sol.task_triples == ((1, 4, 1), (2, 3, 0))
    assert sol.action(1) == Action.task(1) and sol.action(2) == Action.task(0)
    assert sol.action(3) == Action.task(0) and sol.action(4) == Action.task(1)


def test_oracle_respects_downtimes_and_constraint_7() -> None:
    late = [me(1, Kind.UAV, 1.0, 0.0, down=3.5), me(3, Kind.WORKER, 0.0, 0.2)]
    # UAV: arrives at task 0 at 1.0, the worker at 1.0, 3 min of work: done 4.0 > downtime 3.5
    assert solve(_problem(late)).task_triples == ()
    weak = [me(1, Kind.UAV, 1.0, 0.0, power=5.9), me(3, Kind.WORKER, 0.0, 0.2)]
    assert solve(_problem(weak)).task_triples == ()  # 1 + 3 + 2 > 5.9


def test_oracle_told_limit_time_plans_no_task_that_would_finish_after_it() -> None:
    agents = [me(1, Kind.UAV, 1.0, 0.0), me(3, Kind.WORKER, 0.0, 0.2)]  # done at 1 + 3 = 4.0
    pb = _problem(agents, tasks=(TASKS[0],))
    assert len(solve(pb).task_triples) == 1
    assert solve(replace(pb, limit_time=3.9)).task_triples == ()
    assert len(solve(replace(pb, limit_time=4.1)).task_triples) == 1


def test_oracle_prefers_a_task_to_a_charge_and_charges_the_emptiest_uav() -> None:
    agents = [me(1, Kind.UAV, 1.0, 0.0, power=20.0), me(2, Kind.UAV, 2.0, 1.0, power=10.0),
              me(3, Kind.WORKER, 0.0, 0.5), me(5, Kind.VEHICLE, 2.0, 2.0)]
    sol = solve(_problem(agents, tasks=(TASKS[0],)))
    assert [t[2] for t in sol.task_triples] == [0]
    # the other UAV charges; one vehicle: the emptier UAV (deficit 20 km) if it is not on the task
    assert len(sol.charge_triples) == 1
    assert {sol.task_triples[0][0], sol.charge_triples[0][0]} == {1, 2}
    assert sol.charge_triples[0][1] == 5


def test_oracle_solves_each_distinct_problem_once() -> None:
    pb = _problem(AGENTS, t=1.25)
    before = dict(oracle.stats)
    first, again = solve(pb), solve(pb)
    assert first is again
    assert oracle.stats["solves"] == before["solves"] + 1
    assert oracle.stats["hits"] == before["hits"] + 1


def test_every_oracle_agent_commits_its_own_part_of_the_same_plan() -> None:
    views = [view(a, TASKS, CHARGES, sense_all=True) for a in AGENTS]
    commits, phases, _ = drive(Oracle, OracleParams(), views)
    assert phases == 1
    assert commits == {1: Action.task(1), 2: Action.task(0), 3: Action.task(0), 4: Action.task(1)}


def test_free_workers_are_positioned_at_untaken_tasks() -> None:
    agents = [me(3, Kind.WORKER, 0.0, 1.0), me(4, Kind.WORKER, 4.0, 1.0)]  # no UAV online
    sol = solve(_problem(agents))
    assert sol.task_triples == () and sol.staged == (3, 4)
    assert sol.action(3) == Action.task(0) and sol.action(4) == Action.task(1)


def test_oracle_full_run_is_clean_and_deterministic() -> None:
    spec = RunSpec(scenario="random_10", algorithm="oracle", limit_time=30, seed=0)
    a = run_once(spec)
    oracle._CACHE.clear()  # solve again rather than replay the memoized plans
    b = run_once(spec)
    assert a["agent_errors"] == 0 and a["invalid_commits"] == 0 and a["phase_timeouts"] == 0
    assert max(e["phases"] for e in a["epochs"]) == 1
    assert a["schedule_digest"] == b["schedule_digest"]


@pytest.mark.slow
@pytest.mark.parametrize(("limit_time", "seed"), [(60, 0), (60, 1), (60, 2), (90, 3), (120, 4)])
def test_oracle_completion_is_never_below_any_decentralized_method(limit_time: int,
                                                                   seed: int) -> None:
    def done(algo: str) -> int:
        told = {"limit_time": limit_time} if algo == "oracle" else {}  # the planner knows LimitTime
        spec = RunSpec(scenario="random_10", algorithm=algo, limit_time=limit_time, seed=seed,
                       algo_params=told)
        return int(run_once(spec)["tasks_completed"])

    best = done("oracle")
    # hindsight plans with the future known (and starts from this planner's schedule)
    others = {name: done(name) for name in registered() if name not in ("oracle", "hindsight")}
    assert others, "no decentralized method registered"
    beaten = {n: c for n, c in others.items() if c > best}
    assert not beaten, f"oracle {best} < {beaten} (random_10, limit {limit_time}, seed {seed})"
