"""Every recipe of README.md and docs/ runs as written, in order, on a fresh checkout.

Each document gets its own fresh copy of the repository (the files git knows, as they
are in the work tree: nothing a run left behind) with its own ``.venv`` (a virtual
environment that sees this one's installed packages and has the copy installed in it
editable, so ``.venv/bin/swarm``, ``swarm``, ``python`` and ``pip`` are the copy's, and
a recipe's ``pip install`` changes nothing outside the copy). tests/recipes.py then
runs the document's shell and Python blocks in order there (its docstring says how a
block is read, and how a doc marks one that cannot run in CI). The blocks so marked are
listed by :func:`test_the_recipes_not_run_in_ci_say_why`, one skip each with the doc's
reason (``pytest -rs`` shows them).
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from tests.helpers import REPO_ROOT
from tests.recipes import DOCS, blocks

#: documents with at least one block to run, and every block a doc keeps out of CI
RUNNABLE = [d for d in DOCS if any(b.skip is None and b.kind != "file"
                                   for b in blocks(d, REPO_ROOT))]
NOT_IN_CI = [b for d in DOCS for b in blocks(d, REPO_ROOT) if b.skip is not None]


def fresh_checkout(dest: Path) -> Path:
    """``dest``: a copy of the files git knows (tracked, or new and not ignored) with a
    ``.venv`` of its own, the copy installed in it."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others",
                             "--exclude-standard"], cwd=REPO_ROOT, capture_output=True,
                            check=True).stdout.decode().split("\0")
    for rel in filter(None, listed):
        src = REPO_ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    venv = dest / ".venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    purelib = Path(sysconfig.get_path("purelib", vars={"base": str(venv),
                                                        "platbase": str(venv)}))
    # this environment's packages, after the copy's own (a plain path: its .pth files,
    # this repository's editable install among them, are not read)
    (purelib / "_outer_env.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    pip = venv / "bin" / "pip"
    pip.write_text('#!/bin/sh\nexec "$(dirname "$0")/python" -m pip "$@"\n')
    pip.chmod(0o755)
    subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet",
                    "--no-deps", "--no-build-isolation", "--no-index", "-e", str(dest)],
                   cwd=dest, check=True, capture_output=True)
    for stamp in (".installed", ".installed-learn"):  # `make run` finds it installed
        (venv / stamp).touch()
    # the radio's built loop, where this installation has it: a build cache keyed by the
    # loop's source (the same here), so each copy does not spend half a minute building
    # it again (a cold build is tested on its own: tests/swarm/radio/test_channel_cache.py)
    built = REPO_ROOT / "swarm" / "radio" / "channel" / "__pycache__"
    for so in built.glob("swarm_channel_loop_*"):
        if not so.name.endswith(".failed.txt"):  # (a failed build's note is not copied)
            (dest / so.relative_to(REPO_ROOT)).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(so, dest / so.relative_to(REPO_ROOT))
    return dest


@pytest.mark.slow  # every recipe of a document: runs, grids, servers, a browser page
@pytest.mark.timeout(0)  # (no suite limit: each block has its own, BLOCK_TIMEOUT_S)
@pytest.mark.parametrize("doc", RUNNABLE)
def test_the_recipes_of_a_document_run_as_written(doc: str, tmp_path: Path) -> None:
    root = fresh_checkout(tmp_path / "checkout")
    env = {k: v for k, v in os.environ.items()
           if k not in ("VIRTUAL_ENV", "PYTHONPATH", "SWARM_PLUGINS", "SWARM_DATA_DIR")}
    env["PATH"] = f"{root / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(root / ".venv")
    p = subprocess.run([str(root / ".venv" / "bin" / "python"), "-m", "tests.recipes", doc],
                       cwd=root, env=env, capture_output=True, text=True, timeout=5400)
    assert p.returncode == 0, (f"{doc}: a recipe failed\n--- stdout (end)\n{p.stdout[-6000:]}"
                               f"\n--- stderr (end)\n{p.stderr[-6000:]}")
    ran = p.stdout.count(": done in ")
    assert ran == sum(b.skip is None for b in blocks(doc, REPO_ROOT)), p.stdout[-3000:]


@pytest.mark.parametrize("block", NOT_IN_CI, ids=[b.where for b in NOT_IN_CI])
def test_the_recipes_not_run_in_ci_say_why(block: object) -> None:
    from tests.recipes import Block

    assert isinstance(block, Block) and block.skip
    pytest.skip(f"{block.where}: not run in CI: {block.skip}")


def test_every_block_is_read_as_its_doc_says() -> None:
    # a marker must sit just above a runnable block; a file block names where it goes
    for doc in DOCS:
        for b in blocks(doc, REPO_ROOT):
            assert b.kind in ("sh", "python", "file"), b
            if b.kind == "file":
                assert b.file and not b.file.startswith("/"), b
    assert len(NOT_IN_CI) <= 12, [b.where for b in NOT_IN_CI]  # kept to the minimum
