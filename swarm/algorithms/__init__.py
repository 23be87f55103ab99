"""The built-in algorithms and the catalogue of every registered one.

Importing this package registers the built-in algorithms (each module registers its
classes with :func:`swarm.agent.registry.register`); :func:`registered` and
:func:`get_algorithm` answer with them loaded.
"""

from __future__ import annotations

from swarm.agent.algorithm import Algorithm
from swarm.agent.registry import AlgorithmError, registered_so_far
from swarm.algorithms import (
    cbba,  # noqa: F401
    grape,  # noqa: F401
    greedy,  # noqa: F401
    greedy_paper,  # noqa: F401
    hoas,  # noqa: F401
    hoas_mgm,  # noqa: F401
    kwta,  # noqa: F401
    kwta_paper,  # noqa: F401
    oracle,  # noqa: F401
    reference,  # noqa: F401
)


def registered() -> dict[str, type[Algorithm]]:
    """Every registered algorithm by name, the built-in ones included."""
    return registered_so_far()


def get_algorithm(name: str) -> type[Algorithm]:
    """The algorithm registered as ``name``; an :class:`AlgorithmError` lists the valid names."""
    algos = registered()
    if name not in algos:
        raise AlgorithmError(f"unknown algorithm {name!r}; valid: {', '.join(algos)}")
    return algos[name]
