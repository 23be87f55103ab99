"""The ``swarm`` command line. Each command group lives in its own module of ``tools/commands/``."""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from swarm.infra import interrupts
from swarm.infra.blas import one_thread_unless_set
from swarm.infra.names import did_you_mean
from tools.commands import bound, channel, compare, run, scenario, schema, train, view
from transport.base import TransportError

COMMANDS = (run, scenario, compare, bound, schema, view, train, channel)

DESCRIPTION = """\
swarm: a peer-to-peer swarm emulator for disaster-response crowdsensing.

UAVs, ground workers and charging vehicles, each with a limited radio range, decide
every few minutes, only from what their neighbours tell them over the radio, which
task point or charge point to head for (HoAs-PALN and other algorithms). Run one
scenario, compare algorithms over seeds, rerun the paper's experiments, build
scenarios from real or your own data, and watch a run replayed in a browser."""

EPILOG = """\
examples:
  swarm run random_1 --algo hoas-paln --seed 0 --out runs/x
  swarm compare --algos hoas-paln,hoas-raln --scenarios random_1 --seeds 0-4 --out runs/cmp
  swarm plot completion runs/cmp --out completion.png
  swarm scenario build taxi --out taxi.json
  swarm view runs/x --out replay.html
docs: README.md and docs/ of the repository"""


def version() -> str:
    """The installed package's version ("unknown" when run from an uninstalled tree)."""
    from importlib import metadata

    try:
        return metadata.version("swarm-emulator")
    except metadata.PackageNotFoundError:
        return "unknown"


class _Version(argparse.Action):
    """``--version``: the version is looked up when asked for, not for every command."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: str = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        print(f"swarm {version()}")
        parser.exit()


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps descriptions' line breaks and appends ``(default: X)`` to every option's help
    that does not already state its default. A default of None means "see the text"."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (default is None or default is False or default == [] or default is argparse.SUPPRESS
                or "default" in text.lower() or isinstance(action, argparse._HelpAction)):
            return text
        if action.option_strings or action.nargs in ("?", "*"):
            shown = ",".join(map(str, default)) if isinstance(default, tuple) else str(default)
            shown = shown.replace("%", "%%")  # help strings are %-formatted by argparse
            text = f"{text} (default: {shown})" if text else f"default: {shown}"
        return text


class Parser(argparse.ArgumentParser):
    """Every (sub)command parser uses :class:`HelpFormatter`, and its errors name the
    nearest valid choice ("did you mean ...") where there is one."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if m:
            hint = did_you_mean(m.group(1), re.findall(r"'([^']*)'", m.group(2)))
            message = message.replace(f"'{m.group(1)}'", f"'{m.group(1)}'{hint}", 1)
        super().error(message)

    def unrecognized(self, extra: list[str]) -> NoReturn:
        """The error for arguments this (sub)command does not take, with its own usage and
        the nearest option for a mistyped one."""
        options = [o for a in self._actions for o in a.option_strings]
        said = [x + did_you_mean(x.split("=", 1)[0], options) if x.startswith("--") else x
                for x in extra]
        self.error(f"unrecognized arguments: {' '.join(said)}")


def _chosen(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The deepest (sub)command parser that ``args`` went through (``swarm plot
    completion`` -> the ``completion`` parser)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            name = getattr(args, action.dest, None)
            if name in action.choices:
                return _chosen(action.choices[name], args)
    return parser


def _parser() -> argparse.ArgumentParser:
    p = Parser(prog="swarm", description=DESCRIPTION, epilog=EPILOG)
    p.add_argument("--version", action=_Version, help="show the version and exit")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND",
                           parser_class=Parser)
    for module in COMMANDS:
        module.register(sub)
    return p


def _error(msg: object) -> int:
    print(f"swarm: error: {msg}", file=sys.stderr)
    return 2


def _note(err: BaseException) -> str:
    """What an interrupted command kept (a command puts it in the interrupt's args)."""
    return f"; {err.args[0]}" if err.args and isinstance(err.args[0], str) else ""


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: the process arguments), run the command, return its exit code.

    Bad input of any kind ends in one line on stderr and exit code 2, never a traceback; a
    reader that closes the pipe early (``swarm scenario show f | head``) ends it quietly;
    Ctrl-C (SIGINT) exits 130 and SIGTERM 143, each with one line."""
    one_thread_unless_set()  # numpy's BLAS, before numpy is imported (swarm.infra.blas)
    parser = _parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # the subcommand's own usage, not the top level's
        chosen = _chosen(parser, args)
        if isinstance(chosen, Parser):
            chosen.unrecognized(extra)
        chosen.error(f"unrecognized arguments: {' '.join(extra)}")
    args.argv = list(sys.argv[1:] if argv is None else argv)  # what was asked, as typed
    with interrupts.installed():  # Ctrl-C and SIGTERM raise, and cannot be lost
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    try:
        plugins = getattr(args, "plugin", None) or ()
        if plugins:
            from swarm.algorithms import add_plugin

            for module in plugins:
                add_plugin(module)
        return int(args.func(args))
    except BrokenPipeError:
        # the reader went away: say nothing more, and keep Python's exit flush from failing
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # what a shell reports for a process ended by SIGPIPE
    except BaseException as err:
        # a signal, or an error raised from or while handling one (a Ctrl-C inside an
        # import comes out as ImportError or RuntimeError): one line, 130 / 143
        interrupt = interrupts.interrupt_in(err)
        if interrupt is not None:
            code, line = interrupts.exit_line(interrupt, _note(interrupt))
            print(line, file=sys.stderr)
            return code
        # (ValueError includes ScenarioError and AlgorithmError: imported by the commands
        # that raise them, never here, so that a command answers at once)
        if isinstance(err, ValueError | KeyError | TransportError | RuntimeError):
            return _error(err.args[0] if isinstance(err, KeyError) and err.args else err)
        if isinstance(err, OSError):
            return _os_error(err)
        raise


def _os_error(err: OSError) -> int:
    if isinstance(err, IsADirectoryError):
        return _error(f"{err.filename}: is a folder, expected a file")
    if isinstance(err, NotADirectoryError):
        return _error(f"{err.filename}: is a file, expected a folder")
    where = f"{err.filename}: " if err.filename else ""
    return _error(f"{where}{err.strerror or err}")


if __name__ == "__main__":
    raise SystemExit(main())
