"""Deprecated path of the PettingZoo environment: use ``from swarm.env import parallel_env``.

Kept so that code written against the old path keeps working; importing it warns.
"""

from __future__ import annotations

import warnings

from scenarios.learning_env import parallel_env, scenario_source

__all__ = ["parallel_env", "scenario_source"]

warnings.warn("scenarios.env is deprecated: use `from swarm.env import parallel_env` "
              "(or `from swarm.env import swarm_v0`)", DeprecationWarning, stacklevel=2)
