"""The recipes of README.md and docs/*.md: their code blocks, and a driver that runs one
document's blocks in order, as a reader would, in the current folder (a fresh copy of
the repository, made by tests/tools/test_docs_recipes.py).

What a block is, by its fence's info string:

- ```` ```sh ````: shell commands, run by ``bash -e -o pipefail`` (a failing command
  fails the recipe). Each block runs in its own process group; what it left running in
  the background (a router, a viewer, a server started with ``&``) is stopped when the
  block ends (SIGTERM), as a reader's Ctrl-C would.
- ```` ```python ````: Python, run in one namespace per document (a later block uses the
  names an earlier one defined), in this process.
- ```` ```LANG file=PATH ````: a file the reader saves (``PATH``, relative to the
  repository) before the blocks after it run; the doc says so in its text.
- anything else (```` ```text ````, ```` ```json ```` without ``file=``, a bare fence):
  output or a format, not a recipe.

A recipe that cannot run on a CI machine (it needs an LLM server, a second machine,
ns-3, or hours) says so, visibly, on the line just above its fence:
``*Not run in CI: REASON.*``. Such blocks are listed, with their reasons, and skipped.

The fixed local ports of the recipes (7447, 8765, 8000, ...) are replaced by free ones
before a block runs, so that two recipes, or a reader's own router, never collide; that
is the only change made to what the doc says.
"""

from __future__ import annotations

import importlib
import os
import re
import signal
import site
import socket
import subprocess
import sys
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path

#: the documents whose recipes are run, in the order a newcomer meets them
DOCS = ("README.md", *(f"docs/{p.name}" for p in sorted(
    (Path(__file__).resolve().parent.parent / "docs").glob("*.md"))))
RUN_KINDS = ("sh", "python")
SKIP = re.compile(r"^\*Not run in CI: (.+?)\.?\*$")
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.S | re.M)
#: the fixed local ports the recipes name (the Zenoh router's, the live viewer's, the
#: model servers'): each replaced by a free port while the recipe runs
PORTS = (7447, 8765, 8000, 8080, 11434)
#: the longest a block may take (the slowest, `swarm experiment all --quick`, takes
#: about 5 minutes on 2 idle cores, over half an hour at a load of 20)
BLOCK_TIMEOUT_S = 3600


@dataclass(frozen=True)
class Block:
    doc: str
    line: int  # of the opening fence, 1-based
    kind: str  # sh | python | file
    text: str
    file: str | None = None  # kind "file": where it is saved
    skip: str | None = None  # why it is not run in CI (the doc's marker), or None

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"


def blocks(doc: str, root: Path) -> list[Block]:
    """The recipe blocks of ``doc`` (a path relative to ``root``), in order."""
    text = (root / doc).read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        info = m.group(1).split()
        lang = info[0] if info else ""
        file = next((w[5:] for w in info[1:] if w.startswith("file=")), None)
        line = text.count("\n", 0, m.start()) + 1
        before = [ln.strip() for ln in text[:m.start()].splitlines() if ln.strip()]
        marker = SKIP.match(before[-1]) if before else None
        skip = marker.group(1) if marker else None
        if file is not None:
            out.append(Block(doc, line, "file", m.group(2), file, skip))
        elif lang in RUN_KINDS:
            out.append(Block(doc, line, lang, m.group(2), None, skip))
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def local_ports(texts: list[str]) -> dict[int, int]:
    """A free port for each fixed port the texts name."""
    return {p: _free_port() for p in PORTS if any(re.search(rf"\b{p}\b", t) for t in texts)}


def with_ports(text: str, ports: dict[int, int]) -> str:
    for fixed, free in ports.items():
        text = re.sub(rf"(?<=[:= ]){fixed}\b", str(free), text)
    return text


def _stop_group(pgid: int) -> None:
    """Stop what a shell block left running: SIGTERM (a background job of a shell ignores
    Ctrl-C's SIGINT), then SIGKILL."""
    for sig, wait in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        end = time.monotonic() + wait
        while time.monotonic() < end:
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.05)


def run_sh(text: str, where: str) -> None:
    proc = subprocess.Popen(["bash", "-e", "-o", "pipefail", "-c", text],
                            start_new_session=True, stdin=subprocess.DEVNULL)
    try:
        code = proc.wait(BLOCK_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        code = None
    finally:
        _stop_group(proc.pid)
    if code is None:
        raise SystemExit(f"recipe {where}: still running after {BLOCK_TIMEOUT_S} s")
    if code != 0:
        raise SystemExit(f"recipe {where}: exit code {code}")


def main(doc: str) -> int:
    root = Path.cwd()
    found = blocks(doc, root)
    ports = local_ports([b.text for b in found])
    ns: dict[str, object] = {"__name__": "__main__"}
    for b in found:
        if b.skip is not None:
            print(f"### {b.where}: {b.kind} block not run in CI: {b.skip}", flush=True)
            continue
        text = with_ports(b.text, ports)
        print(f"### {b.where}: {b.kind} block" + (f" -> {b.file}" if b.file else ""), flush=True)
        t0 = time.monotonic()
        if b.kind == "file":
            assert b.file is not None
            path = root / b.file
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        elif b.kind == "sh":
            run_sh(text, b.where)
        else:
            # what a recipe installed meanwhile (`pip install -e ...`) is importable, as in
            # a fresh interpreter: its .pth files are read, the import caches dropped
            site.addsitedir(sysconfig.get_path("purelib"))
            importlib.invalidate_caches()
            try:
                exec(compile(text, b.where, "exec"), ns)
            except BaseException as err:
                raise SystemExit(f"recipe {b.where}: {type(err).__name__}: {err}") from err
        sys.stdout.flush()
        print(f"### {b.where}: done in {time.monotonic() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1]))
