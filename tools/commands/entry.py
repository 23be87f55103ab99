"""The ``swarm`` command's entry point: signals are handled from the first instant.

Importing the command line takes a second or two (numpy, pydantic, zenoh); a Ctrl-C or
SIGTERM that lands meanwhile would print a ``KeyboardInterrupt`` traceback from the
imports, or end the process without a word. Here the handlers come first, with nothing
imported but the standard library, and such a signal ends in the same one line and exit
code (130 / 143) as one later on.
"""

from __future__ import annotations

import signal
import sys
from typing import Any


class _TermDuringImports(BaseException):
    """SIGTERM while the command line is still being imported."""


def _on_term(_signum: int, _frame: Any) -> None:
    raise _TermDuringImports


def main() -> int:
    """Import the command line under the handlers, then run it."""
    previous = signal.signal(signal.SIGTERM, _on_term)
    try:
        from tools.commands.cli import main as cli_main
    except KeyboardInterrupt:
        print("swarm: interrupted (SIGINT)", file=sys.stderr)
        return 130
    except _TermDuringImports:
        print("swarm: terminated (SIGTERM)", file=sys.stderr)
        return 143
    finally:
        signal.signal(signal.SIGTERM, previous)
    return cli_main()
