"""Reading a run folder back: one run's files, whole, or a clear error naming the file.

``swarm run`` writes ``trajectory.csv``, ``scenario.json`` and ``result.json`` as a set,
``result.json`` last with the SHA-256 of the others (``files``); a file added to the
folder later (the recorded negotiation, ``negotiation.json``) is added with its checksum
in ``result.json`` the same way (:func:`add_to_run_folder`). A reader calls
:func:`check_run_folder` first: it refuses a ``result.json`` that is not a result
document (naming the field) or names no checksums, a file that is not the one written
with it (a folder mixing two runs, or a file cut short), an optional file the result does
not name, and a ``trajectory.csv`` whose rows are not whole (naming the line), so that no
tool draws half a run, or two runs as one, without a word.
"""

from __future__ import annotations

import csv
import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from scenarios.model import ScenarioError
from swarm.infra.atomic_files import atomic_write_set
from swarm.infra.textfiles import FileFormatError, read_json_object
from tools.outputs.result_schema import TRAJECTORY_COLUMNS, RunResult

#: files a run folder may hold beside its three; each is checked like them when present
OPTIONAL_FILES = ("negotiation.json", "channel.json")


def need_folder(path: Path) -> Path:
    """``path`` if it is a folder to read; otherwise ScenarioError saying what it is:
    nothing, a symbolic link to nothing, a file, or something else (a named pipe)."""
    path = Path(path)
    if path.is_dir():
        return path
    if path.is_symlink() and not path.exists():
        raise ScenarioError(f"{path}: a symbolic link to {path.readlink()}, which is not there")
    if not path.exists():
        raise ScenarioError(f"{path}: no such folder")
    if path.is_file():
        raise ScenarioError(f"{path}: is a file, expected a folder")
    raise ScenarioError(f"{path}: is not a folder (nor a file: a named pipe, a socket or a "
                        f"device)")


def read_json_doc(path: Path, what: str) -> dict[str, Any]:
    """A JSON object file of a run folder; ScenarioError naming the file otherwise (not
    UTF-8, not JSON, not an object)."""
    try:
        return read_json_object(path, what=what)
    except FileFormatError as err:
        raise ScenarioError(str(err)) from None


def read_result(path: Path) -> dict[str, Any]:
    """A ``result.json`` document, validated; ScenarioError naming the file and field."""
    doc = read_json_doc(path, "result document")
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


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def check_run_folder(folder: Path, need: Sequence[str] = ("trajectory.csv", "scenario.json"),
                     optional: Sequence[str] = OPTIONAL_FILES) -> dict[str, Any]:
    """The validated ``result.json`` of ``folder`` once every file in ``need`` is there and
    is the one written with it, and every file of ``optional`` that is there is too;
    ScenarioError naming the file otherwise. A ``result.json`` without the checksums of
    its files checks nothing, so it is refused."""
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
        if name not in sums:
            raise ScenarioError(f"{rpath}: holds no checksum of {name} (files): nothing "
                                f"tells this folder from one that mixes two runs; run again")
    for name in (*need, *(n for n in optional if (folder / n).is_file())):
        p = folder / name
        if name not in sums:
            raise ScenarioError(f"{p}: not written with {rpath} (it names no such file): "
                                f"another run's file, or one copied in; remove it, or record "
                                f"it again (swarm view --negotiation)")
        if _sha256(p) != sums[name]:
            raise ScenarioError(f"{p}: not the file written with {rpath} (its checksum "
                                f"differs): the folder mixes two runs, or the file was cut "
                                f"short or edited; run again")
        if name == "trajectory.csv":
            check_trajectory(p)
    return doc


def add_to_run_folder(folder: Path, name: str, data: bytes) -> Path:
    """Write ``name`` into a checked run folder and its checksum into the folder's
    ``result.json``, as one set (the file first, the result naming it last: an interrupted
    write leaves the earlier folder whole)."""
    folder = Path(folder)
    doc = check_run_folder(folder, optional=[n for n in OPTIONAL_FILES if n != name])
    doc["files"] = {**doc.get("files", {}), name: hashlib.sha256(data).hexdigest()}
    text = json.dumps(doc, indent=1, allow_nan=False) + "\n"
    atomic_write_set(folder, [(name, data), ("result.json", text.encode())])
    return folder / name


def check_labels(labels: Sequence[str] | None, folders: Sequence[Path]) -> None:
    """``--label``: one per run folder, in order (ScenarioError naming the counts)."""
    if labels is not None and len(labels) != len(folders):
        raise ScenarioError(f"--label: {len(labels)} labels for {len(folders)} folders (give "
                            f"one --label per folder, in the same order)")
