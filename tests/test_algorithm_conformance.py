"""Conformance of every registered algorithm (a PettingZoo-style kit).

Each algorithm must: terminate every epoch within the phase cap; commit only points
from its own view and of its role's kind; be deterministic under a seed; send a
message every phase to the neighbours that wait for it; and, unless it declares
global knowledge, decide from local information only: a far-away second cluster
must not change a single decision of the first.
"""

from __future__ import annotations

import ast
import inspect
from collections.abc import Sequence
from typing import Any

import pytest

from scenarios.convert import world_setup
from scenarios.generate import generate
from scenarios.model import ChargePoint, Scenario, TaskPoint, Uav, Vehicle, Worker
from swarm.agent.actions import ActionKind
from swarm.agent.algorithm import Algorithm, Knowledge
from swarm.agent.registry import make_params
from swarm.agent.views import EpochView, Kind
from swarm.algorithms import get_algorithm, registered
from swarm.radio import RadioConfig
from swarm.runtime.base import EpochOutcome, OnAir
from swarm.runtime.memory import MemoryRuntime
from swarm.simulation import RunConfig, simulate

ALGORITHMS = sorted(registered())


class RecordingRuntime(MemoryRuntime):
    """The memory runtime, recording views, commits and the send/expect contract."""

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.views: dict[tuple[int, int], EpochView] = {}
        self.outcomes: dict[int, EpochOutcome] = {}
        self.silent: list[tuple[int, int, int, int]] = []  # (epoch, phase, waiter, silent sender)
        host = self.host
        inner = host.step

        def step(messages: Sequence[tuple[int, object]]) -> Any:
            senders = {s for s, _ in messages}
            for a in host.active:
                for s in host.expect.get(a) or ():
                    if s not in senders:
                        self.silent.append((host.epoch, host.phase, a, s))
            return inner(messages)

        host.step = step  # type: ignore[method-assign]

    def run_epoch(self, epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome:
        for v in views:
            self.views[(epoch, v.me.id)] = v
        out = super().run_epoch(epoch, views, on_air)
        self.outcomes[epoch] = out
        return out


def run(name: str, scenario: Scenario, seed: int = 0, limit: float = 40.0,
        ) -> tuple[RecordingRuntime, Any, Any]:
    algo = get_algorithm(name)
    rt = RecordingRuntime(algo, make_params(algo, {}), seed, [a.id for a in scenario.agents],
                          RadioConfig(), cell_km=8.0, max_phases=2000)
    world, rec = simulate(world_setup(scenario), RunConfig(interval=5, limit_time=limit), rt)
    return rt, world, rec


@pytest.fixture(scope="module")
def small() -> Scenario:
    return generate("random_10", 2)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_terminates_every_epoch_without_errors(name: str, small: Scenario) -> None:
    rt, _world, rec = run(name, small)
    assert rec.timeouts == 0 and rec.agent_errors == 0
    for o in rt.outcomes.values():
        assert o.phases < 2000
    assert sum(len(o.commits) for o in rt.outcomes.values()) == sum(e["agents"] for e in rec.epochs) > 0


@pytest.mark.parametrize("name", ALGORITHMS)
def test_commits_stay_in_the_agents_action_set(name: str, small: Scenario) -> None:
    rt, world, _ = run(name, small)
    local = get_algorithm(name).knowledge == Knowledge.LOCAL
    assert world.counters.invalid_commits == 0
    committed = 0
    for epoch, o in rt.outcomes.items():
        for aid, c in o.commits.items():
            v = rt.views[(epoch, aid)]
            act = c.action
            if v.me.busy:
                assert act.kind == ActionKind.STAY
                continue
            if act.kind == ActionKind.TASK:
                assert v.me.kind != Kind.VEHICLE
                if local:
                    assert act.point in {t.id for t in v.tasks}, f"agent {aid} epoch {epoch}"
                committed += 1
            elif act.kind == ActionKind.CHARGE:
                assert v.me.kind != Kind.WORKER
                if local:
                    assert act.point in {ch.id for ch in v.charges}
                committed += 1
    assert committed > 0


@pytest.mark.parametrize("name", ALGORITHMS)
def test_deterministic_under_a_seed(name: str, small: Scenario) -> None:
    _, w1, r1 = run(name, small, seed=4)
    _, w2, r2 = run(name, small, seed=4)
    assert [c for c in r1.commits] == [c for c in r2.commits]
    assert w1.counters.tasks_done == w2.counters.tasks_done


@pytest.mark.parametrize("name", ALGORITHMS)
def test_every_awaited_neighbour_sends_each_phase(name: str, small: Scenario) -> None:
    rt, _, _ = run(name, small)
    assert rt.silent == []


def _cluster(cx: float, cy: float, first_id: int, n_tasks_from: int) -> dict[str, list[Any]]:
    offs = [(0, 0), (1.5, 0.5), (-1, 1), (0.5, -1.5), (2, 2), (-2, -1)]
    uavs = [Uav(id=first_id + k, x=cx + dx, y=cy + dy, speed=1, radius=8, uptime=0,
                downtime=60, full_power=40, power=40 - 7 * k) for k, (dx, dy) in enumerate(offs[:3])]
    workers = [Worker(id=first_id + 3 + k, x=cx + dy, y=cy + dx, speed=0.3, radius=8, uptime=0,
                      downtime=60) for k, (dx, dy) in enumerate(offs[:4])]
    vehicles = [Vehicle(id=first_id + 7 + k, x=cx - dx, y=cy - dy, speed=0.5, radius=8, uptime=0,
                        downtime=60, charge_rate=10) for k, (dx, dy) in enumerate(offs[:2])]
    tasks = [TaskPoint(id=n_tasks_from + k, x=cx + 0.7 * dx + 0.3, y=cy + 0.7 * dy - 0.2, cost=3)
             for k, (dx, dy) in enumerate(offs)]
    charges = [ChargePoint(id=n_tasks_from + k, x=cx + dx * 1.3, y=cy - dy)
               for k, (dx, dy) in enumerate(offs[:2])]
    return {"uavs": uavs, "workers": workers, "vehicles": vehicles, "tasks": tasks,
            "charges": charges}


def _scenario(*clusters: dict[str, list[Any]]) -> Scenario:
    merged: dict[str, list[Any]] = {k: [] for k in ("uavs", "workers", "vehicles", "tasks",
                                                     "charges")}
    for c in clusters:
        for k in merged:
            merged[k] += c[k]
    return Scenario(name="clusters", width=100, height=100, **merged)


@pytest.mark.parametrize("name", [n for n in ALGORITHMS
                                  if get_algorithm(n).knowledge == Knowledge.LOCAL])
def test_decisions_use_local_information_only(name: str) -> None:
    a = _cluster(10, 10, 0, 0)
    b = _cluster(80, 80, 100, 100)  # 99 km away: nobody in A can sense or hear B
    _, _, alone = run(name, _scenario(a), limit=30)
    _, _, both = run(name, _scenario(a, b), limit=30)
    a_ids = {x.id for k in ("uavs", "workers", "vehicles") for x in a[k]}
    assert [c for c in both.commits if c[1] in a_ids] == alone.commits
    assert any(c[2].kind != ActionKind.STAY for c in alone.commits)


FORBIDDEN = ("transport", "zenoh", "swarm.runtime", "swarm.radio", "swarm.world", "swarm.simulation", "tools",
             "scenarios")


@pytest.mark.parametrize("name", ALGORITHMS)
def test_algorithm_modules_import_no_runtime_transport_or_world_internals(name: str) -> None:
    cls: type[Algorithm] = get_algorithm(name)
    for klass in cls.__mro__:
        if not (isinstance(klass, type) and issubclass(klass, Algorithm)) or klass is Algorithm:
            continue
        tree = ast.parse(inspect.getsource(inspect.getmodule(klass)))  # type: ignore[arg-type]
        for node in ast.walk(tree):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for m in mods:
                assert not m.startswith(FORBIDDEN), f"{klass.__name__} imports {m}"
