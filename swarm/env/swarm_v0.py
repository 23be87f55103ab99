"""Version 0 of the swarm environment, named PettingZoo's way (``pistonball_v6`` ...):
``from swarm.env import swarm_v0; env = swarm_v0.parallel_env("random_1", seed=0)``.

The version changes when observations, actions or rewards change meaning, so that a
policy trained on one version is never run on another unawares.
"""

from __future__ import annotations

from typing import Any


def parallel_env(*args: Any, **kwargs: Any) -> Any:
    """:func:`scenarios.learning_env.parallel_env` (same arguments): the environment."""
    # the documented lazy upward import of swarm.env (tests/test_layout.py)
    from scenarios.learning_env import parallel_env as make

    return make(*args, **kwargs)
