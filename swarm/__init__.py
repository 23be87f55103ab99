"""swarm: a peer-to-peer swarm emulator for disaster-response crowdsensing.

The Python API (``swarm.run``, ``swarm.compare``, ``swarm.load_scenario``,
``swarm.generate``, ``swarm.build``, ``swarm.import_points``, ``swarm.view``, ...;
docs/api.md) is loaded on first use: ``import swarm`` itself imports nothing, so
agent hosts that only need ``swarm.agent`` stay fast, and the API (which lives in
``tools.runs.api``, above the scenario layer) is imported only when a name is asked for.
"""

from __future__ import annotations

from typing import Any

_API = ("Comparison", "Result", "Scenario", "algorithms", "build", "compare", "generate",
        "import_points", "load_scenario", "run", "scenario", "view")

__all__ = [*_API, "__version__"]


def __getattr__(name: str) -> Any:
    """PEP 562: the API's names, imported from ``tools.runs.api`` when first asked for."""
    if name in _API:
        # the one documented upward import (tests/test_layout.py allows exactly this)
        from tools.runs import api

        value = getattr(api, name)
        globals()[name] = value
        return value
    if name == "__version__":
        from importlib import metadata

        try:
            return metadata.version("swarm-emulator")
        except metadata.PackageNotFoundError:
            return "unknown"
    raise AttributeError(f"module 'swarm' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
