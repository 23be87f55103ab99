"""The ``swarm`` command line. Each command group lives in its own ``tools/cmd_*.py``."""

from __future__ import annotations

import argparse
import sys

from scenarios.model import ScenarioError
from swarm.agent.registry import AlgorithmError
from tools import cmd_bound, cmd_compare, cmd_run, cmd_scenario

COMMANDS = (cmd_run, cmd_scenario, cmd_compare, cmd_bound)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    for module in COMMANDS:
        module.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ScenarioError, AlgorithmError, ValueError, KeyError) as err:
        msg = err.args[0] if isinstance(err, KeyError) and err.args else err
        print(f"swarm: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
