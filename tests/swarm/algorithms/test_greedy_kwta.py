"""GREEDY and K-WTA decision rules on hand-built views, and full runs."""

from __future__ import annotations

import pytest

from swarm.agent.actions import Action, ActionKind
from swarm.agent.messages import Beacon
from swarm.agent.registry import make_params
from swarm.agent.views import Kind
from swarm.algorithms.claims import Claim, ClaimParams, taken_points
from swarm.algorithms.greedy import Greedy
from swarm.algorithms.kwta import Kwta, KwtaParams, TopK
from swarm.testing.fakes import charge, drive, me, task, view
from tools.runs.single import RunSpec, run_once

T = [task(0, 0.0, 0.0), task(1, 3.0, 0.0)]
C = [charge(0, 0.0, 5.0)]


def _beacon(i: int, kind: Kind) -> Beacon:
    return Beacon(i, int(kind), 0.0, 0.0, 30.0, 30.0, 1.0, 0.0, False, 0.0, 60.0)


def test_taken_points_nearest_claimant_of_the_same_kind_keeps_the_point() -> None:
    table = {2: _beacon(2, Kind.UAV), 3: _beacon(3, Kind.UAV), 4: _beacon(4, Kind.WORKER)}
    mine = {0: 1.0, 1: 2.0, 5: 1.0}
    claims = {2: Claim(int(ActionKind.TASK), 0, 0.5),  # nearer UAV: takes point 0
              3: Claim(int(ActionKind.TASK), 1, 2.5),  # farther UAV: I keep point 1
              4: Claim(int(ActionKind.TASK), 5, 0.1)}  # a worker never competes with a UAV
    assert taken_points(1, Kind.UAV, ActionKind.TASK, mine, table, claims) == {0}
    # equal distance: the lower id keeps it
    tie = {2: Claim(int(ActionKind.TASK), 0, 1.0)}
    assert taken_points(1, Kind.UAV, ActionKind.TASK, mine, table, tie) == set()
    assert taken_points(3, Kind.UAV, ActionKind.TASK, mine, table, tie) == {0}


def test_greedy_loser_moves_to_its_next_nearest_point_and_workers_pair_up() -> None:
    views = [view(me(1, Kind.UAV, 1.0, 0.0), T, C), view(me(2, Kind.UAV, -0.5, 0.0), T, C),
             view(me(3, Kind.WORKER, 0.0, 1.0), T, C), view(me(4, Kind.WORKER, 3.0, 1.0), T, C)]
    commits, phases, _ = drive(Greedy, ClaimParams(), views)
    # both UAVs are nearest to task 0; UAV 2 is nearer and keeps it, UAV 1 yields to task 1
    assert commits == {1: Action.task(1), 2: Action.task(0), 3: Action.task(0), 4: Action.task(1)}
    assert phases == ClaimParams().max_rounds


def test_greedy_worker_follows_the_uav_rather_than_its_nearest_task() -> None:
    uav = me(1, Kind.UAV, 3.5, 0.0, radius=2.0)  # senses task 1 only
    views = [view(uav, T, [charge(0, 3.5, 1.0)]), view(me(3, Kind.WORKER, 0.0, 0.5), T, C)]
    commits, _, history = drive(Greedy, ClaimParams(), views)
    assert history[1][3].point == 0  # round 1: the nearest task
    assert commits == {1: Action.task(1), 3: Action.task(1)}


def test_greedy_busy_agent_commits_stay_at_once() -> None:
    v = view(me(1, Kind.UAV, 0.0, 0.0, busy=True), T, C)
    commits, _, _ = drive(Greedy, ClaimParams(), [v, view(me(3, Kind.WORKER, 0.0, 1.0), T, C)])
    assert commits[1] == Action.stay()


def test_kwta_commits_the_intersection_of_the_top_k_lists() -> None:
    tasks = [task(k, x, 0.0) for k, x in enumerate([1.0, 2.0, 3.0, 6.0, 7.0])]
    cs = [charge(0, 2.0, 1.0)]
    p = KwtaParams(k1=2, k2=3)
    views = [view(me(1, Kind.UAV, 0.0, 0.0), tasks, cs), view(me(3, Kind.WORKER, 4.5, 0.0), tasks, cs)]
    commits, phases, history = drive(Kwta, p, views)
    assert history[1][1] == TopK(int(ActionKind.TASK), (0, 1))  # the UAV's top K1
    assert history[1][3] == TopK(int(ActionKind.TASK), (2, 3, 1))  # the worker's top K2
    assert commits == {1: Action.task(1), 3: Action.task(1)}  # the only common point
    assert phases == p.max_rounds + 1


def test_kwta_ranks_shared_points_by_both_ranks_so_uav_and_worker_agree() -> None:
    a, b, c, d, e = (task(k, x, 0.0) for k, x in enumerate([1.0, 2.0, 3.0, 4.0, 5.0]))
    tasks, cs = [a, b, c, d, e], [charge(0, 2.0, 1.0)]
    # UAV ranks a, b, c; worker (at x = 2.7) ranks c, b, d, a. Own order first would send
    # the UAV to a and the worker to c. Rank sums: a 3, b 2, c 2; the tie goes by the UAV's
    # order, so both choose b.
    views = [view(me(1, Kind.UAV, 0.0, 0.0), tasks, cs), view(me(3, Kind.WORKER, 2.7, 0.0), tasks, cs)]
    commits, _, history = drive(Kwta, KwtaParams(k1=3, k2=4), views)
    assert history[1][3].points == (2, 1, 3, 0)
    assert commits == {1: Action.task(1), 3: Action.task(1)}


def test_kwta_without_intersection_attempts_points_in_score_order() -> None:
    tasks = [task(0, 1.0, 0.0), task(1, 2.0, 0.0)]
    views = [view(me(1, Kind.UAV, 0.0, 0.0), tasks, C), view(me(2, Kind.UAV, 0.5, 0.0), tasks, C)]
    commits, _, _ = drive(Kwta, KwtaParams(k1=1), views)
    # both rank task 0 first; UAV 2 is nearer and keeps it, UAV 1 goes down its list
    assert commits == {1: Action.task(1), 2: Action.task(0)}


def test_kwta_params_are_typed_and_unknown_ones_rejected() -> None:
    assert make_params(Kwta, {"k1": 4}) == KwtaParams(k1=4)
    with pytest.raises(ValueError, match="k3"):
        make_params(Kwta, {"k3": 1})
    with pytest.raises(ValueError, match="k1"):
        make_params(Kwta, {"k1": 0})


@pytest.mark.parametrize(("algo", "phases"), [("greedy", 6), ("kwta", 7), ("greedy-paper", 6),
                                             ("kwta-paper", 7)])
def test_full_run_is_clean_and_bounded(algo: str, phases: int) -> None:
    spec = RunSpec(scenario="random_10", algorithm=algo, limit_time=30, seed=0)
    a = run_once(spec)  # determinism under a seed: the conformance kit checks it
    assert a["agent_errors"] == 0 and a["invalid_commits"] == 0 and a["phase_timeouts"] == 0
    assert max(e["phases"] for e in a["epochs"]) == phases
