"""The built-in algorithms and the catalogue of every registered one.

Importing this package registers the built-in algorithms (each module registers its
classes with :func:`swarm.agent.registry.register`); :func:`registered` and
:func:`get_algorithm` answer with them and the plugins loaded.

Plugins (docs/algorithms.md) are algorithms from outside packages, found two ways:

* the entry-point group ``swarm.algorithms`` of any installed distribution (each entry
  a module, or ``module:Class``, whose import registers its algorithms);
* the modules named in the environment variable ``SWARM_PLUGINS`` (separated by
  commas), which ``--plugin MODULE`` sets through :func:`add_plugin`. Processes that
  a run spawns (agent hosts, grid workers) inherit the variable and load the same.

Both are loaded in every process by the first :func:`registered` call.
"""

from __future__ import annotations

import importlib
import os
import sys
from importlib import metadata

from swarm.agent.algorithm import Algorithm
from swarm.agent.registry import AlgorithmError, register, registered_so_far
from swarm.algorithms import (
    cbba,  # noqa: F401
    grape,  # noqa: F401
    greedy,  # noqa: F401
    greedy_paper,  # noqa: F401
    hindsight,  # noqa: F401
    hoas,  # noqa: F401
    hoas_mgm,  # noqa: F401
    kwta,  # noqa: F401
    kwta_paper,  # noqa: F401
    llm,  # noqa: F401
    madl,  # noqa: F401
    oracle,  # noqa: F401
    qmix,  # noqa: F401
    reference,  # noqa: F401
)

ENTRY_POINT_GROUP = "swarm.algorithms"
PLUGIN_ENV = "SWARM_PLUGINS"

_loaded: set[str] = set()
_entry_points_loaded = False


def _plugin_names() -> list[str]:
    return [m.strip() for m in os.environ.get(PLUGIN_ENV, "").split(",") if m.strip()]


def _import_plugin(target: str) -> None:
    """Import ``module`` or ``module:Class`` (an unregistered Algorithm class is registered)."""
    module, _, attr = target.partition(":")
    try:
        mod = importlib.import_module(module)
        obj = getattr(mod, attr) if attr else None
    except Exception as err:  # whatever the plugin raises: name it, one line
        raise AlgorithmError(f"plugin {target!r} could not be loaded: {type(err).__name__}: "
                             f"{err}") from None
    if obj is not None:
        if not (isinstance(obj, type) and issubclass(obj, Algorithm)):
            raise AlgorithmError(f"plugin {target!r}: {attr} is not an Algorithm subclass")
        register(obj)


def load_plugins() -> None:
    """Load the entry points (once per process) and any ``SWARM_PLUGINS`` module not yet
    loaded. A broken entry point of some installed package is reported on stderr and
    skipped (it must not stop every command); a named plugin that fails is an error."""
    global _entry_points_loaded
    if not _entry_points_loaded:
        _entry_points_loaded = True
        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
            try:
                _import_plugin(ep.value)
            except AlgorithmError as err:
                print(f"swarm: warning: entry point {ep.name!r} of group {ENTRY_POINT_GROUP!r}: "
                      f"{err}", file=sys.stderr)
    for name in _plugin_names():
        if name not in _loaded:
            _import_plugin(name)
            _loaded.add(name)


def add_plugin(module: str) -> None:
    """Load the plugin ``module`` (or ``module:Class``) here, and export it in
    ``SWARM_PLUGINS`` so that processes started from now on load it too."""
    names = _plugin_names()
    if module not in names:
        os.environ[PLUGIN_ENV] = ",".join([*names, module])
    load_plugins()


def registered() -> dict[str, type[Algorithm]]:
    """Every registered algorithm by name: the built-in ones and the plugins."""
    load_plugins()
    return registered_so_far()


def get_algorithm(name: str) -> type[Algorithm]:
    """The algorithm registered as ``name``; an :class:`AlgorithmError` lists the valid names."""
    algos = registered()
    if name not in algos:
        from swarm.infra.names import did_you_mean

        raise AlgorithmError(f"unknown algorithm {name!r}{did_you_mean(name, algos)}; valid: "
                             f"{', '.join(algos)}")
    return algos[name]
