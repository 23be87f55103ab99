"""``parallel_env``: the PettingZoo environment (:mod:`swarm.learn.env`) over a named
scenario (:mod:`scenarios.resolve`: a generator, one instance per seed; a real-data
builder; a scenario file or a :class:`~scenarios.model.Scenario`, the same instance for
every seed).

Users reach it as ``from swarm.env import parallel_env`` (or PettingZoo's way,
``from swarm.env import swarm_v0; swarm_v0.parallel_env()``), which imports this module
on first use. It is written here, not in ``swarm``, because the swarm layer does not
know scenario documents (layers import one way: tools -> scenarios -> swarm). Needs the
``[learn]`` extra.
"""

from __future__ import annotations

from typing import Literal

from scenarios.convert import world_setup
from scenarios.resolve import ScenarioSpec, scenario_label, scenario_picker
from swarm.learn.env import Instance, InstanceFn, SwarmParallelEnv


def scenario_source(scenario: ScenarioSpec, radius: float | None = None
                    ) -> tuple[InstanceFn, str]:
    """A seed -> :class:`Instance` function for ``scenario``, and the scenario's label."""
    pick = scenario_picker(scenario, radius)

    def instance(seed: int) -> Instance:
        s = pick(seed)
        return Instance(world_setup(s), s.radio, s.name)

    return instance, scenario_label(scenario)


def parallel_env(scenario: ScenarioSpec = "random_1", seed: int = 0, *, interval: float = 5.0,
                 limit_time: float = 180.0, knowledge: Literal["local", "global"] = "local",
                 radius: float | None = None, render_mode: str | None = None) -> SwarmParallelEnv:
    """The decision epochs of ``scenario`` as a PettingZoo ``ParallelEnv``.

    ``seed`` picks the first episode's instance and radio seed; ``reset(seed=s)`` picks
    another. ``knowledge="global"`` is MADL's view (every point, every beacon).
    """
    fn, _label = scenario_source(scenario, radius)
    return SwarmParallelEnv(fn, seed=seed, interval=interval, limit_time=limit_time,
                            knowledge=knowledge, render_mode=render_mode)
