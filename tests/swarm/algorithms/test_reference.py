"""global-nash and hoas-5d: the games they play, on hand-built views, and full runs."""

from __future__ import annotations

import pytest

from swarm.agent.actions import ActionKind
from swarm.agent.algorithm import Knowledge
from swarm.agent.messages import Beacon
from swarm.agent.views import Kind
from swarm.algorithms.hoas import HoasParams, Proposal
from swarm.algorithms.reference import (
    GlobalNash,
    Hoas5d,
    Hoas5dParams,
    JointAction,
    JointGame,
    joint_actions,
    local_view,
)
from swarm.testing.fakes import charge, drive, me, task, view
from tools.runs.single import RunSpec, run_once

TASK, CHARGE = int(ActionKind.TASK), int(ActionKind.CHARGE)


def _b(i: int, kind: Kind, power: float = 30.0) -> Beacon:
    return Beacon(i, int(kind), 0.0, 0.0, power, 30.0 if kind == Kind.UAV else 0.0, 1.0, 10.0,
                  False, 0.0, 60.0)


def test_global_nash_hears_everyone_but_keeps_its_action_set_local() -> None:
    assert GlobalNash.knowledge == Knowledge.GLOBAL
    tasks = [task(0, 1.0, 0.0), task(1, 20.0, 0.0)]
    cs = [charge(0, 0.0, 2.0), charge(1, 25.0, 0.0)]
    full = view(me(1, Kind.UAV, 0.0, 0.0), tasks, cs, sense_all=True)
    assert [t.id for t in local_view(full).tasks] == [0]
    assert [c.id for c in local_view(full).charges] == [0]
    worker = view(me(2, Kind.WORKER, 20.0, 1.0), tasks, cs, sense_all=True)
    commits, _, _ = drive(GlobalNash, GlobalNash.params_type(), [full, worker])
    assert commits[1].point == 0  # task 1 is out of the UAV's radius however global its view
    assert commits[2].point == 1


def test_5d_stability_check_covers_the_task_and_the_charge_side() -> None:
    uav = me(0, Kind.UAV, 0.0, 0.0, power=15.0)  # half empty: dPow / Fullpower = 0.5
    table = {1: _b(1, Kind.WORKER), 2: _b(2, Kind.VEHICLE)}
    choices = {1: Proposal(TASK, 7), 2: Proposal(CHARGE, 3)}  # a worker at task 7, a vehicle at charge 3
    acts = [JointAction(ActionKind.TASK, 7, 1.0), JointAction(ActionKind.CHARGE, 3, 1.0)]
    g = JointGame(uav, table, acts, charge_weight=1.0)
    assert g.reward(0, choices) == pytest.approx(1.0) and g.reward(1, choices) == pytest.approx(0.5)
    assert g.stable(0, choices) == (True, pytest.approx(1.0))
    assert g.stable(1, choices)[0] is False  # the task side beats the charge it chose
    heavy = JointGame(uav, table, acts, charge_weight=3.0)  # now the charge is worth 1.5 tasks
    assert heavy.stable(1, choices)[0] is True
    assert heavy.stable(0, choices)[0] is False  # the charge side beats the task it chose


def test_5d_uav_action_set_holds_task_and_charge_points_without_a_mode() -> None:
    tasks, cs = [task(0, 1.0, 0.0)], [charge(0, 0.0, 2.0)]
    v = view(me(1, Kind.UAV, 0.0, 0.0), tasks, cs)
    sides = {a.side for a in joint_actions(v, {}, Hoas5dParams())}
    assert sides == {ActionKind.TASK, ActionKind.CHARGE}
    worker = view(me(2, Kind.WORKER, 1.0, 1.0), tasks, cs)
    commits, _, _ = drive(Hoas5d, Hoas5dParams(), [v, worker])
    assert commits[2].point == 0
    assert commits[1].kind in (ActionKind.TASK, ActionKind.CHARGE)


@pytest.mark.parametrize("algo", ["global-nash", "hoas-5d"])
def test_full_run_is_clean_and_bounded(algo: str) -> None:
    spec = RunSpec(scenario="random_10", algorithm=algo, limit_time=30, seed=0)
    a = run_once(spec)  # determinism under a seed: the conformance kit checks it
    assert a["agent_errors"] == 0 and a["invalid_commits"] == 0 and a["phase_timeouts"] == 0
    assert max(e["phases"] for e in a["epochs"]) <= 2 * HoasParams().max_rounds + 1
