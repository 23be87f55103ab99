"""CBBA, GRAPE and HoAs-MGM on small random and degenerate neighbourhoods: they all commit,
within their bound, an action of their own action set, deterministically; and a whole run
of each is clean."""

from __future__ import annotations

import math

import pytest

from swarm.agent.actions import ActionKind
from swarm.agent.views import EpochView, Kind
from swarm.rng import uniform
from tests.guarantee_tools import drive, me, point, view
from tools.runs.single import RunSpec, run_once

ALGOS = ("cbba", "grape", "hoas-mgm")


def _random_views(case: int, n: int = 9) -> list[EpochView]:
    tasks = [point(k, uniform(case, "tx", k) * 12, uniform(case, "ty", k) * 12) for k in range(6)]
    charges = [point(k, uniform(case, "cx", k) * 12, uniform(case, "cy", k) * 12, cost=0.0)
               for k in range(2)]
    kinds = (Kind.UAV, Kind.WORKER, Kind.VEHICLE)
    out = []
    for i in range(n):
        s = me(i, kinds[int(uniform(case, "k", i) * 3)], uniform(case, "x", i) * 12,
               uniform(case, "y", i) * 12, power=5.0 + 25.0 * uniform(case, "p", i),
               busy=uniform(case, "busy", i) < 0.1)
        out.append(view(s, tasks, charges))
    return out


def _points_of(v: EpochView, kind: ActionKind) -> set[int]:
    return {p.id for p in (v.tasks if kind == ActionKind.TASK else v.charges)}


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("case", range(6))
def test_random_neighbourhoods_commit_own_actions_deterministically(algo: str, case: int) -> None:
    views = _random_views(case)
    commits, logic, phases = drive(algo, views)
    again, _, _ = drive(algo, views)
    assert len(commits) == len(views) and commits == again
    assert phases < 300
    for v in views:
        a = commits[v.me.id]
        if v.me.busy:
            assert a.kind == ActionKind.STAY
            continue
        lg = logic[v.me.id]
        aset = lg.game.aset if algo == "hoas-mgm" else lg.aset
        assert a.kind == ActionKind.STAY or (a.kind == aset.side and a.point in aset.points)
        if a.kind != ActionKind.STAY:
            assert a.point in _points_of(v, a.kind)  # sensed by the agent itself
        assert not lg.hit_bound


@pytest.mark.parametrize("algo", ALGOS)
def test_an_agent_alone_with_nothing_in_range_stays(algo: str) -> None:
    commits, _, phases = drive(algo, [view(me(0, Kind.WORKER, 0.0, 0.0), [], [])])
    assert commits[0].kind == ActionKind.STAY and phases <= 5


@pytest.mark.parametrize("algo", ALGOS)
def test_two_far_apart_groups_settle_independently(algo: str) -> None:
    # two components 100 km apart: each agent's flooded ids stay within its own component
    tasks = [point(0, 0.0, 0.0), point(1, 100.0, 0.0)]
    charges = [point(0, 0.0, 1.0, cost=0.0), point(1, 100.0, 1.0, cost=0.0)]
    views = [view(s, tasks, charges) for s in (me(0, Kind.UAV, 0.0, 0.5), me(1, Kind.WORKER, 0.5, 0.0),
                                               me(2, Kind.UAV, 100.0, 0.5),
                                               me(3, Kind.WORKER, 100.5, 0.0))]
    commits, logic, _ = drive(algo, views)
    assert [commits[a].point for a in range(4)] == [0, 0, 1, 1]
    assert logic[0].flood.known == {0, 1} and logic[3].flood.known == {2, 3}
    assert math.isfinite(logic[0].flood.diameter_bound)


@pytest.mark.parametrize("algo", ALGOS)
def test_one_way_links_from_unequal_radii_still_terminate(algo: str) -> None:
    # agents 1 and 3 (radius 3 km) hear 0 and 2 (radius 8 km), which do not hear them: the
    # guarantees are not proved then (docs/guarantees.md), but every agent must still commit
    tasks, charges = [point(0, 0.0, 0.0), point(1, 4.0, 0.0)], [point(0, 0.0, 1.0, cost=0.0)]
    states = [me(0, Kind.UAV, 0.0, 0.5), me(1, Kind.WORKER, 5.0, 0.0, radius=3.0),
              me(2, Kind.WORKER, 0.0, -0.5), me(3, Kind.UAV, 5.0, 1.0, radius=3.0)]
    commits, logic, phases = drive(algo, [view(s, tasks, charges) for s in states])
    assert len(commits) == 4 and phases < 50
    assert 1 not in logic[0].table and 0 in logic[1].table
    assert not any(lg.hit_bound for lg in logic.values())


@pytest.mark.parametrize("algo", ALGOS)
def test_a_full_run_is_clean(algo: str) -> None:
    # determinism under a seed: the conformance kit's check, for every registered algorithm
    a = run_once(RunSpec(scenario="random_10", algorithm=algo, limit_time=30, seed=0))
    assert a["agent_errors"] == 0 and a["phase_timeouts"] == 0 and 0.0 <= a["completion_rate"] <= 1.0
