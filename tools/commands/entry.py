"""The ``swarm`` command's entry point: signals are handled from the first instant.

Importing the command line takes a second or two (numpy, pydantic, zenoh); a Ctrl-C or
SIGTERM that lands meanwhile would print a ``KeyboardInterrupt`` traceback from the
imports, or end the process without a word. Here the handlers come first, with nothing
imported but the standard library, and such a signal ends in the same one line and exit
code (130 / 143) as one later on -- also when it lands inside an import or a class body
and comes out as another error raised from it (``RuntimeError: Error calling
__set_name__``, ``ImportError: initialization failed``): whatever was raised from or
while handling a KeyboardInterrupt, a SIGTERM or a SystemExit is that signal. The
handler stays until the command line installs its own, so no moment is left uncovered.
"""

from __future__ import annotations

import signal
import sys
from typing import Any


class _TermDuringImports(BaseException):
    """SIGTERM while the command line is still being imported."""


def _on_term(_signum: int, _frame: Any) -> None:
    raise _TermDuringImports


def _signal_behind(err: BaseException) -> int | None:
    """130 / 143 if ``err`` is, or was raised from or while handling, Ctrl-C, a SIGTERM or
    a SystemExit (see the module's docstring); None for anything else (a plain
    ``SystemExit``, argparse's, is an exit code)."""
    if isinstance(err, KeyboardInterrupt):
        return 143 if type(err).__name__ == "Terminated" else 130
    if isinstance(err, _TermDuringImports):
        return 143
    seen: set[int] = set()
    todo = [err.__cause__, err.__context__]
    while todo:
        e = todo.pop(0)
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, _TermDuringImports | SystemExit):
            return 143
        if isinstance(e, KeyboardInterrupt):
            return 143 if type(e).__name__ == "Terminated" else 130
        todo += [e.__cause__, e.__context__]
    return None


def _ignore(_unraisable: Any) -> None:
    """After an interrupt, a finalizer's error is the interrupt's doing: no word of it."""


def main() -> int:
    """Import the command line under the handlers, then run it."""
    previous = signal.signal(signal.SIGTERM, _on_term)
    try:
        from swarm.infra.interrupts import hush_finalizers
        from tools.commands.cli import main as cli_main

        hush_finalizers()  # (no "Exception ignored in" tracebacks after an interrupt)
        return cli_main()  # (it installs its own handlers, and puts ours back after)
    except BaseException as err:  # (re-raised below unless it is a signal)
        code = _signal_behind(err)
        if code is None:
            raise
        sys.unraisablehook = _ignore  # (what the interrupt cut short fails in its __del__)
        print("swarm: terminated (SIGTERM)" if code == 143 else "swarm: interrupted (SIGINT)",
              file=sys.stderr)
        return code
    finally:
        signal.signal(signal.SIGTERM, previous)
