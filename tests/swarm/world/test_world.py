"""Physics of the world (docs/spec.md §1-2), one rule per test."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.agent.actions import Action
from swarm.world import Status, World
from tests.helpers import setup, uav, vehicle, worker


def test_agent_moves_straight_at_its_speed_and_stops_on_arrival_without_overshoot() -> None:
    w = World(setup([worker(0, 0, 0, speed=0.5)], tasks=[(3, 4)]), limit_time=100)
    w.advance(0)
    w.apply({0: Action.task(0)})
    w.advance(4)  # 2 km of 5 flown
    assert (w.x[0], w.y[0]) == pytest.approx((1.2, 1.6))
    w.advance(50)
    assert (w.x[0], w.y[0]) == (3.0, 4.0)
    assert w.moved[0] == pytest.approx(5.0)
    assert w.status[0] == Status.WAITING


def test_uav_energy_falls_by_distance_flown() -> None:
    w = World(setup([uav(0, 0, 0, power=20)], charges=[(6, 8)]), limit_time=100)
    w.advance(0)
    w.apply({0: Action.charge(0)})
    w.advance(5)
    assert w.energy[0] == pytest.approx(15.0)
    w.advance(30)
    assert w.energy[0] == pytest.approx(10.0)


def test_uav_that_runs_dry_in_flight_is_stranded_where_it_stops() -> None:
    w = World(setup([uav(0, 0, 0, power=4)], charges=[(10, 0)]), limit_time=100)
    w.advance(0)
    w.apply({0: Action.charge(0)})
    w.advance(20)
    assert w.stranded[0] and w.energy[0] == 0.0
    assert w.x[0] == pytest.approx(4.0)
    w.apply({0: Action.charge(0)})  # a stranded UAV takes no new target
    w.advance(40)
    assert w.x[0] == pytest.approx(4.0)


def test_task_runs_when_uav_and_worker_meet_then_costs_the_uav_its_energy() -> None:
    # constraint 1 and 2: duration T_costPow / uRge, energy - T_costPow
    w = World(setup([uav(0, 0, 0, speed=1.0), worker(1, 2, 0, speed=0.5)], tasks=[(2, 0)],
                    cost=3.0), limit_time=100)
    w.advance(0)
    w.apply({0: Action.task(0), 1: Action.task(0)})
    w.advance(2.5)
    assert w.status[0] == Status.TASKING and w.status[1] == Status.TASKING
    w.advance(4.99)
    assert not w.task_done[0]
    w.advance(5.0)
    assert w.task_done[0] and w.counters.completion_times == [pytest.approx(5.0)]
    assert w.energy[0] == pytest.approx(40 - 2 - 3)


def test_task_waits_for_the_later_partner_and_uses_the_uav_speed_for_its_duration() -> None:
    w = World(setup([uav(0, 0, 0, speed=2.0), worker(1, 10, 0, speed=0.5)], tasks=[(10, 0)],
                    cost=4.0), limit_time=100)
    w.advance(0)
    w.apply({0: Action.task(0), 1: Action.task(0)})
    w.advance(4.9)
    assert w.status[0] == Status.MOVING and w.status[1] == Status.WAITING
    w.advance(5.5)  # the UAV arrived at t=5: the task runs 4 / 2 = 2 min
    assert w.status[0] == Status.TASKING and w.status[1] == Status.TASKING
    w.advance(6.99)
    assert not w.task_done[0]
    w.advance(7.0)
    assert w.task_done[0]


def test_one_pair_per_task_and_extra_arrivals_wait_then_are_released() -> None:
    w = World(setup([uav(0, 0, 0), uav(1, 0, 0), worker(2, 1, 0)], tasks=[(1, 0)]),
              limit_time=100)
    w.advance(0)
    w.apply({0: Action.task(0), 1: Action.task(0), 2: Action.task(0)})
    w.advance(2)
    assert w.task_exec[0] == (0, 2)  # first come (ties by id)
    assert w.status[1] == Status.WAITING
    w.advance(10)
    assert w.counters.tasks_done == 1 and w.status[1] == Status.IDLE
    assert w.energy[1] == pytest.approx(39.0)  # flew 1 km, did no task


def test_task_needs_a_worker_uav_alone_does_nothing() -> None:
    w = World(setup([uav(0, 0, 0)], tasks=[(1, 0)]), limit_time=100)
    w.advance(0)
    w.apply({0: Action.task(0)})
    w.advance(50)
    assert not w.task_done[0] and w.status[0] == Status.WAITING


def test_charging_fills_to_fullpower_at_the_vehicle_rate() -> None:
    # constraints 3 and 4: (Fullpower - uPow) / V_chargePow minutes
    w = World(setup([uav(0, 0, 0, power=12, full=40), vehicle(1, 0, 0, rate=10)], charges=[(0, 0)]),
              limit_time=100)
    w.advance(0)
    w.apply({0: Action.charge(0), 1: Action.charge(0)})
    w.advance(2.79)
    assert w.status[0] == Status.CHARGING
    w.advance(2.8)
    assert w.energy[0] == pytest.approx(40.0)
    assert w.counters.charging_events == 1


def test_charging_is_first_come_first_served_at_one_vehicle() -> None:
    agents = [uav(0, 2, 0, power=20), uav(1, 1, 0, power=30), vehicle(2, 0, 0, rate=10)]
    w = World(setup(agents, charges=[(0, 0)]), limit_time=100)
    w.advance(0)
    w.apply({0: Action.charge(0), 1: Action.charge(0), 2: Action.charge(0)})
    # UAV 1 arrives at t=1 (energy 29) and charges until 2.1; UAV 0 arrives at t=2 (energy
    # 18), waits, and is served from 2.1 for 2.2 min
    w.advance(2.05)
    assert w.status[1] == Status.CHARGING and w.status[0] == Status.WAITING
    w.advance(2.15)
    assert w.status[1] == Status.IDLE and w.energy[1] == pytest.approx(40.0)
    assert w.status[0] == Status.CHARGING
    w.advance(4.29)
    assert w.status[0] == Status.CHARGING
    w.advance(4.3 + 1e-9)
    assert w.energy[0] == pytest.approx(40.0) and w.counters.charging_events == 2


def test_busy_agents_keep_their_state_across_epochs_and_ignore_commits() -> None:
    w = World(setup([uav(0, 0, 0, power=0.5), vehicle(1, 0, 0, rate=1)], charges=[(0, 0)],
                    tasks=[(5, 5)]), limit_time=100)
    w.advance(0)
    w.apply({0: Action.charge(0), 1: Action.charge(0)})
    w.advance(5)  # charging lasts 39.5 min
    assert w.busy(0) and w.busy(1)
    w.apply({0: Action.task(0), 1: Action.stay()})
    w.advance(10)
    assert w.status[0] == Status.CHARGING and w.status[1] == Status.CHARGING


def test_downtime_mid_task_aborts_it_and_the_task_stays_open() -> None:
    w = World(setup([uav(0, 0, 0, down=2.0), worker(1, 0, 0)], tasks=[(0, 0)]), limit_time=100)
    w.advance(0)
    w.apply({0: Action.task(0), 1: Action.task(0)})
    w.advance(10)
    assert not w.task_done[0] and w.counters.aborted_tasks == 1
    assert not w.online[0]
    assert w.open_tasks()[0]
    assert w.energy[0] == pytest.approx(38.0)  # flew 2 of the task's 3 km


def test_work_that_would_finish_after_limit_time_does_not_count() -> None:
    w = World(setup([uav(0, 0, 0), worker(1, 0, 0)], tasks=[(0, 0)]), limit_time=2.0)
    w.advance(0)
    w.apply({0: Action.task(0), 1: Action.task(0)})
    w.advance(100)
    assert w.now == 2.0 and not w.task_done[0]


def test_offline_agents_appear_at_uptime_and_vanish_at_downtime() -> None:
    w = World(setup([worker(0, 0, 0, up=10, down=20)]), limit_time=100)
    w.advance(9.99)
    assert w.online_indices() == []
    w.advance(10)
    assert w.online_indices() == [0]
    w.advance(20)
    assert w.online_indices() == []


def test_events_do_not_depend_on_how_time_is_stepped() -> None:
    def run(step: float) -> tuple[list[float], list[float]]:
        agents = [uav(0, 0, 0), uav(1, 3, 3, power=9), worker(2, 2, 1), worker(3, 4, 4),
                  vehicle(4, 5, 5, rate=7)]
        w = World(setup(agents, tasks=[(2, 2), (4, 4)], charges=[(5, 5)]), limit_time=60)
        w.advance(0)
        w.apply({0: Action.task(0), 2: Action.task(0), 1: Action.task(1), 3: Action.task(1),
                 4: Action.charge(0)})
        t = 0.0
        while t < 30:
            t = min(30.0, t + step)
            w.advance(t)
        w.apply({1: Action.charge(0)})
        w.advance(60)
        return w.counters.completion_times, [*w.x, *w.y, *w.energy]

    coarse, fine = run(5.0), run(0.1)
    assert coarse[0] == pytest.approx(fine[0])
    assert coarse[1] == pytest.approx(fine[1])


def test_commit_of_the_wrong_point_kind_counts_invalid_and_means_stay() -> None:
    w = World(setup([worker(0, 0, 0)], tasks=[(1, 1)], charges=[(2, 2)]), limit_time=10)
    w.advance(0)
    w.apply({0: Action.charge(0), 99: Action.task(0)})
    assert w.counters.invalid_commits == 2
    assert w.status[0] == Status.IDLE and not math.isinf(w.x[0])


def test_views_list_only_open_tasks_and_charges_within_radius() -> None:
    w = World(setup([worker(0, 0, 0, radius=5)], tasks=[(3, 4), (3, 4.01), (1, 0)],
                    charges=[(5, 0), (5.01, 0)]), limit_time=10)
    w.task_done[2] = True
    w.advance(0)
    (v,) = w.views(0, [0])
    assert [t.id for t in v.tasks] == [0]
    assert [c.id for c in v.charges] == [0]


def test_a_decision_that_takes_time_takes_effect_then_and_the_old_course_holds_until() -> None:
    # --decision-time world: the agent keeps flying to its old target until its new decision
    # lands, and a newer decision replaces one still on its way
    w = World(setup([worker(0, 0, 0, speed=1.0)], tasks=[(10, 0), (0, 10)]), limit_time=100)
    w.advance(0)
    w.apply({0: Action.task(0)})
    w.advance(5)
    w.apply({0: Action.task(1)}, {0: 2.0})
    w.advance(6.5)
    assert (w.x[0], w.y[0]) == pytest.approx((6.5, 0.0))  # still on the old course
    w.advance(7)
    assert w.tgt[0] == 1 and (w.x[0], w.y[0]) == pytest.approx((7.0, 0.0))  # turned here
    w.advance(8)
    assert w.x[0] < 7.0 and w.y[0] > 0.0
    w.apply({0: Action.task(0)}, {0: 1.0})
    w.apply({0: Action.stay()})  # at once: the decision on its way is void
    w.advance(20)
    assert w.status[0] == Status.IDLE and w.tgt[0] == -1


def test_a_late_decision_lands_by_the_same_rules_as_an_instant_one() -> None:
    # an agent that went offline (or is busy) when its decision lands keeps its state;
    # a point of the wrong kind counts as invalid then, not before
    w = World(setup([worker(0, 0, 0, down=3.0), vehicle(1, 0, 0)], tasks=[(10, 0)]),
              limit_time=100)
    w.advance(0)
    w.apply({0: Action.task(0), 1: Action.task(0)}, {0: 5.0, 1: 1.0})
    assert w.counters.invalid_commits == 0
    w.advance(10)
    assert w.counters.invalid_commits == 1  # the vehicle's, at minute 1
    assert not w.online[0] and w.x[0] == 0.0


@pytest.mark.parametrize("seed", range(4))
def test_the_sensing_query_is_the_same_on_every_pair_and_through_the_tree(seed: int) -> None:
    # a small swarm tests every (agent, point) pair at once, a large one a k-d tree's
    # candidates: the same points, in the same order, with the same exact rule
    from swarm.world.engine import _within_dense, _within_tree

    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 300)), int(rng.integers(1, 300))
    pos = rng.uniform(0, 40, (n, 2))
    rad = rng.uniform(0.5, 12, n)
    px, py = rng.uniform(0, 40, m), rng.uniform(0, 40, m)
    px[: m // 5] = pos[0, 0] + rad[0]  # points exactly on the first agent's range
    py[: m // 5] = pos[0, 1]
    keep = rng.random(m) < 0.7 if seed % 2 else None
    assert _within_dense(pos, rad, px, py, keep) == _within_tree(pos, rad, px, py, keep)
