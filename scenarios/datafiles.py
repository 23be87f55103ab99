"""The public real data shipped inside the package (``scenarios/data/real``).

The files are package data, read through :mod:`importlib.resources`, so the
real-world builders work from a fresh clone and after a plain ``pip install``.
``PROVENANCE.md`` beside them gives sources, licences and each file's sha256;
those sums are checked twice: by the build (``setup.py``'s ``build_py`` step
refuses to package a file that does not match) and at first use in each
process (a corrupt or hand-edited installed copy is a clear error, not a
silently different scenario). The environment variable ``SWARM_DATA_DIR`` (or
``--data-dir``) points the builders at another folder instead; files there are
the user's responsibility and are not checked.
"""

from __future__ import annotations

import hashlib
import os
import re
from functools import cache
from importlib import resources
from pathlib import Path

from scenarios.model import ScenarioError

DATA_ENV = "SWARM_DATA_DIR"
PROVENANCE = "PROVENANCE.md"

#: the files each real-world builder (:mod:`scenarios.builders`) reads, by its name: the
#: builders' names are known here without importing them (or the importer they use)
BUILDER_FILES: dict[str, tuple[str, ...]] = {
    "bicycle": ("JC-201509-citibike-tripdata.csv",),
    "taxi": ("porto_train.1k.csv", "porto_taxistands.csv"),
    "ridehail": ("uber-raw-data-apr14.subset.csv",),
    "napa": ("usgs_shakemap_nc72282711_dyfi_dat.xml",),
}
BUILDER_NAMES: tuple[str, ...] = tuple(BUILDER_FILES)

_SUM = re.compile(r"^([0-9a-f]{64})  (\S+)$")


def packaged_dir() -> Path:
    """The folder of the shipped data (a real folder: the package is installed unzipped)."""
    return Path(str(resources.files("scenarios") / "data" / "real"))


def data_dir() -> Path:
    """Where the builders read: ``$SWARM_DATA_DIR`` if set, else the shipped data."""
    env = os.environ.get(DATA_ENV)
    return Path(env) if env else packaged_dir()


def parse_sums(provenance_text: str) -> dict[str, str]:
    """``{file name: sha256}`` from the checksum block of a ``PROVENANCE.md``."""
    return {m.group(2): m.group(1) for line in provenance_text.splitlines()
            if (m := _SUM.match(line.strip()))}


def sha256_of(path: Path) -> str:
    """Hex sha256 of a file, read in blocks."""
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_folder(folder: Path, names: list[str] | None = None) -> list[str]:
    """The problems of ``folder`` against its own ``PROVENANCE.md`` (empty: all good).

    ``names`` limits the check to those files (default: every file the sums name)."""
    try:
        sums = parse_sums((folder / PROVENANCE).read_text(encoding="utf-8"))
    except OSError as err:
        return [f"{folder / PROVENANCE}: cannot read ({err.strerror})"]
    if not sums:
        return [f"{folder / PROVENANCE}: no sha256 lines"]
    problems = []
    for name in names if names is not None else sorted(sums):
        path = folder / name
        if name not in sums:
            problems.append(f"{name}: no sha256 in {PROVENANCE}")
        elif not path.is_file():
            problems.append(f"{path}: missing")
        elif (got := sha256_of(path)) != sums[name]:
            problems.append(f"{path}: sha256 {got[:12]}... does not match {sums[name][:12]}... "
                            f"of {PROVENANCE}")
    return problems


@cache
def _verified(folder: Path, name: str) -> None:
    problems = check_folder(folder, [name])
    if problems:
        raise ScenarioError(f"shipped data damaged: {problems[0]}; reinstall the package")


def data_files(names: tuple[str, ...], folder: Path | None = None) -> list[Path]:
    """Paths of ``names`` in ``folder`` (default :func:`data_dir`); the shipped copy is
    checked against its sha256 once per process. A missing file is a clear error."""
    base = folder if folder is not None else data_dir()
    paths = [base / f for f in names]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise ScenarioError(
            f"needs {', '.join(str(p) for p in missing)}; put the public data there or point "
            f"{DATA_ENV} (or --data-dir) at the folder that holds them")
    if base.resolve() == packaged_dir().resolve():
        for n in names:
            _verified(base.resolve(), n)
    return paths
