"""HoAs-MGM: the rewards and the test S_i of HoAs-PALN, MGM moves, a verified local Nash commit."""

from __future__ import annotations

from typing import Any

import pytest

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Received
from swarm.agent.views import Kind
from swarm.algorithms.common import action_set, beacon_of, neighbour_table
from swarm.algorithms.hoas import Proposal, _Game
from swarm.algorithms.hoas_mgm import HoasMgm, best_response, point_rewards
from swarm.rng import uniform
from tests.guarantee_tools import deciding, drive, me, point, run_checked, view

TASKS = [point(0, 0.0, 0.0), point(1, 2.0, 0.0), point(2, 1.0, 2.0)]
CHARGES = [point(0, 0.0, 1.0, cost=0.0), point(1, 3.0, 1.0, cost=0.0)]


def _game(state: Any, others: list[Any]) -> _Game:
    v = view(state, TASKS, CHARGES)
    table = neighbour_table(state.id, [Received(o.id, beacon_of(o)) for o in others])
    aset, _ = action_set(v, table, 10.0, 1.0)
    return _Game(v, table, aset)


@pytest.mark.parametrize("case", range(40))
def test_point_rewards_equal_the_papers_reward_for_every_action(case: int) -> None:
    # random small neighbourhoods of UAVs (full: task side; low: charge side), workers, vehicles
    kinds = [Kind.UAV, Kind.WORKER, Kind.VEHICLE]
    agents = [me(i, kinds[int(uniform(case, "kind", i) * 3)], uniform(case, "x", i) * 3,
                 uniform(case, "y", i) * 2, power=30.0 if uniform(case, "p", i) < 0.5 else 6.0)
              for i in range(6)]
    game = _game(agents[0], agents[1:])
    choices = {}
    for o in agents[1:]:
        g = _game(o, [a for a in agents if a.id != o.id])
        pts = g.aset.points
        pick = pts[int(uniform(case, "pick", o.id) * len(pts))] if pts else -1
        choices[o.id] = Proposal(int(g.aset.side), pick)
    rewards = point_rewards(game, choices)
    for p in (-1, *game.aset.points):
        assert rewards[p] == pytest.approx(game.reward(p, choices))


def test_best_response_gain_is_zero_exactly_when_the_paper_says_stable() -> None:
    u0, u1 = me(0, Kind.UAV, 0.0, 0.5), me(1, Kind.UAV, 0.5, 0.5)
    w2, w3 = me(2, Kind.WORKER, 0.0, -0.5), me(3, Kind.WORKER, 2.0, -0.5)
    game = _game(u0, [u1, w2, w3])
    both_at_a = {1: Proposal(ActionKind.TASK, 0), 2: Proposal(ActionKind.TASK, 0),
                 3: Proposal(ActionKind.TASK, 1)}
    assert best_response(game, 0, both_at_a) == (1.0, 1)  # redundant at A: B pairs with w3
    assert not game.stable(0, both_at_a)[0]
    assert best_response(game, 1, both_at_a) == (0.0, 1)
    assert game.stable(1, both_at_a)[0]


def _two_uavs_one_task() -> list[Any]:
    u0, u1 = me(0, Kind.UAV, 0.0, 0.5), me(1, Kind.UAV, 0.5, 0.5)
    w2, w3 = me(2, Kind.WORKER, 0.0, -0.5), me(3, Kind.WORKER, 2.0, -0.5)
    return [view(s, TASKS[:2], CHARGES) for s in (u0, u1, w2, w3)]


def _start_at(points: dict[int, int]) -> Any:
    def hook(phase: int, logic: Any, steps: Any) -> Any:
        if phase != 1:
            return steps
        for a, p in points.items():  # overwrite the softmax samples with a chosen start
            logic[a].current = p
            steps[a] = steps[a]._replace(send=logic[a]._mgm_proposal())
        return steps
    return hook


def test_only_the_largest_gain_moves_and_ties_go_to_the_lower_id() -> None:
    # u0 and u1 both sit at task A with worker w2; w3 waits alone at B. Both UAVs gain 1 by
    # moving to B; HoAs-PALN would resample both, MGM moves only u0 (the tie goes to the lower id)
    commits, logic, _ = drive("hoas-mgm", _two_uavs_one_task(), hook=_start_at({0: 0, 1: 0, 2: 0, 3: 1}))
    assert commits == {0: Action.task(1), 1: Action.task(0), 2: Action.task(0), 3: Action.task(1)}
    assert [logic[a].moves for a in range(4)] == [1, 0, 0, 0]
    assert all(logic[a].is_local_nash() for a in range(4))


