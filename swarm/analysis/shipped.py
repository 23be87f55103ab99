"""The tables that ship with the package (``swarm/data/*.json``): solved bounds and
hindsight plans of the shipped scenarios' default grids, so a fresh clone solves nothing
for them. A missing or garbled table is an empty one: it only means solving again."""

from __future__ import annotations

import importlib.resources
import json
from collections.abc import Callable
from typing import Any

Entry = dict[str, Any]

_TABLES: dict[tuple[str, Callable[[Entry], bool]], dict[str, Entry]] = {}


def _every(_entry: Entry) -> bool:
    return True


def read_shipped(name: str, keep: Callable[[Entry], bool] = _every) -> dict[str, Entry]:
    """The entries of the shipped table ``name`` (``swarm/data/NAME``) that are objects and
    that ``keep`` accepts; read once per process for each (table, filter). ``keep`` should
    be a module-level function: a new lambda each call is a new filter, read again."""
    table = _TABLES.get((name, keep))
    if table is None:
        table = _TABLES[(name, keep)] = {k: v for k, v in _read(name).items() if keep(v)}
    return table


def _read(name: str) -> dict[str, Entry]:
    try:
        doc = json.loads((importlib.resources.files("swarm") / "data" / name).read_text())
    except (OSError, json.JSONDecodeError, ModuleNotFoundError):
        return {}
    return {k: v for k, v in doc.items() if isinstance(v, dict)} if isinstance(doc, dict) else {}
