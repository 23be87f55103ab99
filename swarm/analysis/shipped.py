"""The tables that ship with the package (``swarm/data/*.json``): solved bounds and
hindsight plans of the shipped scenarios' default grids, so a fresh clone solves nothing
for them. A missing or garbled table is an empty one: it only means solving again."""

from __future__ import annotations

import importlib.resources
import json
from collections.abc import Callable
from typing import Any

Entry = dict[str, Any]

_TABLES: dict[str, dict[str, Entry]] = {}  # read once per process, by file name


def read_shipped(name: str, keep: Callable[[Entry], bool] = lambda _e: True
                 ) -> dict[str, Entry]:
    """The entries of the shipped table ``name`` (``swarm/data/NAME``) that are objects and
    that ``keep`` accepts (each table has one reader, so one filter: its first call's); read
    once per process."""
    table = _TABLES.get(name)
    if table is None:
        table = _TABLES[name] = {k: v for k, v in _read(name).items() if keep(v)}
    return table


def _read(name: str) -> dict[str, Entry]:
    try:
        doc = json.loads((importlib.resources.files("swarm") / "data" / name).read_text())
    except (OSError, json.JSONDecodeError, ModuleNotFoundError):
        return {}
    return {k: v for k, v in doc.items() if isinstance(v, dict)} if isinstance(doc, dict) else {}
