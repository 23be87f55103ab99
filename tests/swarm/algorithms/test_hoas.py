"""HoAs-PALN's rules (docs/spec.md §4) on hand-built views and neighbourhoods."""

from __future__ import annotations

import math

import pytest

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Received
from swarm.agent.messages import Beacon
from swarm.agent.registry import make_params
from swarm.agent.views import Kind, SensedPoint
from swarm.algorithms.common import (
    action_set,
    charge_feasible,
    r_charge,
    r_task,
    task_feasible,
    uav_mode,
)
from swarm.algorithms.hoas import (
    HoasPaln,
    HoasRaln,
    Proposal,
    Stability,
    charge_reward,
    sample_index,
    softmax,
    task_reward,
)
from tests.helpers import me, view, world_of


def beacon(i: int, kind: Kind, x: float, y: float, *, speed: float = 0.5, power: float = 0.0,
           full: float = 0.0, rate: float = 0.0, busy: bool = False) -> Beacon:
    return Beacon(i, int(kind), x, y, power, full, speed, rate, busy, 0.0, 60.0)


def pt(i: int, x: float, y: float, cost: float = 3.0) -> SensedPoint:
    return SensedPoint(i, x, y, cost, 1.0)


# ---------------------------------------------------------------- constraints 6 and 7
def test_constraint_7_needs_energy_to_reach_fly_and_return_to_the_nearest_charge() -> None:
    u = me(Kind.UAV, power=10.0)
    task = pt(0, 3, 4)  # 5 km away, costs 3
    assert task_feasible(u, task, [pt(0, 3, 6, 0)], now=0)  # 5 + 3 + 2 = 10
    assert not task_feasible(u, task, [pt(0, 3, 6.1, 0)], now=0)  # 10.1 > 10
    assert not task_feasible(u, task, [], now=0)  # no known charge point: cannot promise a return


def test_constraint_7_also_needs_the_task_done_before_downtime() -> None:
    u = me(Kind.UAV, power=40.0, down=20.0)
    task = pt(0, 3, 4)  # 5 min of flight + 3 min of task must end by t=20
    assert task_feasible(u, task, [pt(0, 0, 0, 0)], now=12.0)
    assert not task_feasible(u, task, [pt(0, 0, 0, 0)], now=12.01)


def test_constraint_6_needs_energy_to_reach_the_charge_point() -> None:
    u = me(Kind.UAV, power=5.0)
    assert charge_feasible(u, pt(0, 3, 4, 0), now=0)
    assert not charge_feasible(u, pt(0, 3, 4.01, 0), now=0)


# ----------------------------------------------------------------- R_task, R_charge
def test_r_task_matches_eq_6_to_12_by_hand() -> None:
    u = me(Kind.UAV, power=40, full=40, up=0, down=60)
    w = beacon(7, Kind.WORKER, 3, 0, speed=0.5)
    # d = 5, uTime 5, wTime 4/0.5 = 8, taskTime 8 + 3 = 11, left 60-10-11 = 39, powSum 8
    assert r_task(u, pt(0, 3, 4), w, now=10) == pytest.approx(1 - 39 / 60 * 8 / 40)


def test_r_task_without_a_worker_uses_the_uav_own_time() -> None:
    u = me(Kind.UAV, power=40, full=40, up=0, down=60)
    # taskTime 5 + 3 = 8, left 42
    assert r_task(u, pt(0, 3, 4), None, now=10) == pytest.approx(1 - 42 / 60 * 8 / 40)


def test_r_charge_matches_eq_13_to_19_by_hand() -> None:
    u = me(Kind.UAV, power=20, full=40, up=0, down=60)
    v = beacon(9, Kind.VEHICLE, 0, 10, speed=0.5, rate=8)
    # d = 6, uTime 6, vTime 4/0.5 = 8, chargeTime 8 + (40 - 14)/8 = 11.25, left 38.75, gain 20
    assert r_charge(u, pt(0, 0, 6, 0), v, now=10, assumed_rate=10) == pytest.approx(
        38.75 / 60 * 20 / 40)


def test_r_charge_without_a_vehicle_uses_own_time_and_the_assumed_rate() -> None:
    u = me(Kind.UAV, power=20, full=40, up=0, down=60)
    # chargeTime 6 + 26/10 = 8.6, left 41.4
    assert r_charge(u, pt(0, 0, 6, 0), None, now=10, assumed_rate=10) == pytest.approx(
        41.4 / 60 * 20 / 40)


