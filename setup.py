"""Build hook: refuse to package real data whose sha256 does not match PROVENANCE.md.

Everything else about the package is in pyproject.toml; this only extends setuptools'
``build_py`` step, which copies the package data into the build tree (a wheel or an
editable install), and checks the copies there.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SUM = re.compile(r"^([0-9a-f]{64})  (\S+)$")


class CheckedBuildPy(build_py):
    """``build_py`` that then verifies every file listed in the data's PROVENANCE.md."""

    def run(self) -> None:
        super().run()
        for base in (Path(self.build_lib), Path(".")):
            folder = base / "scenarios" / "data" / "real"
            prov = folder / "PROVENANCE.md"
            if not prov.is_file():
                continue
            sums = {m.group(2): m.group(1) for line in prov.read_text("utf-8").splitlines()
                    if (m := SUM.match(line.strip()))}
            if not sums:
                raise SystemExit(f"{prov}: no sha256 lines")
            for name, want in sums.items():
                path = folder / name
                if not path.is_file():
                    raise SystemExit(f"{path}: listed in PROVENANCE.md but missing")
                got = hashlib.sha256(path.read_bytes()).hexdigest()
                if got != want:
                    raise SystemExit(f"{path}: sha256 {got} does not match PROVENANCE.md {want}")
            return
        raise SystemExit("scenarios/data/real/PROVENANCE.md not found: the real data is missing")


setup(cmdclass={"build_py": CheckedBuildPy})
