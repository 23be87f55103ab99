"""The built-in algorithms and the catalogue of every registered one.

Each module of this package defines and registers algorithms (with
:func:`swarm.agent.registry.register`); the catalogue
(:mod:`swarm.algorithms.catalogue`) says which module defines which name, so
:func:`get_algorithm` imports only the module of the algorithm asked for, and
:func:`describe` lists them all without importing any. :func:`registered` imports every
built-in module and the plugins and answers with their classes.

Plugins (docs/algorithms.md) are algorithms from outside packages, found two ways:

* the entry-point group ``swarm.algorithms`` of any installed distribution (each entry
  a module, or ``module:Class``, whose import registers its algorithms);
* the modules named in the environment variable ``SWARM_PLUGINS`` (separated by
  commas), which ``--plugin MODULE`` sets through :func:`add_plugin`. Processes that
  a run spawns (agent hosts, grid workers) inherit the variable and load the same.

Both are loaded in every process by the first :func:`registered` call (and by the first
look-up of a name that is not built in).
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import TYPE_CHECKING

from swarm.agent.registry import AlgorithmError, registered_so_far
from swarm.algorithms import catalogue

if TYPE_CHECKING:
    from swarm.agent.algorithm import Algorithm

ENTRY_POINT_GROUP = "swarm.algorithms"
PLUGIN_ENV = "SWARM_PLUGINS"

_loaded: set[str] = set()
_entry_points_loaded = False


def _plugin_names() -> list[str]:
    return [m.strip() for m in os.environ.get(PLUGIN_ENV, "").split(",") if m.strip()]


def _import_plugin(target: str) -> None:
    """Import ``module`` or ``module:Class`` (an unregistered Algorithm class is registered)."""
    from swarm.agent.algorithm import Algorithm
    from swarm.agent.registry import register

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
        from importlib import metadata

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
    """Every registered algorithm by name: the built-in ones and the plugins (every
    built-in module imported)."""
    for module in catalogue.BUILT_IN_MODULES:
        importlib.import_module(module)
    load_plugins()
    return registered_so_far()


def get_algorithm(name: str) -> type[Algorithm]:
    """The algorithm registered as ``name`` (a built-in one's module imported now, and
    only it); an :class:`AlgorithmError` lists the valid names."""
    if not isinstance(name, str):
        raise AlgorithmError(f"an algorithm is a name (swarm algos lists them), got "
                             f"{type(name).__name__} {name!r:.40}")
    algo = registered_so_far().get(name)
    if algo is not None:
        return algo
    entry = catalogue.entries().get(name)
    if entry is not None:
        importlib.import_module(entry.module)
        algo = registered_so_far().get(name)
        if algo is not None:
            return algo
    load_plugins()
    algos = registered_so_far() if entry is None else registered()  # (a stale catalogue)
    if name not in algos:
        from swarm.infra.names import did_you_mean

        known = names()
        raise AlgorithmError(f"unknown algorithm {name!r}{did_you_mean(name, known)}; valid: "
                             f"{', '.join(known)}")
    return algos[name]


def names() -> list[str]:
    """Every algorithm's name, sorted: the built-in ones (from the catalogue, importing
    none of them) and the plugins."""
    load_plugins()
    return sorted({*catalogue.entries(), *registered_so_far()})


def describe() -> list[catalogue.Entry]:
    """Every algorithm as ``swarm algos`` lists it, by name: the built-in ones from the
    catalogue (no algorithm module imported), the plugins from their classes."""
    load_plugins()
    listed = dict(catalogue.entries())
    for name, cls in registered_so_far().items():
        if name not in listed:
            listed[name] = catalogue.Entry.of(cls)
    return [listed[n] for n in sorted(listed)]
