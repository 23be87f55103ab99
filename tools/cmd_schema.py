"""`swarm schema`: the JSON Schemas of the files swarm reads and writes."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from scenarios.model import json_schema
from tools.results import result_schema, trajectory_schema
from tools.runner import emit_text

SCHEMAS = {
    "result": result_schema,
    "trajectory": trajectory_schema,
    "scenario": json_schema,
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    s = sub.add_parser("schema", help="print (or write) the JSON Schema of result.json, "
                                      "trajectory.csv or a scenario file",
                       description="The JSON Schema of a file swarm writes: result.json "
                                   "(versioned by its schema_version field), trajectory.csv's "
                                   "columns and values, or the scenario document.")
    s.add_argument("what", choices=tuple(SCHEMAS), help="which file's schema")
    s.add_argument("--out", type=Path, default=None, help="file to write (default: print)")
    s.set_defaults(func=_schema)


def _schema(a: argparse.Namespace) -> int:
    doc: dict[str, Any] = SCHEMAS[a.what]()
    emit_text(json.dumps(doc, indent=1) + "\n", a.out)
    return 0
