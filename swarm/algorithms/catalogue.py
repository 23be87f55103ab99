"""The catalogue of the built-in algorithms: each one's name, the module that defines it,
what it knows (local or global) and its parameters with their defaults.

It is a small table that ships with the package (``swarm/data/algorithms.json``), so
that listing the algorithms (``swarm algos``) imports no algorithm module at all (nor
numpy, pydantic, SciPy, torch or openai), and finding one by name
(:func:`swarm.algorithms.get_algorithm`) imports only the module that defines it: an
agent host running HoAs-PALN does not import the LLM client or the oracle's solver.

The table is made from the classes themselves: ``python -m swarm.algorithms`` writes it
again, and a test keeps it equal to what the classes say. Where it is missing
or unreadable, every built-in module is imported instead (slower; the same answers).
"""

from __future__ import annotations

import importlib
import importlib.resources
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarm.agent.algorithm import Algorithm

#: the modules of the built-in algorithms; importing one registers its classes
BUILT_IN_MODULES: tuple[str, ...] = tuple(f"swarm.algorithms.{m}" for m in (
    "cbba", "grape", "greedy", "greedy_paper", "hindsight", "hoas", "hoas_mgm", "kwta",
    "kwta_paper", "llm", "madl", "oracle", "qmix", "reference"))

#: the shipped table, in the package's data folder
FILE = "algorithms.json"
VERSION = 1


@dataclass(frozen=True)
class Entry:
    """One algorithm as the catalogue holds it."""

    name: str
    module: str
    knowledge: str  # "local" or "global"
    params: tuple[tuple[str, str], ...]  # each parameter: its name and its default's repr

    def line(self) -> str:
        """Its line in ``swarm algos``."""
        fields = ", ".join(f"{k}={v}" for k, v in self.params)
        return f"{self.name:12s} {self.knowledge:6s} {fields}"

    @classmethod
    def of(cls, algo: type[Algorithm]) -> Entry:
        """The entry of a registered class (a plugin's too)."""
        return cls(algo.name, algo.__module__, algo.knowledge.value,
                   tuple((k, repr(f.default)) for k, f in algo.params_type.model_fields.items()))

    def as_json(self) -> dict[str, Any]:
        return {"module": self.module, "knowledge": self.knowledge,
                "params": dict(self.params)}


_shipped: dict[str, Entry] | None = None


def entries() -> dict[str, Entry]:
    """The built-in algorithms by name (the shipped table, read once; the classes where
    it is missing or unreadable)."""
    global _shipped
    if _shipped is None:
        _shipped = _read() or from_classes()
    return _shipped


def _read() -> dict[str, Entry] | None:
    try:
        text = (importlib.resources.files("swarm") / "data" / FILE).read_text("utf-8")
        doc = json.loads(text)
        if doc.get("version") != VERSION:
            return None
        return {name: Entry(name, e["module"], e["knowledge"],
                            tuple((str(k), str(v)) for k, v in e["params"].items()))
                for name, e in doc["algorithms"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def from_classes() -> dict[str, Entry]:
    """The catalogue as the built-in classes say it (every built-in module imported)."""
    from swarm.agent.registry import registered_so_far

    for module in BUILT_IN_MODULES:
        importlib.import_module(module)
    return {name: Entry.of(cls) for name, cls in registered_so_far().items()
            if cls.__module__ in BUILT_IN_MODULES}


def table_text(catalogue: dict[str, Entry]) -> str:
    """The shipped table's text for ``catalogue``."""
    doc = {"version": VERSION, "algorithms": {n: catalogue[n].as_json() for n in sorted(catalogue)}}
    return json.dumps(doc, indent=1) + "\n"


def main() -> int:
    """Write the table from the classes (run after changing an algorithm's name,
    knowledge or parameters; the test that compares them says so)."""
    from swarm.infra.atomic_files import atomic_write_text

    path = Path(str(importlib.resources.files("swarm") / "data" / FILE))
    atomic_write_text(path, table_text(from_classes()))
    print(f"wrote {path}", file=sys.stderr)
    return 0