def test_a_stable_start_commits_without_a_move_after_the_settling_rounds() -> None:
    commits, logic, phases = drive("hoas-mgm", _two_uavs_one_task(),
                                   hook=_start_at({0: 1, 1: 0, 2: 0, 3: 1}))
    assert commits[0] == Action.task(1) and sum(lg.moves for lg in logic.values()) == 0
    # one hop: ecc 1, D <= 2, commit once no gain is known for D + 2 phases
    assert phases <= 8 and not any(lg.hit_bound for lg in logic.values())


def test_an_agent_at_max_rounds_commits_its_current_action_and_says_so(caplog: Any) -> None:
    commits, logic, _ = drive("hoas-mgm", _two_uavs_one_task(), params={"max_rounds": 1},
                              hook=_start_at({0: 0, 1: 0, 2: 0, 3: 1}))
    assert all(lg.hit_bound for lg in logic.values())
    assert commits[0] == Action.task(1)  # the one move of round 1 was made, then the bound
    assert "hit max_rounds" in caplog.text


def test_a_busy_agent_commits_stay_and_is_left_out() -> None:
    views = _two_uavs_one_task()
    views[1] = view(me(1, Kind.UAV, 0.5, 0.5, busy=True), TASKS[:2], CHARGES)
    commits, logic, _ = drive("hoas-mgm", views)
    assert commits[1] == Action.stay()
    assert all(1 not in lg.table for a, lg in logic.items() if a != 1)


def test_every_epoch_ends_in_a_verified_local_nash_state() -> None:
    rounds: list[int] = []
    failures: list[tuple[int, int]] = []

    def check(epoch: int, out: Any, logic: Any) -> None:
        commits = deciding(out, logic)
        for a, c in commits.items():
            lg = logic[a]
            assert not lg.hit_bound, f"epoch {epoch}: agent {a} hit max_rounds"
            assert c.action.kind == ActionKind.STAY or c.action.point in lg.game.aset.points
            # recompute S_i from the neighbours' *committed* actions, not from what a knows
            final = {j: Proposal(int(out.commits[j].action.kind), out.commits[j].action.point)
                     for j in lg.table}
            assert final == lg.final_neighbour_actions
            if not lg.is_local_nash(final):
                failures.append((epoch, a))
        rounds.append(max((c.rounds for c in commits.values()), default=0))

    epochs = run_checked("hoas-mgm", check, seed=0, limit_time=60.0)
    assert len(epochs) == 12 and sum(e["agents"] for e in epochs) > 100
    assert failures == []
    print("hoas-mgm rounds per epoch:", rounds)
    assert max(rounds) < HoasMgm.params_type().max_rounds  # type: ignore[attr-defined]


def test_the_sum_of_local_rewards_is_not_a_potential_so_max_rounds_stays_the_bound() -> None:
    # UAVs 0 and 1 are both at task A with worker 2; worker 3 waits at B. Five workers 4-8 at A
    # hear UAV 0 but not UAV 1. UAV 0 has the largest gain (ties: lower id) and moves to B:
    # its own reward rises, but the five lose A from their view, so the sum of the local
    # rewards falls from 9 to 8 (docs/guarantees.md): MGM's termination argument does not carry
    # over to the paper's neighbourhood rewards, and termination rests on max_rounds.
    tasks, charges = [point(0, 0.0, 0.5), point(1, -3.0, 0.5)], [point(0, 0.0, -1.0, cost=0.0)]
    states = [me(0, Kind.UAV, 0.0, 0.0), me(1, Kind.UAV, -7.0, 0.0), me(2, Kind.WORKER, 0.0, 1.0),
              me(3, Kind.WORKER, -3.0, 0.0),
              *(me(4 + k, Kind.WORKER, 7.0, y) for k, y in enumerate((-2.0, -1.0, 0.0, 1.0, 2.0)))]

    def game(s: Any) -> _Game:
        near = [o for o in states if o.id != s.id and abs(complex(o.x - s.x, o.y - s.y)) <= 8.0]
        v = view(s, tasks, charges)
        table = neighbour_table(s.id, [Received(o.id, beacon_of(o)) for o in near])
        return _Game(v, table, action_set(v, table, 10.0, 1.0)[0])

    games = {s.id: game(s) for s in states}

    def local(act: dict[int, int]) -> dict[int, float]:
        return {a: g.reward(act[a], {j: Proposal(ActionKind.TASK, act[j]) for j in g.table})
                for a, g in games.items()}

    before = {0: 0, 1: 0, 2: 0, 3: 1, 4: 0, 5: 0, 6: 0, 7: 0, 8: 0}
    gains = {a: best_response(g, before[a], {j: Proposal(ActionKind.TASK, before[j])
                                              for j in g.table})[0] for a, g in games.items()}
    assert gains[0] == gains[1] == 1.0 and 1 in games[0].table  # UAV 0 is the MGM mover
    after = {**before, 0: 1}
    assert local(after)[0] > local(before)[0]
    assert sum(local(before).values()) == 9.0 and sum(local(after).values()) == 8.0
