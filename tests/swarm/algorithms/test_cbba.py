"""CBBA/CBAA: per-role auctions with max-consensus, conflict-free once converged."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Received
from swarm.agent.views import Kind
from swarm.algorithms.cbba import Bids, CbbaParams, scores
from swarm.algorithms.common import beacon_of, neighbour_table
from tests.guarantee_tools import deciding, drive, me, point, run_checked, view

TASKS = [point(0, 0.0, 0.0), point(1, 2.0, 0.0)]
CHARGES = [point(0, 0.0, 1.0, cost=0.0)]


def test_a_bid_rewards_a_point_a_partner_can_reach_soon() -> None:
    u = me(0, Kind.UAV, 1.0, 0.5)
    near_a = me(1, Kind.WORKER, 0.2, 0.0)  # 0.2 km from A, 1.8 km from B
    table = neighbour_table(0, [Received(1, beacon_of(near_a))])
    p = CbbaParams()
    s = scores(view(u, TASKS, CHARGES), table, ActionKind.TASK, (0, 1), p)
    assert s[0] > s[1] > 0
    alone = scores(view(u, TASKS, CHARGES), {}, ActionKind.TASK, (0, 1), p)
    assert alone[0] == alone[1] and alone[0] < s[1]  # no partner: a small share of the value


def test_the_higher_bid_wins_the_point_and_the_outbid_agent_bids_elsewhere() -> None:
    # both UAVs prefer task A (worker w2 is there); u0 is nearer, so u1 is outbid and takes B
    views = [view(s, TASKS, CHARGES) for s in (me(0, Kind.UAV, 0.0, 0.3), me(1, Kind.UAV, 0.0, 0.6),
                                                 me(2, Kind.WORKER, 0.0, -0.2))]
    commits, logic, _ = drive("cbba", views)
    assert commits == {0: Action.task(0), 1: Action.task(1), 2: Action.task(0)}
    assert all(lg.converged and not lg.hit_bound for lg in logic.values())
    # every agent ends with the same winners table
    tables = [{k: (e.winner, e.bid) for k, e in lg.bids.items()} for lg in logic.values()]
    assert tables[0] == tables[1] == tables[2]


def test_max_consensus_keeps_the_higher_bid_and_drops_a_lost_assignment() -> None:
    views = [view(me(0, Kind.UAV, 0.0, 0.3), TASKS[:1], CHARGES)]
    cls_logic = drive("cbba", views, max_phases=1)[1][0]
    assert cls_logic.assigned == 0
    mine = cls_logic.bids[(cls_logic.role, 0)]
    cls_logic.table = {7: beacon_of(me(7, Kind.UAV, 5.0, 5.0))}
    higher = Bids((cls_logic.role,), (0,), (mine.bid + 1.0,), (7,), (1,), 1, (7,))
    step = cls_logic.on_phase([Received(7, higher)])
    assert cls_logic.assigned is None and cls_logic.bids[(cls_logic.role, 0)].winner == 7
    assert step.send.winners == (7,)  # the winning entry is forwarded


def test_winners_are_conflict_free_in_every_epoch_within_the_round_bound() -> None:
    rounds: list[int] = []
    conflicts: list[Any] = []
    slack: list[int] = []

    def check(epoch: int, out: Any, logic: Any) -> None:
        commits = deciding(out, logic)
        holders: dict[tuple[frozenset[int], int, int], list[int]] = defaultdict(list)
        for a, c in commits.items():
            lg = logic[a]
            assert lg.converged and not lg.hit_bound, f"epoch {epoch}: agent {a} did not converge"
            # CBAA converges within N * D iterations counted from phase 1; the commit then
            # waits 2 D + 2 phases
            n, d = len(lg.flood.known), lg.flood.diameter_bound
            assert c.rounds <= min(lg.p.max_rounds, n * d + 2 * d + 3)
            slack.append(n * d + 2 * d + 3 - c.rounds)
            assert c.action.kind == ActionKind.STAY or c.action.point in lg.aset.points
            if c.action.point >= 0:
                holders[(frozenset(lg.flood.known), lg.role, c.action.point)].append(a)
        conflicts.extend((epoch, k[1:], v) for k, v in holders.items() if len(v) > 1)
        rounds.append(max((c.rounds for c in commits.values()), default=0))

    epochs = run_checked("cbba", check, seed=1, limit_time=60.0)
    assert sum(e["agents"] for e in epochs) > 100
    assert conflicts == []
    print("cbba rounds per epoch:", rounds, "least slack to 1 + N*D + 2D + 2:", min(slack))


def test_an_agent_at_max_rounds_commits_what_it_holds_and_says_so(caplog: Any) -> None:
    views = [view(s, TASKS, CHARGES) for s in (me(0, Kind.UAV, 0.0, 0.3), me(1, Kind.UAV, 0.0, 0.6),
                                                 me(2, Kind.WORKER, 0.0, -0.2))]
    commits, logic, phases = drive("cbba", views, params={"max_rounds": 2})
    assert phases == 2 and all(lg.hit_bound and not lg.converged for lg in logic.values())
    assert all(a.kind == ActionKind.STAY or a.point in logic[i].aset.points
               for i, a in commits.items())
    assert "hit max_rounds" in caplog.text
