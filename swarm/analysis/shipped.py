"""The tables that ship with the package (``swarm/data/*.json``): solved bounds and
hindsight plans of the shipped scenarios' default grids, so a fresh clone solves nothing
for them. A missing or garbled table is an empty one: it only means solving again."""

from __future__ import annotations

import importlib.resources
import json
from typing import Any


def read_shipped(name: str) -> dict[str, dict[str, Any]]:
    """The entries of the shipped table ``name`` (``swarm/data/NAME``) that are objects."""
    try:
        doc = json.loads((importlib.resources.files("swarm") / "data" / name).read_text())
    except (OSError, json.JSONDecodeError, ModuleNotFoundError):
        return {}
    return {k: v for k, v in doc.items() if isinstance(v, dict)} if isinstance(doc, dict) else {}