def test_uav_mode_takes_the_larger_benefit_and_ties_go_to_the_task() -> None:
    full = me(Kind.UAV, power=40)
    v = view(full, tasks=[(3, 4)], charges=[(0, 1)])
    assert uav_mode(v, {}, 10).side == ActionKind.TASK  # full battery: R_charge = 0
    low = me(Kind.UAV, power=9.0)
    v = view(low, tasks=[(3, 4)], charges=[(0, 1)])  # 5 + 3 + dist((3,4),(0,1)) = 12.2 > 9
    m = uav_mode(v, {}, 10)
    assert m.r_task is None and m.side == ActionKind.CHARGE


def test_uav_with_nothing_feasible_has_an_empty_action_set_and_stays() -> None:
    u = me(Kind.UAV, power=1.0)
    aset, mode = action_set(view(u, tasks=[(3, 4)], charges=[(5, 5)]), {}, 10, 1)
    assert aset.side == ActionKind.STAY and len(aset) == 0 and mode is not None


def test_action_sets_by_role_and_online_window() -> None:
    w = me(Kind.WORKER, speed=0.5, down=12.0)
    aset, _ = action_set(view(w, tasks=[(4, 0), (5, 0)], charges=[(1, 0)]), {}, 10, 1.0)
    # task 0: 8 min walk + 3 min task = 11 <= 12; task 1: 10 + 3 = 13 > 12
    assert aset.side == ActionKind.TASK and aset.points == (0,)
    v = me(Kind.VEHICLE, speed=0.5)
    aset, _ = action_set(view(v, tasks=[(4, 0)], charges=[(1, 0)]), {}, 10, 1.0)
    assert aset.side == ActionKind.CHARGE and aset.points == (0,)


# -------------------------------------------------------------------------- softmax
def test_softmax_probabilities_follow_eq_21() -> None:
    p = softmax([1.0, 2.0, 4.0], tau=1.0)
    z = math.exp(-1) + math.exp(-2) + math.exp(-4)
    assert p == pytest.approx([math.exp(-1) / z, math.exp(-2) / z, math.exp(-4) / z])
    assert softmax([1.0, 3.0], tau=2.0) == pytest.approx([1 / (1 + math.exp(-1)),
                                                         math.exp(-1) / (1 + math.exp(-1))])


def test_sampling_inverts_the_cdf() -> None:
    p = [0.2, 0.5, 0.3]
    assert [sample_index(p, u) for u in (0.0, 0.19, 0.2, 0.69, 0.7, 0.999)] == [0, 0, 1, 1, 2, 2]


# -------------------------------------------------------------------- rewards, S_i
def test_task_reward_counts_points_chosen_by_a_uav_and_a_worker() -> None:
    others = [(Kind.UAV, 1), (Kind.WORKER, 2), (Kind.UAV, 2), (Kind.UAV, 3)]
    assert task_reward(Kind.WORKER, 1, others) == 2  # points 1 (me + uav) and 2
    assert task_reward(Kind.WORKER, 3, others) == 2  # 2 and 3
    assert task_reward(Kind.WORKER, 4, others) == 1
    assert task_reward(Kind.UAV, 2, others) == 1  # two UAVs on 2 still count once


def test_charge_reward_sums_deficits_of_uavs_at_points_a_vehicle_chose() -> None:
    others = [(Kind.UAV, 0, 10.0), (Kind.UAV, 1, 25.0), (Kind.VEHICLE, 1, 0.0)]
    assert charge_reward(Kind.UAV, 1, 5.0, others) == pytest.approx(30.0)
    assert charge_reward(Kind.UAV, 0, 5.0, others) == pytest.approx(25.0)
    assert charge_reward(Kind.VEHICLE, 0, 0.0, others) == pytest.approx(35.0)


def _started(agent: HoasPaln, v: object, inbox: list[Received]) -> None:
    agent.on_epoch_start(v)  # type: ignore[arg-type]
    agent.on_phase(inbox)


def test_stability_is_1_iff_no_other_action_raises_the_reward() -> None:
    agent = HoasPaln(0, make_params(HoasPaln, {}), seed=1)
    w = me(Kind.WORKER, speed=0.5, id=0)
    _started(agent, view(w, tasks=[(1, 0), (2, 0)]), [Received(1, beacon(1, Kind.UAV, 0, 0))])
    agent.current = 0
    step = agent.on_phase([Received(1, Proposal(int(ActionKind.TASK), 1))])
    assert step.send == Stability(False)  # moving to task 1 matches the UAV
    agent.current = 1
    agent._phase = 1  # replay the same evaluation phase
    step = agent.on_phase([Received(1, Proposal(int(ActionKind.TASK), 1))])
    assert step.send == Stability(True)


