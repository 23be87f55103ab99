"""What the readers produce: demand events (:class:`Points`), stations
(:class:`Stations`) and what reading a file found (:class:`ReadReport`)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from scenarios.model import ScenarioError

FloatArray = NDArray[np.float64]
WeightAgg = Literal["sum", "max", "mean"]

#: How many bad rows a report quotes in full (all are counted).
QUOTE_BAD = 10


@dataclass(frozen=True)
class BadRow:
    """One row that could not be used (or was repaired), by its line in the file."""

    line: int
    reason: str

    def __str__(self) -> str:
        return f"line {self.line}: {self.reason}"


@dataclass
class ReadReport:
    """What reading one file found: rows seen, used, bad and recovered."""

    source: str
    rows: int = 0
    used: int = 0
    bad: list[BadRow] = field(default_factory=list)
    recovered: list[BadRow] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    columns: dict[str, str] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """A JSON-able summary (bad rows counted, the first :data:`QUOTE_BAD` quoted)."""
        return {
            "source": self.source, "columns": self.columns, "rows": self.rows,
            "used": self.used, "bad": len(self.bad),
            "bad_rows": [str(b) for b in self.bad[:QUOTE_BAD]],
            "recovered": [str(r) for r in self.recovered], "notes": self.notes,
        }


Row = TypeVar("Row")
Value = TypeVar("Value")


def parsed_rows(rows: Iterable[tuple[int, Row]], parse: Callable[[Row], Value],
                report: ReadReport) -> list[Value]:
    """``parse`` of every ``(line, row)``: a row it raises :class:`ValueError` on is a bad
    row of ``report``, with its line and the reason. ``report.used`` counts the others."""
    good: list[Value] = []
    for line, row in rows:
        try:
            good.append(parse(row))
        except ValueError as err:
            report.bad.append(BadRow(line, str(err)))
    report.used = len(good)
    return good


def nothing_usable(source: str, report: ReadReport, what: str = "rows",
                   counted: str = "data rows", quote: Callable[[BadRow], str] = str
                   ) -> ScenarioError:
    """The one error of every reader that found nothing to use in ``source``: what it saw,
    how much of it was bad, and the first problems (``quote`` renders a bad row)."""
    detail = f"; first problems: {'; '.join(quote(b) for b in report.bad[:3])}" if report.bad else ""
    return ScenarioError(f"{source}: no usable {what} ({report.rows} {counted}, "
                         f"{len(report.bad)} bad){detail}")


@dataclass(frozen=True)
class Points:
    """Demand events: positions (degrees), optional time of day (minutes) and weights.

    ``presence`` weighs how likely an agent starts at an event (default: every
    event equally); it lets a builder say "where people are" apart from "where
    demand is" (e.g. the number of citizen reports behind an intensity).
    """

    lat: FloatArray
    lon: FloatArray
    minute_of_day: FloatArray | None = None
    weight: FloatArray | None = None
    presence: FloatArray | None = None
    reports: tuple[ReadReport, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.lat)
        for name in ("lon", "minute_of_day", "weight", "presence"):
            arr = getattr(self, name)
            if arr is not None and len(arr) != n:
                raise ValueError(f"Points.{name} has {len(arr)} entries, lat has {n}")

    def __len__(self) -> int:
        return len(self.lat)

    @staticmethod
    def concat(parts: Sequence[Points]) -> Points:
        """Events of several reads together (a column present in one part must be in all)."""
        if not parts:
            raise ValueError("nothing to concatenate")

        def join(name: str) -> FloatArray | None:
            arrs = [getattr(p, name) for p in parts]
            if all(a is None for a in arrs):
                return None
            if any(a is None for a in arrs):
                raise ValueError(f"Points.concat: {name} is present in some parts only")
            return np.concatenate(arrs)

        return Points(np.concatenate([p.lat for p in parts]), np.concatenate([p.lon for p in parts]),
                      join("minute_of_day"), join("weight"), join("presence"),
                      tuple(r for p in parts for r in p.reports))


@dataclass(frozen=True)
class Stations:
    """Stations/depots that become charge points: ids (as in the file) and positions."""

    ids: tuple[str, ...]
    lat: FloatArray
    lon: FloatArray
    reports: tuple[ReadReport, ...] = ()

    def __len__(self) -> int:
        return len(self.ids)

    @staticmethod
    def union(parts: Sequence[Stations]) -> Stations:
        """Stations of several reads, each id kept once (first position wins)."""
        seen: dict[str, tuple[float, float]] = {}
        for p in parts:
            for i, la, lo in zip(p.ids, p.lat, p.lon, strict=True):
                seen.setdefault(i, (float(la), float(lo)))
        ids = tuple(sorted(seen, key=_natural_key))
        return Stations(ids, np.array([seen[i][0] for i in ids]), np.array([seen[i][1] for i in ids]),
                        tuple(r for p in parts for r in p.reports))



def _natural_key(text: str) -> tuple[int, int | str]:
    return (0, int(text)) if text.isdigit() else (1, text)

