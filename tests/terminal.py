"""A command started as a terminal starts it, for the tests (and benches) that signal it.

``start`` runs the ``swarm`` command line in a process group of its own with a terminal's
signal defaults (a shell without job control starts background jobs with SIGINT ignored,
and an ignored signal stays ignored across exec: whoever ran pytest, the child gets a
terminal's defaults); ``read_until`` waits for a marker on its standard error, so that a
signal lands at a known moment without sleeping (the deadline is a safety net only).
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO

from tests.helpers import REPO_ROOT

#: the command line, from its first instant (the entry point handles signals during the
#: imports too)
SWARM = [sys.executable, "-c", "import sys; from tools.commands.entry import main; "
                               "sys.exit(main())"]


def default_signals() -> None:
    """In the child before exec: SIGINT and SIGTERM as a terminal leaves them."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def start(*args: str, command: list[str] | None = None, log: Path | None = None,
          cwd: Path = REPO_ROOT) -> subprocess.Popen[bytes]:
    """``command`` (default :data:`SWARM`) with ``args`` in a process group of its own;
    standard output and error piped, or both written to ``log``."""
    out: IO[bytes] | int = log.open("wb") if log else subprocess.PIPE
    # (faulthandler: a process the test finds stuck dumps its threads' stacks on SIGABRT)
    return subprocess.Popen([*(command or SWARM), *args], stdout=out,
                            stderr=subprocess.STDOUT if log else subprocess.PIPE,
                            start_new_session=True, cwd=cwd, preexec_fn=default_signals,
                            env={**os.environ, "PYTHONFAULTHANDLER": "1"})


def read_until(p: subprocess.Popen[bytes], marker: bytes, deadline_s: float = 120.0) -> bytes:
    """Standard error up to and including the first chunk that holds ``marker``; an
    AssertionError (naming the marker and the end of what came) if the process ends or
    the deadline passes first."""
    assert p.stderr is not None
    sel = selectors.DefaultSelector()
    sel.register(p.stderr, selectors.EVENT_READ)
    buf, end, fd = b"", time.monotonic() + deadline_s, p.stderr.fileno()
    try:
        while marker not in buf:
            if not sel.select(timeout=max(0.0, end - time.monotonic())):
                raise AssertionError(f"no {marker!r} within {deadline_s} s: {buf[-500:]!r}")
            chunk = os.read(fd, 65536)
            if not chunk:
                raise AssertionError(f"ended before {marker!r}: {buf[-2000:]!r}")
            buf += chunk
    finally:
        sel.close()
    return buf
