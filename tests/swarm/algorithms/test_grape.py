"""GRAPE: marginal-contribution coalition utilities, the (evolution, stamp) mutex, Nash stability."""

from __future__ import annotations

import math
from typing import Any

import pytest

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Received
from swarm.agent.views import Kind
from swarm.algorithms.grape import VOID, GrapeParams, GrapeState, role_of
from tests.guarantee_tools import deciding, drive, me, point, run_checked, view

TASKS = [point(0, 0.0, 0.0), point(1, 2.0, 0.0)]
CHARGES = [point(0, 0.0, 1.0, cost=0.0)]
UAV_T, WORKER_T = role_of(Kind.UAV, ActionKind.TASK), role_of(Kind.WORKER, ActionKind.TASK)


def _uav() -> Any:
    return drive("grape", [view(me(0, Kind.UAV, 0.0, 0.5), TASKS, CHARGES)], max_phases=1)[1][0]


def test_a_task_is_worth_something_only_with_a_partner_and_only_what_a_uav_adds() -> None:
    g, p = _uav(), GrapeParams()
    e = [math.exp(-g.eta[pt] / p.horizon_min) for pt in (0, 1)]
    worker_eta = 5.0
    u = g.utilities({0: VOID, 5: (WORKER_T, 0, worker_eta)})  # a worker heads to A, nobody to B
    e_pair = math.exp(-max(g.eta[0], worker_eta) / p.horizon_min)
    assert u[0] == pytest.approx(e_pair + p.beta * e[0])
    assert u[1] == pytest.approx(p.beta * e[1])  # first at B, but no partner: no task value
    assert u[-1] == 0.0
    # a UAV that reaches A before u0 already does everything u0 could: u0 adds nothing there
    u = g.utilities({0: VOID, 5: (WORKER_T, 0, worker_eta), 6: (UAV_T, 0, 0.1)})
    assert u[0] == pytest.approx(0.0)
    # one that arrives after both u0 and the worker leaves u0 the earlier arrival's value
    u = g.utilities({0: VOID, 5: (WORKER_T, 0, 1.0), 6: (UAV_T, 0, 9.0)})
    assert u[0] > 0.0


def test_the_mutex_adopts_the_highest_evolution_and_stamp_with_a_full_partition() -> None:
    g = _uav()
    assert g.choice(0)[:2] == (UAV_T, 0)  # its first choice, alone: the nearest task, A
    g.table = {5: None, 6: None, 7: None}
    lower = GrapeState(1, 0.9, True, (5, WORKER_T, 0), (1.0,), (), (), (), 0, 1, ())
    higher = GrapeState(2, 0.1, True, (5, WORKER_T, 1, 6, UAV_T, 0), (1.0, 0.1), (), (), (), 0, 1, ())
    header_only = GrapeState(3, 0.5, False, (), (), (), (), (), 0, 1, ())  # no partition to adopt
    g.on_phase([Received(5, lower), Received(6, higher), Received(7, header_only)])
    assert g.lineage[5] == (WORKER_T, 1, 1.0) and g.lineage[6] == (UAV_T, 0, 0.1)
    # in the adopted partition u0 is a redundant second UAV at A, so it moves to the worker at
    # B, which bumps the evolution number of the adopted partition and draws a new stamp
    assert g.choice(0)[:2] == (UAV_T, 1) and g.evolution == 3 and g.moves == 1


def test_two_uavs_split_over_two_paired_tasks_and_the_partition_is_nash_stable() -> None:
    states = [me(0, Kind.UAV, 0.0, 0.4), me(1, Kind.UAV, 0.1, 0.4),
              me(2, Kind.WORKER, 0.0, -0.2), me(3, Kind.WORKER, 2.0, -0.2)]
    commits, logic, _ = drive("grape", [view(s, TASKS, CHARGES) for s in states])
    assert {commits[0], commits[1]} == {Action.task(0), Action.task(1)}
    assert commits[2] == Action.task(0) and commits[3] == Action.task(1)
    assert all(lg.converged and not lg.wants_to_move() for lg in logic.values())
    assert len({tuple(sorted(lg.partition().items())) for lg in logic.values()}) == 1


def _committed(lg: Any, action: Action) -> Any:
    """An agent's choice rebuilt from its committed action and its own arrival time."""
    return VOID if action.point < 0 else (lg.role, action.point, lg.eta[action.point])


def test_every_epoch_ends_in_a_verified_nash_stable_partition() -> None:
    rounds: list[int] = []
    unstable: list[tuple[int, int]] = []

    def check(epoch: int, out: Any, logic: Any) -> None:
        commits = deciding(out, logic)
        for a, c in commits.items():
            lg = logic[a]
            assert lg.converged and not lg.hit_bound, f"epoch {epoch}: agent {a} did not converge"
            assert c.action.kind == ActionKind.STAY or c.action.point in lg.aset.points
            # the partition of a's component from the *committed* actions
            final = {b: _committed(logic[b], commits[b].action) for b in lg.flood.known}
            assert {b: final[b] for b in lg.partition()} == lg.partition()
            if lg.wants_to_move(final):
                unstable.append((epoch, a))
        rounds.append(max((c.rounds for c in commits.values()), default=0))

    epochs = run_checked("grape", check, seed=0, limit_time=60.0)
    assert sum(e["agents"] for e in epochs) > 100
    assert unstable == []
    print("grape rounds per epoch:", rounds)


def test_an_agent_at_max_rounds_commits_its_current_choice_and_says_so(caplog: Any) -> None:
    states = [me(0, Kind.UAV, 0.0, 0.4), me(1, Kind.UAV, 0.1, 0.4),
              me(2, Kind.WORKER, 0.0, -0.2), me(3, Kind.WORKER, 2.0, -0.2)]
    commits, logic, phases = drive("grape", [view(s, TASKS, CHARGES) for s in states],
                                   params={"max_rounds": 2})
    assert phases == 2 and all(lg.hit_bound for lg in logic.values())
    assert all(commits[a] == logic[a]._action() for a in commits)
    assert "hit max_rounds" in caplog.text


def test_a_neighbour_missing_initial_choices_after_the_flood_gets_them_all_again() -> None:
    states = [me(0, Kind.UAV, 0.0, 0.4), me(2, Kind.WORKER, 0.0, -0.2), me(3, Kind.WORKER, 2.0, -0.2)]
    _, logic, _ = drive("grape", [view(s, TASKS, CHARGES) for s in states])
    g = logic[0]
    assert len(g.base) == 3 and g.flood.settled
    behind = GrapeState(g.evolution, g.stamp, False, (), (), (), (), (), 1, g.flood.last_active, ())
    step = g.on_phase([Received(2, behind), Received(3, behind)])
    assert step.send.base[0::3] == (0, 2, 3)  # all three initial choices, resent
    ok = behind._replace(known=3)
    assert g.on_phase([Received(2, ok), Received(3, ok)]).send.base == ()
