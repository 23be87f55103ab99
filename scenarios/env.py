"""``parallel_env``: the PettingZoo environment (:mod:`swarm.learn.env`) over a named
scenario: a generator (``random_1`` ... ``random_27``, one instance per seed), a real-data
builder (``bicycle``, ``taxi``, ``ridehail``, ``napa``), a scenario file or a
:class:`~scenarios.model.Scenario` (the same instance for every seed).

It lives here, not in ``swarm``, because the swarm layer does not know scenario
documents (layers import one way: tools -> scenarios -> swarm). Needs the ``[learn]``
extra.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from scenarios.builders import BUILDER_NAMES, build
from scenarios.convert import world_setup
from scenarios.generate import GENERATOR_NAMES, generate
from scenarios.model import Scenario, ScenarioError, load_scenario
from swarm.learn.env import Instance, InstanceFn, SwarmParallelEnv


@lru_cache(maxsize=16)
def _built(name: str, seed: int) -> Scenario:
    return build(name, seed).scenario


def scenario_source(scenario: str | Scenario, radius: float | None = None
                    ) -> tuple[InstanceFn, str]:
    """A seed -> :class:`Instance` function for ``scenario``, and the scenario's label."""
    if isinstance(scenario, Scenario):
        fixed = scenario

        def pick(seed: int) -> Scenario:
            return fixed
        label = scenario.name
    else:
        key = scenario.lower()
        if key in GENERATOR_NAMES:
            def pick(seed: int) -> Scenario:
                return generate(key, seed)
        elif key in BUILDER_NAMES:
            def pick(seed: int) -> Scenario:
                return _built(key, seed)
        else:
            path = Path(scenario)
            if not path.is_file():
                raise ScenarioError(
                    f"{scenario}: no such scenario file, and not a generator name "
                    f"({GENERATOR_NAMES[0]} ... {GENERATOR_NAMES[-1]}) or builder "
                    f"({', '.join(BUILDER_NAMES)})")
            loaded = load_scenario(path)

            def pick(seed: int) -> Scenario:
                return loaded
        label = key

    def instance(seed: int) -> Instance:
        s = pick(seed)
        if radius is not None:
            s = s.with_radius(radius)
        return Instance(world_setup(s), s.radio, s.name)

    return instance, label


def parallel_env(scenario: str | Scenario = "random_1", seed: int = 0, *, interval: float = 5.0,
                 limit_time: float = 180.0, knowledge: Literal["local", "global"] = "local",
                 radius: float | None = None, render_mode: str | None = None) -> SwarmParallelEnv:
    """The decision epochs of ``scenario`` as a PettingZoo ``ParallelEnv``.

    ``seed`` picks the first episode's instance and radio seed; ``reset(seed=s)`` picks
    another. ``knowledge="global"`` is MADL's view (every point, every beacon).
    """
    fn, _label = scenario_source(scenario, radius)
    return SwarmParallelEnv(fn, seed=seed, interval=interval, limit_time=limit_time,
                            knowledge=knowledge, render_mode=render_mode)
