"""The ``swarm`` command line. Each command group lives in its own ``tools/cmd_*.py``."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from scenarios.model import ScenarioError
from swarm.agent.registry import AlgorithmError
from tools import cmd_compare, cmd_run, cmd_scenario
from tools.runner import Terminated, raise_terminated
from transport.base import TransportError

COMMANDS = (cmd_run, cmd_scenario, cmd_compare)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    for module in COMMANDS:
        module.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command; exit 2 on bad input, 130 on Ctrl-C (SIGINT), 143 on SIGTERM, each
    with one line on standard error."""
    args = _parser().parse_args(argv)
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, raise_terminated) if in_main else None
    try:
        return int(args.func(args))
    except Terminated:
        print("swarm: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("swarm: interrupted (SIGINT)", file=sys.stderr)
        return 130
    except (ScenarioError, AlgorithmError, ValueError, KeyError, TransportError) as err:
        msg = err.args[0] if isinstance(err, KeyError) and err.args else err
        print(f"swarm: error: {msg}", file=sys.stderr)
        return 2
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


if __name__ == "__main__":
    raise SystemExit(main())