def test_agent_commits_only_when_it_and_every_neighbour_are_stable() -> None:
    agent = HoasPaln(0, make_params(HoasPaln, {}), seed=1)
    w = me(Kind.WORKER, speed=0.5, id=0)
    nb = [Received(1, beacon(1, Kind.UAV, 0, 0)), Received(2, beacon(2, Kind.WORKER, 0, 1))]
    _started(agent, view(w, tasks=[(1, 0)]), nb)
    proposals = [Received(1, Proposal(1, 0)), Received(2, Proposal(1, 0))]
    assert agent.on_phase(proposals).send == Stability(True)
    step = agent.on_phase([Received(1, Stability(True)), Received(2, Stability(False))])
    assert step.commit is None
    assert agent.on_phase(proposals).send == Stability(True)
    step = agent.on_phase([Received(1, Stability(True)), Received(2, Stability(True))])
    assert step.commit == Action.task(0)
    # frozen: keeps answering with its action and S = 1
    step = agent.on_phase([Received(1, Proposal(1, 0))])
    assert step.send == Stability(True) and step.commit is None


def test_silent_neighbours_count_as_absent_for_the_commit() -> None:
    agent = HoasPaln(0, make_params(HoasPaln, {}), seed=1)
    _started(agent, view(me(Kind.WORKER, speed=0.5, id=0), tasks=[(1, 0)]),
             [Received(1, beacon(1, Kind.UAV, 0, 0))])
    agent.on_phase([Received(1, Proposal(1, 0))])
    assert agent.on_phase([]).commit == Action.task(0)


def test_max_rounds_fallback_commits_the_action_of_the_best_round() -> None:
    agent = HoasPaln(0, make_params(HoasPaln, {"max_rounds": 3}), seed=5)
    w = me(Kind.WORKER, speed=0.5, id=0)
    _started(agent, view(w, tasks=[(1, 0), (1.2, 0), (1.4, 0)]),
             [Received(1, beacon(1, Kind.UAV, 0, 0))])
    unstable = [Received(1, Stability(False))]
    seen = []
    for rnd in range(3):
        mine = agent.current
        seen.append(mine)
        # the UAV sits on my current point only in round 2: that round's reward is the best
        uav_point = mine if rnd == 1 else 99
        agent.on_phase([Received(1, Proposal(1, uav_point))])
        step = agent.on_phase(unstable)
        assert (step.commit is None) == (rnd < 2)
    assert step.commit == Action.task(seen[1])
    assert agent.rounds == 3


def test_busy_agents_commit_stay_at_once_and_send_only_their_beacon() -> None:
    agent = HoasPaln(0, make_params(HoasPaln, {}), seed=1)
    step = agent.on_epoch_start(view(me(Kind.UAV, busy=True), tasks=[(1, 0)]))
    assert step.commit == Action.stay() and isinstance(step.send, Beacon) and step.send.busy
    assert agent.on_phase([]).send is None


def test_raln_samples_uniformly_and_paln_prefers_near_points() -> None:
    def first_choices(cls: type[HoasPaln]) -> list[int]:
        out = []
        for epoch in range(300):
            a = cls(0, make_params(cls, {}), seed=3)
            a.on_epoch_start(view(me(Kind.WORKER, speed=0.5), tasks=[(1, 0), (6, 0)], epoch=epoch))
            a.on_phase([])
            out.append(a.current)
        return out

    paln, raln = first_choices(HoasPaln), first_choices(HoasRaln)
    assert paln.count(0) / 300 > 0.95  # e^-1 vs e^-6
    assert 0.4 < raln.count(0) / 300 < 0.6


@pytest.mark.parametrize("cls", [HoasPaln, HoasRaln])
def test_an_empty_action_set_proposes_stay_and_commits_stay(cls: type[HoasPaln]) -> None:
    agent = cls(0, make_params(cls, {}), seed=1)
    _started(agent, view(me(Kind.UAV, power=0.5), tasks=[(3, 4)], charges=[(5, 5)]), [])
    assert agent.current == -1
    assert agent.on_phase([]).send == Stability(True)
    assert agent.on_phase([]).commit == Action.stay()


