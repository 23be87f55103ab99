"""The PettingZoo environment: PettingZoo's own conformance tests, the action mask's
constraints, local observations, and the same decisions as the executed algorithms."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test, parallel_seed_test

from scenarios.model import ScenarioError
from scenarios.resolve import resolve_scenario
from swarm.agent.actions import ActionKind
from swarm.agent.views import Kind
from swarm.algorithms.common import ChargeMemory, charge_feasible, task_feasible
from swarm.algorithms.observation import SLOTS, STAY
from swarm.env import parallel_env


def _api_and_seed(scenario: str, **kw: object) -> None:
    with warnings.catch_warnings():
        # agents whose online window lies after LimitTime never appear, so they are never
        # terminated: PettingZoo warns about that, and it is right for this world
        warnings.filterwarnings("ignore", message="No agents present")
        parallel_api_test(parallel_env(scenario, seed=0, **kw), num_cycles=1000)  # type: ignore[arg-type]
        parallel_seed_test(lambda: parallel_env(scenario, seed=0, **kw))  # type: ignore[arg-type]


@pytest.mark.parametrize("knowledge", ["local", "global"])
def test_random_1_passes_pettingzoo_api_and_seed_tests(knowledge: str) -> None:
    _api_and_seed("random_1", knowledge=knowledge)


def test_the_environment_is_where_users_look() -> None:
    """``swarm.env`` and PettingZoo's versioned module give the same environment; the old
    path still works, and says it is deprecated."""
    import importlib
    import sys

    from swarm.env import swarm_v0

    a, b = parallel_env("random_1", seed=3), swarm_v0.parallel_env("random_1", seed=3)
    assert type(a) is type(b) and a.metadata["name"] == "swarm_v0"
    assert a.reset(seed=3)[0].keys() == b.reset(seed=3)[0].keys()
    sys.modules.pop("scenarios.env", None)
    with pytest.warns(DeprecationWarning, match="swarm.env"):
        old = importlib.import_module("scenarios.env")
    assert old.parallel_env is parallel_env


@pytest.mark.slow
def test_a_real_data_scenario_passes_pettingzoo_api_and_seed_tests() -> None:
    try:
        resolve_scenario("ridehail", 0)
    except ScenarioError as err:
        pytest.skip(f"real data not available: {err}")
    _api_and_seed("ridehail", limit_time=60.0)


def _greedy_episode(env_kind: str, seed: int) -> tuple[list[dict], object]:
    env = parallel_env("random_1", seed=seed, knowledge=env_kind)  # type: ignore[arg-type]
    obs, infos = env.reset(seed=seed)
    frames = []
    while env.agents:
        frames.append({a: (obs[a], infos[a]) for a in env.agents})
        # the nearest candidate: slot 0 when there is one
        acts = {a: 0 if obs[a]["action_mask"][0] else STAY for a in env.agents}
        obs, _r, _te, _tr, infos = env.step(acts)
    return frames, env


def test_action_mask_allows_only_points_meeting_constraints_6_and_7() -> None:
    env = parallel_env("random_1", seed=1)
    obs, infos = env.reset(seed=1)
    checked = 0
    memory: dict[int, ChargeMemory] = {}
    while env.agents:
        views = {v.me.id: v for v in env.views_now()}
        for v in views.values():
            memory.setdefault(v.me.id, ChargeMemory())
        for a in env.agents:
            i = env.agent_id(a)
            mask = obs[a]["action_mask"]
            assert mask[STAY] == 1
            if infos[a]["busy"]:
                assert mask.sum() == 1
                continue
            view = env._memory[i].extend(views[i])
            for slot in np.flatnonzero(mask[:STAY]):
                act = env.action_of(a, int(slot))
                if view.me.kind != Kind.UAV:
                    continue
                if act.kind == ActionKind.TASK:
                    task = next(t for t in view.tasks if t.id == act.point)
                    assert task_feasible(view.me, task, view.known_charges, view.t_min)
                else:
                    charge = next(c for c in view.charges if c.id == act.point)
                    assert charge_feasible(view.me, charge, view.t_min)
                checked += 1
        obs, _r, _te, _tr, infos = env.step({a: 0 for a in env.agents})
    assert checked > 50


def test_busy_agents_stay_in_the_episode_with_only_stay_allowed() -> None:
    frames, _env = _greedy_episode("local", 2)
    busy = [(o, i) for f in frames for (o, i) in f.values() if i["busy"]]
    assert busy, "some agent should be busy at some epoch start"
    for o, _i in busy:
        assert o["action_mask"].tolist() == [0] * (SLOTS - 1) + [1]


def test_rewards_are_the_tasks_completed_and_the_state_is_global() -> None:
    env = parallel_env("random_1", seed=0)
    env.reset(seed=0)
    total = 0.0
    while env.agents:
        assert env.state().shape == env.state_space.shape
        _obs, rewards, _te, _tr, _i = env.step({a: 0 for a in env.agents})
        values = set(rewards.values())
        assert len(values) <= 1  # the same team reward for every agent
        total += next(iter(values), 0.0)
    assert total == env.world.counters.tasks_done > 0


def test_local_observation_ignores_what_the_agent_cannot_know() -> None:
    """Moving a task the agent does not sense (outside every radius) changes nothing."""
    from dataclasses import replace

    from swarm.env import scenario_source

    fn, _ = scenario_source("random_1")
    base = fn(0)
    env_a = parallel_env("random_1", seed=0)
    obs_a, _ = env_a.reset(seed=0)
    # the agents of the first epoch and a task farther than 2 radii from all of them
    pos = env_a.world.positions()[env_a.world.online_indices()]
    far = [t for t in base.setup.tasks
           if np.min(np.hypot(pos[:, 0] - t.x, pos[:, 1] - t.y)) > 16.5]
    assert far
    t0 = far[0]
    moved = tuple(replace(t, x=min(t.x + 0.5, base.setup.width)) if t.id == t0.id else t
                  for t in base.setup.tasks)
    from swarm.learn.env import Instance, SwarmParallelEnv

    env_b = SwarmParallelEnv(lambda s: Instance(replace(base.setup, tasks=moved), base.radio,
                                                base.name))
    obs_b, _ = env_b.reset(seed=0)
    assert obs_a.keys() == obs_b.keys()
    for a in obs_a:
        assert np.array_equal(obs_a[a]["observation"], obs_b[a]["observation"])


@pytest.mark.parametrize(("algo", "knowledge", "radio"), [
    ("qmix", "local", None), ("madl", "global", None), ("qmix", "local", "wifi")])
def test_env_decisions_equal_the_executed_algorithm(tmp_path: Path, algo: str,
                                                     knowledge: str, radio: str | None) -> None:
    """Greedy play of one network in the environment and a run of the registered algorithm
    with the same checkpoint complete the same tasks: the observations are the same (under
    a shared medium too: the environment's beacons take the air as the run's do)."""
    pytest.importorskip("torch")
    import torch

    from swarm.algorithms import policy_net
    from swarm.learn.common import act, free_agents
    from swarm.rng import generator
    from tools.runs.single import RunSpec, run_once

    torch.manual_seed(5)
    net = policy_net.PolicyNet()
    path = policy_net.save(net, tmp_path / "net.pt", {"test": True})
    from scenarios.generate import generate
    from swarm.radio import RadioConfig

    scenario: Any = "random_1"
    if radio is not None:  # the scenario's own radio names the profile
        scenario = generate("random_1", 3).model_copy(update={"radio": RadioConfig(profile=radio)})
    env = parallel_env(scenario, seed=3, limit_time=90.0, knowledge=knowledge)  # type: ignore[arg-type]
    obs, infos = env.reset(seed=3)
    rng = generator(0, "test")
    seen = {env.world.now: env.world.snapshot()}
    while env.agents:
        obs, _r, _te, _tr, infos = env.step(act(net, obs, free_agents(env, infos), 0.0, rng))
        seen[env.world.now] = env.world.snapshot()
    res = run_once(RunSpec(scenario=scenario, algorithm=algo, seed=3, limit_time=90.0,
                           algo_params={"weights": str(path)}))
    logged: dict[float, list[tuple]] = {}
    for t, *row, _target in res["_trajectory"]:
        logged.setdefault(t, []).append(tuple(row))
    assert len(seen) > 10
    for t, snap in seen.items():  # every agent's position, energy and status, epoch by epoch
        assert logged[t] == [tuple(r) for r in snap], f"differs at minute {t}"
    assert max(env.world.moved) > 1.0
