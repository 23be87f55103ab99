"""Command-line options that several commands share, each written once: the mission's
time (``--limit-time``, ``--interval``) and the radius; and :class:`Choices`, an option's
choices read from the module that defines them only when they are needed.

A command that runs one setting (``run``, ``bound``, ``train``) defaults them to the
model's (180 and 5 minutes; the radius the scenario's); a grid's command (``compare``)
leaves them unset, so each cell keeps its own setting unless the option is given.
"""

from __future__ import annotations

import argparse
import importlib
import json
from collections.abc import Iterator
from typing import Any

from swarm import limits

LIMIT_TIME_MIN = 180.0  # the paper's LimitTime
INTERVAL_MIN = 5.0  # the paper's Interval


def mission_time(p: argparse.ArgumentParser, *, grid: bool = False) -> None:
    """``--limit-time`` and ``--interval``."""
    if grid:
        p.add_argument("--limit-time", type=float, default=None,
                       help=f"mission length, minutes (default: {LIMIT_TIME_MIN:g})")
        p.add_argument("--interval", type=float, default=None,
                       help=f"minutes between decisions (default: {INTERVAL_MIN:g})")
    else:
        p.add_argument("--limit-time", type=float, default=LIMIT_TIME_MIN,
                       help="mission length, minutes")
        p.add_argument("--interval", type=float, default=INTERVAL_MIN,
                       help="minutes between decisions")


def name_value(text: str) -> tuple[str, Any]:
    """``NAME=VALUE`` (``--param``): the value as JSON if it reads as JSON (numbers, true,
    lists), else as the string."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    try:
        return k, json.loads(v)
    except json.JSONDecodeError:
        return k, v
    except ValueError:  # (an integer of more digits than Python converts: 4,300)
        raise argparse.ArgumentTypeError(f"{k}: a number of {len(v):,} characters, too long "
                                         f"to be any parameter's value") from None


def algo_name_value(text: str) -> tuple[str, str, Any]:
    """``ALGO.NAME=VALUE`` (a grid's ``--param``): one algorithm's parameter."""
    name, value = name_value(text)
    algo, dot, param = name.rpartition(".")
    if not dot or not algo or not param:
        raise argparse.ArgumentTypeError(f"expected ALGO.NAME=VALUE (e.g. llm.model=qwen), "
                                         f"got {text!r}")
    return algo, param, value


def deadline(text: str) -> float | str:
    """``--decision-deadline-s``: seconds, ``interval`` or ``off``."""
    if text in ("interval", "off"):
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, 'interval' or 'off', got "
                                         f"{text!r}") from None


def decision_timing(p: argparse.ArgumentParser, *, grid: bool = False) -> None:
    """``--decision-deadline-s``, ``--decision-time`` and ``--time-scale``
    (docs/latency.md). A grid's command leaves them unset: each cell keeps its own."""
    p.add_argument("--decision-deadline-s", type=deadline, default=None if grid else "interval",
                   metavar="S|interval|off",
                   help="emulated seconds after the epoch start by which every agent commits "
                        "(on the messaging part of its causal clock); an agent past it commits "
                        "what it would at its round cap (default: interval, the epoch "
                        "interval; off: only the round caps)")
    p.add_argument("--decision-time", choices=("instant", "world"),
                   default=None if grid else "instant",
                   help="instant (default, the paper's model): commits take effect at the "
                        "epoch start; world: each at the epoch start plus its agent's "
                        "decision time, the agent keeping its course until then")
    p.add_argument("--time-scale", type=float, default=None if grid else limits.DEFAULT_TIME_SCALE,
                   metavar="S",
                   help=f"zenoh: hold each frame S times its emulated delay (1: real time; "
                        f"0: as fast as frames arrive, the delays counting on the causal "
                        f"clock only; default {limits.DEFAULT_TIME_SCALE:g})")


def radius(p: argparse.ArgumentParser, more: str = "") -> None:
    """``--radius``: every agent's radius, the scenario's by default."""
    p.add_argument("--radius", type=float, default=None,
                   help=f"every agent's radius, km (default: the scenario's{more})")


class Choices:
    """The choices of an option, read from ``module``'s ``name`` (a sequence of strings)
    when the option is parsed or its help shown, not when the parser is built: building
    every command's parser (``swarm --help``) then imports no module of the scenario or
    swarm layers. Give the option a ``metavar``, and ``%(choices)s`` in its help to list
    them there."""

    def __init__(self, module: str, name: str) -> None:
        self.module, self.name = module, name
        self._values: tuple[str, ...] | None = None

    def values(self) -> tuple[str, ...]:
        if self._values is None:
            self._values = tuple(getattr(importlib.import_module(self.module), self.name))
        return self._values

    def __contains__(self, value: object) -> bool:
        return value in self.values()

    def __iter__(self) -> Iterator[str]:
        return iter(self.values())

    def __len__(self) -> int:
        return len(self.values())


def radio_settings(value: str) -> dict[str, Any]:
    """``--radio PROFILE`` or ``--radio FILE.json``: the radio fields it sets. A name that is
    not a file is a shipped profile's (``swarm channel profiles``); a file holds a radio
    document (``swarm schema radio``: profile, loss, latency, partitions, failures, ...) or a
    profile document itself (a copy of ``swarm channel profile NAME``, edited). Raises
    ValueError in one line naming what is wrong."""
    from pathlib import Path

    from pydantic import ValidationError

    from swarm import limits
    from swarm.infra.names import shown
    from swarm.infra.textfiles import FileFormatError, read_json
    from swarm.radio import RadioConfig
    from swarm.radio.channel import load_profile

    if value.lstrip().startswith(("{", "[")):
        raise ValueError(f"--radio {shown(repr(value), 40)}: a profile's name or a radio file, "
                         f"not JSON text (write the document to a file; swarm schema radio "
                         f"gives its fields)")
    path = Path(value)
    try:
        a_file = path.suffix.lower() == ".json" or path.exists()
    except OSError:  # (a name too long to be a file's)
        a_file = False
    if not a_file:
        try:
            load_profile(value)
        except ValueError as err:  # (which quotes the name: not a long one again)
            why = err if len(value) <= 100 else "no radio profile of that name, nor a file"
            raise ValueError(f"--radio {shown(value)}: {why}") from None
        return {"profile": value}
    try:
        doc = read_json(path, what="radio file", max_bytes=limits.MAX_RADIO_BYTES)
    except FileFormatError as err:
        raise ValueError(f"--radio {err}") from None
    if isinstance(doc, dict) and "kind" in doc:  # a profile document, not a radio document
        doc = {"profile": doc}
    try:
        return RadioConfig.model_validate(doc).model_dump()
    except ValidationError as err:
        e = err.errors()[0]
        where = ".".join(map(str, e["loc"])) or "the document"
        msg = str(e["msg"]).removeprefix("Value error, ")
        raise ValueError(f"--radio {value}: {where}: {msg} (swarm schema radio gives every "
                         f"field)") from None
