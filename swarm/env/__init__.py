"""The swarm as a PettingZoo ``ParallelEnv``: one step per decision epoch (docs/learning.md).

``from swarm.env import parallel_env`` gives the environment over a named scenario
(``parallel_env("random_1", seed=0)``), PettingZoo's way is ``from swarm.env import
swarm_v0; swarm_v0.parallel_env()``. Nothing is imported until a name is asked for: the
environment resolves scenario names, which the scenario layer above ``swarm`` does, so
the implementation (``scenarios.learning_env``) is reached lazily, as ``import swarm``
reaches its API. Needs the ``[learn]`` extra.
"""

from __future__ import annotations

from typing import Any

__all__ = ["parallel_env", "scenario_source", "swarm_v0"]


def __getattr__(name: str) -> Any:
    """PEP 562: ``parallel_env`` and ``scenario_source`` from the implementation, and the
    versioned module ``swarm_v0``, imported when first asked for."""
    if name in ("parallel_env", "scenario_source"):
        # a documented lazy upward import (tests/test_layout.py allows exactly this one)
        from scenarios import learning_env

        value = getattr(learning_env, name)
    elif name == "swarm_v0":
        import importlib

        value = importlib.import_module("swarm.env.swarm_v0")
    else:
        raise AttributeError(f"module 'swarm.env' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
