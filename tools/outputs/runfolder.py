"""Reading a run folder back: one run's files, whole, or a clear error naming the file.

``swarm run`` writes ``trajectory.csv``, ``scenario.json`` and ``result.json`` as a set,
``result.json`` last with the SHA-256 of the others (``files``). A reader calls
:func:`check_run_folder` first: it refuses a ``result.json`` that is not a result
document (naming the field), a file that is not the one written with it (a folder
mixing two runs, or a file cut short), and a ``trajectory.csv`` whose rows are not
whole (naming the line), so that no tool draws half a run without a word.
"""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from scenarios.model import ScenarioError
from tools.outputs.result_schema import TRAJECTORY_COLUMNS, RunResult


def read_result(path: Path) -> dict[str, Any]:
    """A ``result.json`` document, validated; ScenarioError naming the file and field."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ScenarioError(f"{path}: not valid JSON ({err.msg} at line {err.lineno}); the "
                            f"file is damaged or cut short") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not UTF-8 text") from None
    if not isinstance(doc, dict):
        raise ScenarioError(f"{path}: expected a JSON object (a result document)")
    try:
        RunResult.model_validate(doc)
    except ValidationError as err:
        e = err.errors()[0]
        where = ".".join(map(str, e["loc"])) or "<document>"
        missing = sum(1 for x in err.errors() if x["type"] == "missing")
        more = f" ({missing} fields missing)" if missing > 1 else ""
        raise ScenarioError(f"{path}: not a result document: {where}: {e['msg']}{more}") from None
    return doc


def check_trajectory(path: Path) -> None:
    """``trajectory.csv`` has its header and only whole rows (the last one ends its line)."""
    data = path.read_bytes()
    if not data:
        raise ScenarioError(f"{path}: empty (no header)")
    if not data.endswith(b"\n"):
        last = data.count(b"\n") + 1
        raise ScenarioError(f"{path}: cut short (its last line, line {last}, does not end)")
    rows = csv.reader(data.decode("utf-8", "replace").splitlines())
    header = next(rows)
    # (a file written before the target column existed has the columns but the last)
    if tuple(header) not in (TRAJECTORY_COLUMNS, TRAJECTORY_COLUMNS[:-1]):
        raise ScenarioError(f"{path}: line 1: expected the columns "
                            f"{','.join(TRAJECTORY_COLUMNS)}, got {','.join(header)[:200]}")
    n = 0
    for n, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise ScenarioError(f"{path}: line {n}: {len(row)} fields, expected "
                                f"{len(header)} (a damaged file)")
    if n == 0:
        raise ScenarioError(f"{path}: no rows")


def check_run_folder(folder: Path, need: tuple[str, ...] = ("trajectory.csv",
                                                             "scenario.json")) -> dict[str, Any]:
    """The validated ``result.json`` of ``folder`` once every file in ``need`` is there and
    is the one written with it; ScenarioError naming the file otherwise."""
    folder = Path(folder)
    rpath = folder / "result.json"
    if not rpath.is_file():
        raise ScenarioError(f"{folder}: no result.json (not the folder of a finished run)")
    doc = read_result(rpath)
    sums = doc.get("files") or {}
    for name in need:
        p = folder / name
        if not p.is_file():
            raise ScenarioError(f"{folder}: no {name} (written by `swarm run` with "
                                f"result.json)")
        want = sums.get(name)
        if want is not None and hashlib.sha256(p.read_bytes()).hexdigest() != want:
            raise ScenarioError(f"{p}: not the file written with {rpath} (its checksum "
                                f"differs): the folder mixes two runs, or the file was cut "
                                f"short or edited; run again")
        if name == "trajectory.csv":
            check_trajectory(p)
    return doc
