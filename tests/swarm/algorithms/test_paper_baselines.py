"""The paper's GREEDY and K-WTA as written (greedy-paper, kwta-paper) on hand-built views."""

from __future__ import annotations

from swarm.agent.actions import Action, ActionKind
from swarm.agent.views import Kind
from swarm.algorithms.claims import ClaimParams
from swarm.algorithms.greedy import Greedy
from swarm.algorithms.greedy_paper import GreedyPaper
from swarm.algorithms.kwta import Kwta, KwtaParams, TopK
from swarm.algorithms.kwta_paper import KwtaPaper
from swarm.testing.fakes import charge, drive, me, task, view

T = [task(0, 0.0, 0.0), task(1, 3.0, 0.0)]
C = [charge(0, 0.0, 5.0)]


def test_greedy_paper_worker_takes_its_nearest_task_not_the_uavs() -> None:
    # the strong row's worker follows the UAV to task 1; the paper's worker does not
    uav = me(1, Kind.UAV, 3.5, 0.0, radius=2.0)  # senses task 1 only
    views = [view(uav, T, [charge(0, 3.5, 1.0)]), view(me(3, Kind.WORKER, 0.0, 0.5), T, C)]
    strong, _, _ = drive(Greedy, ClaimParams(), views)
    paper, phases, _ = drive(GreedyPaper, ClaimParams(), views)
    assert strong == {1: Action.task(1), 3: Action.task(1)}
    assert paper == {1: Action.task(1), 3: Action.task(0)}
    assert phases == ClaimParams().max_rounds


def test_greedy_paper_nearest_same_kind_claimant_keeps_the_point_loser_moves_on() -> None:
    views = [view(me(1, Kind.UAV, 1.0, 0.0), T, C), view(me(2, Kind.UAV, -0.5, 0.0), T, C),
             view(me(3, Kind.WORKER, 0.0, 1.0), T, C), view(me(4, Kind.WORKER, 0.5, 1.0), T, C)]
    commits, _, history = drive(GreedyPaper, ClaimParams(), views)
    assert {i: c.point for i, c in history[1].items()} == {1: 0, 2: 0, 3: 0, 4: 0}
    # UAV 2 (0.5 km) beats UAV 1 (1 km); worker 3 (1 km) beats worker 4 (1.118 km)
    assert commits == {1: Action.task(1), 2: Action.task(0), 3: Action.task(0),
                       4: Action.task(1)}


def test_greedy_judges_whether_a_partner_can_come_and_the_papers_greedy_does_not() -> None:
    # the worker reaches task 1 in time but not the nearest, task 0; charge 0 (the same id
    # as task 0, the other kind) lies next to the worker
    tasks = [task(0, 0.0, 0.0), task(1, 2.0, 0.0)]
    cs = [charge(0, 4.0, 0.5)]
    uav = view(me(1, Kind.UAV, -0.5, 0.0), tasks, cs)
    worker = view(me(3, Kind.WORKER, 4.0, 0.0, down=15.0), tasks, cs)
    _, _, history = drive(Greedy, ClaimParams(), [uav, worker])
    assert history[1][1].point == 1  # round 1: the UAV prefers the task a partner can reach
    commits, _, _ = drive(GreedyPaper, ClaimParams(), [uav, worker])
    assert commits[1] == Action.task(0)  # the paper's UAV takes the nearest anyway


def test_kwta_paper_intersection_in_own_score_order() -> None:
    a, b, c, d, e = (task(k, x, 0.0) for k, x in enumerate([1.0, 2.0, 3.0, 4.0, 5.0]))
    tasks, cs = [a, b, c, d, e], [charge(0, 2.0, 1.0)]
    views = [view(me(1, Kind.UAV, 0.0, 0.0), tasks, cs), view(me(3, Kind.WORKER, 2.7, 0.0), tasks, cs)]
    p = KwtaParams(k1=3, k2=4)
    strong, _, _ = drive(Kwta, p, views)
    paper, phases, history = drive(KwtaPaper, p, views)
    assert history[1][3] == TopK(int(ActionKind.TASK), (2, 1, 3, 0))
    assert strong == {1: Action.task(1), 3: Action.task(1)}  # joint ranking agrees on b
    # each side takes its own best shared point: the UAV a (0), the worker c (2)
    assert paper == {1: Action.task(0), 3: Action.task(2)}
    assert phases == p.max_rounds + 1


def test_kwta_paper_tries_nothing_beyond_its_top_k() -> None:
    tasks = [task(0, 1.0, 0.0), task(1, 2.0, 0.0)]
    views = [view(me(1, Kind.UAV, 0.0, 0.0), tasks, C), view(me(2, Kind.UAV, 0.5, 0.0), tasks, C)]
    strong, _, _ = drive(Kwta, KwtaParams(k1=1), views)
    paper, _, _ = drive(KwtaPaper, KwtaParams(k1=1), views)
    # both rank task 0 first and UAV 2 is nearer; the strong row falls back to task 1
    assert strong == {1: Action.task(1), 2: Action.task(0)}
    assert paper == {1: Action.stay(), 2: Action.task(0)}


def test_kwta_paper_without_intersection_attempts_its_top_k_in_score_order() -> None:
    tasks = [task(0, 1.0, 0.0), task(1, 2.0, 0.0), task(2, 3.0, 0.0)]
    views = [view(me(1, Kind.UAV, 0.0, 0.0), tasks, C), view(me(2, Kind.UAV, 0.5, 0.0), tasks, C)]
    commits, _, _ = drive(KwtaPaper, KwtaParams(k1=2), views)
    assert commits == {1: Action.task(1), 2: Action.task(0)}