def test_the_game_evaluates_exactly_the_defined_rewards() -> None:
    from swarm.algorithms.common import ActionSet
    from swarm.algorithms.hoas import _Game
    from swarm.rng import generator

    rng = generator(0, "test")
    for trial in range(300):
        side = ActionKind.TASK if trial % 2 else ActionKind.CHARGE
        my_kind = [Kind.UAV, Kind.WORKER if side == ActionKind.TASK else Kind.VEHICLE][trial % 3 % 2]
        n = int(rng.integers(0, 8))
        kinds = [Kind.UAV, Kind.WORKER if side == ActionKind.TASK else Kind.VEHICLE]
        table = {}
        choices = {}
        for j in range(1, n + 1):
            k = kinds[int(rng.integers(0, 2))]
            table[j] = beacon(j, k, 0, 0, power=float(rng.uniform(0, 40)), full=40.0)
            s = side if rng.random() < 0.8 else ActionKind.STAY
            choices[j] = Proposal(int(s), int(rng.integers(-1, 5)))
        m = me(my_kind, power=float(rng.uniform(0, 40)), full=40.0)
        game = _Game(view(m), table, ActionSet(side, (0, 1, 2, 3, 4), (1.0,) * 5))
        for a in range(-1, 5):
            if side == ActionKind.TASK:
                expect = task_reward(my_kind, a, [(Kind(table[j].kind), p.point)
                                                  for j, p in choices.items() if p.side == side])
            else:
                expect = charge_reward(my_kind, a, 40.0 - m.power, [
                    (Kind(table[j].kind), p.point,
                     table[j].full_power - table[j].power if table[j].kind == Kind.UAV else 0.0)
                    for j, p in choices.items() if p.side == side])
            assert game.reward(a, choices) == pytest.approx(expect)


def test_sequential_order_resamples_only_the_lowest_unstable_id_among_neighbours() -> None:
    def after(order: str, agent_id: int, stabilities: list[Received]) -> tuple[int, int]:
        agent = HoasPaln(agent_id, make_params(HoasPaln, {"order": order}), seed=3)
        _started(agent, view(me(Kind.WORKER, speed=0.5, id=agent_id),
                             tasks=[(1, 0), (1.1, 0), (1.2, 0), (1.3, 0)]),
                 [Received(1, beacon(1, Kind.UAV, 0, 0)), Received(9, beacon(9, Kind.UAV, 0, 0))])
        agent.current = 0
        agent.on_phase([Received(1, Proposal(1, 2)), Received(9, Proposal(1, 2))])
        assert agent._stable is False  # no UAV on its point: moving to the UAVs' raises it
        before = agent.rounds
        step = agent.on_phase(stabilities)
        assert step.commit is None and agent.rounds == before + 1
        return before, agent._draws

    # the draws are counted by wrapping _sample (the proposal itself may repeat a point)
    orig = HoasPaln._sample

    def counting(self: HoasPaln) -> int:
        self._draws = getattr(self, "_draws", 0) + 1
        return orig(self)

    HoasPaln._sample = counting  # type: ignore[method-assign]
    try:
        both = [Received(1, Stability(False)), Received(9, Stability(False))]
        # agent 5 with unstable neighbours 1 and 9: 1 is lower, so 5 waits
        assert after("sequential", 5, both) == (1, 1)
        assert after("simultaneous", 5, both) == (1, 2)
        # agent 0 is the lowest unstable id of its neighbourhood: it resamples
        assert after("sequential", 0, both) == (1, 2)
        # unstable neighbours with higher ids only (1 is stable): 5 resamples
        assert after("sequential", 5, [Received(1, Stability(True)),
                                       Received(9, Stability(False))]) == (1, 2)
    finally:
        HoasPaln._sample = orig  # type: ignore[method-assign]


def test_sequential_order_never_moves_two_neighbours_in_one_round() -> None:
    """A whole run on a real scenario: in every round, no two agents that hear each other
    both resample; the run differs from the simultaneous one and is reproducible."""
    from swarm.runtime.memory import MemoryRuntime
    from swarm.runtime.spec import HostSpec
    from swarm.simulation import RunConfig, simulate

    moves: dict[tuple[int, int, int], set[int]] = {}
    tables: dict[tuple[int, int], frozenset[int]] = {}

    class Watched(HoasPaln):
        def _sample(self) -> int:
            assert self._view is not None
            if self.rounds > 1:
                moves.setdefault((self._view.epoch, self.rounds, 0), set()).add(self.agent_id)
                tables[(self._view.epoch, self.agent_id)] = self.expect
            return super()._sample()

    setup = world_of("random_1", 0)
    digests = []
    for order in ("sequential", "sequential", "simultaneous"):
        moves.clear()
        runtime = MemoryRuntime(HostSpec(Watched, make_params(HoasPaln, {"order": order}), 0,
                                         cell_km=8.0), [a.id for a in setup.agents])
        try:
            world, rec = simulate(setup, RunConfig(interval=5.0, limit_time=40.0), runtime)
        finally:
            runtime.close()
        digests.append((world.counters.completions, rec.trajectory[-1]))
        clash = [(k, a, b) for k, ids in moves.items() for a in ids for b in ids
                 if a < b and b in tables[(k[0], a)]]
        assert bool(clash) == (order == "simultaneous")
        assert any(len(ids) > 1 for ids in moves.values())  # non-neighbours move together
    assert digests[0] == digests[1] and digests[0] != digests[2]
