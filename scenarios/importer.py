"""Scenarios from real point data: demand events (and optionally stations) -> a Scenario.

The recipe follows the paper's Section 5.1 ("discretize the coverage area, then
filter, classify and annotate"), with every step a documented rule:

1. **Read.** :func:`read_points` reads demand events (one row = one event at a
   latitude/longitude, optionally with a time and a weight) from a CSV;
   :func:`read_stations` reads stations/depots. Columns are given or detected.
   A row that cannot be used is reported with its line number and a reason and
   counted (:class:`ReadReport`); a file with no usable row is an error. One
   malformation is recovered instead, and reported as such: a row one field
   short in which two numbers are glued by the second one's sign
   (``41.16-8.67``) has that field split in two.
2. **Project** to km with :class:`scenarios.geo.LocalProjection` (transverse
   Mercator centred on the data, or a named CRS).
3. **Crop** to a latitude/longitude box, or to a ``W x H`` km window (centred on
   a given point, or placed where it holds the most demand), or else to the
   data's extent. Events outside the area are counted, not used.
4. **Discretize** the area into ``cell_km`` cells. A cell's demand is its event
   count, or the ``sum``/``max``/``mean`` of the events' weights.
5. **Tasks** are the ``K`` cells of highest demand (ties: lower row, then lower
   column). A task sits at its cell's events' (weighted) centroid, or, for
   ``max``, at the strongest event; its weight is 1, or the cell's aggregated
   weight when the data carry weights. Fewer occupied cells than ``K`` gives
   fewer tasks: points are never invented.
6. **Charges** are the given stations inside the area; if there are more than
   ``K``, the ``K`` with the largest catchment (the demand whose nearest
   station they are). Without stations: a weighted k-means of the demand into
   ``K`` depots, each snapped to the nearest demand event (so a charge point is
   always somewhere demand actually occurred, never in a river).
7. **Agents**: each agent draws one event (in proportion to its presence
   weight, by default uniformly), starts at a uniform point of that event's
   cell, and, if the data have times, comes online at that event's time of day,
   mapped linearly from the data's first..last time of day onto
   ``[0, span - online]``; without times ``uptime ~ U[0, span - online]`` as in
   docs/spec.md §1. Each agent's online time is ``U[online_min, online_max]``.

Every random draw comes from ``swarm.rng.generator(seed, purpose, ...)``.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from scenarios import defaults
from scenarios.geo import LocalProjection
from scenarios.model import ChargePoint, Scenario, ScenarioError, TaskPoint, Uav, Vehicle, Worker
from swarm.rng import generator

FloatArray = NDArray[np.float64]
WeightAgg = Literal["sum", "max", "mean"]

#: How many bad rows a report quotes in full (all are counted).
QUOTE_BAD = 10


# --------------------------------------------------------------------------- reading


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


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _tokens(name: str) -> set[str]:
    return set(re.split(r"[^a-z0-9]+", name.lower())) - {""}


_LAT_NAMES = ("lat", "latitude")
_LON_NAMES = ("lon", "lng", "long", "longitude")
_TIME_NAMES = ("time", "timestamp", "datetime")


def _find_column(header: Sequence[str], given: str | None, role: str, names: tuple[str, ...],
                 source: str, flag: str) -> int | None:
    """Index of the column for ``role``: the given name, else a detected one.

    Detection: a header whose normalized name is one of ``names``; else one that
    has one of them as a word. Several candidates for a required column is an
    error naming them (the caller passes ``flag`` to choose); none returns None.
    """
    if given is not None:
        for i, h in enumerate(header):
            if h.strip() == given.strip():
                return i
        lowered = [i for i, h in enumerate(header) if h.strip().lower() == given.strip().lower()]
        if len(lowered) == 1:
            return lowered[0]
        raise ScenarioError(f"{source}: no column {given!r} for {role} ({flag}); "
                            f"columns are: {', '.join(repr(h) for h in header)}")
    exact = [i for i, h in enumerate(header) if _norm(h) in names]
    cands = exact or [i for i, h in enumerate(header) if _tokens(h) & set(names)]
    if len(cands) > 1:
        raise ScenarioError(f"{source}: several columns could be the {role}: "
                            f"{', '.join(repr(header[i]) for i in cands)}; choose one with {flag}")
    return cands[0] if cands else None


_GLUED = re.compile(r"^\s*([+-]?\d+(?:\.\d+)?)([+-]\d+(?:\.\d+)?)\s*$")


def _open_rows(path: Path) -> tuple[list[str], Iterator[tuple[int, list[str]]], str]:
    """Header and ``(line, fields)`` rows of a CSV; the line is where the record starts."""
    source = str(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ScenarioError(f"{source}: cannot read ({err.strerror})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # never fails; names may look odd, numbers are ASCII
    if not text.strip():
        raise ScenarioError(f"{source}: the file is empty (expected a header row and data rows)")
    sample = text[:8192]
    try:
        delimiter = csv.Sniffer().sniff(sample.splitlines()[0], delimiters=",;\t|").delimiter
    except csv.Error:
        delimiter = ","
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=delimiter)
    header: list[str] | None = None
    header_line = 0
    for row in reader:
        if row and any(f.strip() for f in row):
            header = [h.strip() for h in row]
            header_line = reader.line_num
            break
    if header is None:
        raise ScenarioError(f"{source}: no header row")

    def rows() -> Iterator[tuple[int, list[str]]]:
        prev = header_line
        for row in reader:
            start, prev = prev + 1, reader.line_num
            if row and any(f.strip() for f in row):
                yield start, row

    return header, rows(), source


def _repair(row: list[str], n: int) -> tuple[list[str], str] | None:
    """Split the one field in which two numbers are glued, if that makes the row whole."""
    if len(row) != n - 1:
        return None
    for i, f in enumerate(row):
        m = _GLUED.match(f)
        if m:
            fixed = [*row[:i], m.group(1), m.group(2), *row[i + 1:]]
            return fixed, (f"field {i + 1} {f.strip()!r} split into {m.group(1)!r} and "
                           f"{m.group(2)!r} (missing delimiter)")
    return None


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{what} {text.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{what} {text.strip()!r} is not a finite number")
    return v


def parse_lat_lon(lat_text: str, lon_text: str) -> tuple[float, float]:
    """Validated degrees, or ValueError saying which value is wrong."""
    la = _number(lat_text, "latitude")
    lo = _number(lon_text, "longitude")
    if not -90 <= la <= 90:
        raise ValueError(f"latitude {la} is outside [-90, 90]")
    if not -180 <= lo <= 180:
        raise ValueError(f"longitude {lo} is outside [-180, 180]")
    return la, lo


_ISO = re.compile(r"^\s*(\d{4})[-/](\d{1,2})[-/](\d{1,2})[ T](\d{1,2}):(\d{2})(?::(\d{2})(\.\d+)?)?")
_US = re.compile(r"^\s*(\d{1,2})/(\d{1,2})/(\d{4})[ T](\d{1,2}):(\d{2})(?::(\d{2})(\.\d+)?)?\s*([AaPp][Mm])?")
_CLOCK = re.compile(r"^\s*(\d{1,2}):(\d{2})(?::(\d{2})(\.\d+)?)?\s*$")


def minute_of_day(text: str) -> float:
    """Clock time of an event as minutes after midnight, as written in the file.

    Accepted: ``YYYY-MM-DD HH:MM[:SS]`` (``-`` or ``/``, ``T`` or space, any
    trailing zone is ignored: local time as written), ``MM/DD/YYYY HH:MM[:SS]
    [AM|PM]``, a bare ``HH:MM[:SS]``, or a number of seconds since 1970-01-01 UTC.
    """
    t = text.strip()
    try:
        seconds = float(t)
    except ValueError:
        seconds = math.nan
    if math.isfinite(seconds):
        return (seconds % 86400.0) / 60.0
    m = _ISO.match(t)
    if m:
        y, mo, d, hh, mm, ss, frac = m.groups()
    else:
        m = _US.match(t)
        if m:
            mo, d, y, hh, mm, ss, frac, ampm = m.groups()
            if ampm:
                h12 = int(hh)
                if not 1 <= h12 <= 12:
                    raise ValueError(f"time {t!r}: hour {h12} with {ampm}")
                hh = str(h12 % 12 + (12 if ampm.lower() == "pm" else 0))
        else:
            c = _CLOCK.match(t)
            if not c:
                raise ValueError(f"time {t!r} is not a date-time this reader knows")
            hh, mm, ss, frac = c.groups()
            y, mo, d = "2000", "1", "1"
    try:
        dt = datetime(int(y), int(mo), int(d), int(hh), int(mm), int(ss or 0))
    except ValueError as err:
        raise ValueError(f"time {t!r}: {err}") from None
    return dt.hour * 60.0 + dt.minute + (dt.second + float(frac or 0.0)) / 60.0


def read_points(path: str | Path, *, lat: str | None = None, lon: str | None = None,
                time: str | None = None, weight: str | None = None,
                detect_time: bool = True) -> Points:
    """Demand events from a CSV (see the module docstring for the rules).

    ``lat``/``lon`` name the columns, else they are detected (``lat``,
    ``latitude``, ``lon``, ``lng``, ``longitude``, or a header with one of those
    words). ``time`` likewise (``time``, ``timestamp``, ``datetime``, or a header
    with one of those words) when ``detect_time``; an ambiguous time column is
    not used and a note says so. ``weight`` is used only when given; weights
    must be positive numbers. Raises :class:`ScenarioError` for an unreadable
    file, a missing column or no usable rows.
    """
    p = Path(path)
    header, rows, source = _open_rows(p)
    ilat = _find_column(header, lat, "latitude", _LAT_NAMES, source, "--lat")
    ilon = _find_column(header, lon, "longitude", _LON_NAMES, source, "--lon")
    if ilat is None or ilon is None:
        missing = "latitude (--lat)" if ilat is None else "longitude (--lon)"
        raise ScenarioError(f"{source}: found no {missing} column; columns are: "
                            f"{', '.join(repr(h) for h in header)}")
    report = ReadReport(p.name)
    itime: int | None = None
    if time is not None:
        itime = _find_column(header, time, "time", _TIME_NAMES, source, "--time")
    elif detect_time:
        try:
            itime = _find_column(header, None, "time", _TIME_NAMES, source, "--time")
        except ScenarioError as err:
            report.notes.append(f"no time column used: {err.args[0].split(': ', 1)[1]}")
    iweight = (_find_column(header, weight, "weight", (), source, "--weight")
               if weight is not None else None)
    report.columns = {"lat": header[ilat], "lon": header[ilon]}
    if itime is not None:
        report.columns["time"] = header[itime]
    if iweight is not None:
        report.columns["weight"] = header[iweight]

    lats: list[float] = []
    lons: list[float] = []
    mins: list[float] = []
    ws: list[float] = []
    n = len(header)
    for line, row in _sound_rows(rows, n, report):
        try:
            la, lo = parse_lat_lon(row[ilat], row[ilon])
            mi = minute_of_day(row[itime]) if itime is not None else 0.0
            w = 1.0
            if iweight is not None:
                w = _number(row[iweight], "weight")
                if not w > 0:
                    raise ValueError(f"weight {w:g} is not positive")
        except ValueError as err:
            report.bad.append(BadRow(line, str(err)))
            continue
        lats.append(la)
        lons.append(lo)
        mins.append(mi)
        ws.append(w)
    report.used = len(lats)
    if not lats:
        detail = f"; first problems: {'; '.join(str(b) for b in report.bad[:3])}" if report.bad else ""
        raise ScenarioError(f"{source}: no usable rows ({report.rows} data rows, "
                            f"{len(report.bad)} bad){detail}")
    return Points(np.array(lats), np.array(lons),
                  np.array(mins) if itime is not None else None,
                  np.array(ws) if iweight is not None else None, None, (report,))


def _sound_rows(rows: Iterable[tuple[int, list[str]]], n: int,
                report: ReadReport) -> Iterator[tuple[int, list[str]]]:
    """The rows with ``n`` fields, or repaired to ``n`` (recorded as recovered); every other
    row is recorded as bad with its line number. Counts every row in ``report.rows``."""
    for line, row in rows:
        report.rows += 1
        if len(row) == n:
            yield line, row
            continue
        fixed = _repair(row, n)
        if fixed is None:
            report.bad.append(BadRow(line, f"expected {n} fields, found {len(row)}"))
            continue
        report.recovered.append(BadRow(line, fixed[1]))
        yield line, fixed[0]


def read_stations(path: str | Path, *, lat: str | None = None, lon: str | None = None,
                  id_column: str | None = None) -> Stations:
    """Stations/depots from a CSV: lat/lon as in :func:`read_points`, ids from ``id_column``
    (or a detected ``id`` column, or the row's position)."""
    p = Path(path)
    header, rows, source = _open_rows(p)
    ilat = _find_column(header, lat, "latitude", _LAT_NAMES, source, "--charges-lat")
    ilon = _find_column(header, lon, "longitude", _LON_NAMES, source, "--charges-lon")
    if ilat is None or ilon is None:
        missing = "latitude" if ilat is None else "longitude"
        raise ScenarioError(f"{source}: found no {missing} column; columns are: "
                            f"{', '.join(repr(h) for h in header)}")
    iid = (_find_column(header, id_column, "station id", (), source, "id column")
           if id_column is not None else
           next((i for i, h in enumerate(header) if _norm(h) == "id"), None))
    report = ReadReport(p.name, columns={"lat": header[ilat], "lon": header[ilon]}
                        | ({"id": header[iid]} if iid is not None else {}))
    ids: list[str] = []
    lats: list[float] = []
    lons: list[float] = []
    n = len(header)
    for line, row in _sound_rows(rows, n, report):
        try:
            la, lo = parse_lat_lon(row[ilat], row[ilon])
        except ValueError as err:
            report.bad.append(BadRow(line, str(err)))
            continue
        sid = row[iid].strip() if iid is not None else str(report.rows)
        if not sid:
            report.bad.append(BadRow(line, "empty station id"))
            continue
        ids.append(sid)
        lats.append(la)
        lons.append(lo)
    report.used = len(ids)
    if not ids:
        raise ScenarioError(f"{source}: no usable station rows ({report.rows} data rows, "
                            f"{len(report.bad)} bad)")
    return Stations(tuple(ids), np.array(lats), np.array(lons), (report,))


# --------------------------------------------------------------------------- building


@dataclass(frozen=True)
class ImportSpec:
    """How to turn events into a scenario. Sizes are targets: the data may allow fewer.

    ``agents`` is (workers, UAVs, vehicles) as in Table 1. ``box`` is
    ``(lat_min, lon_min, lat_max, lon_max)``. ``window_km`` is ``(W, H)``: the
    area is that window, centred on ``centre`` (lat, lon) if given, else placed
    (on the cell grid) where it holds the most demand; if the data fit in it,
    it is centred on the data's extent. ``crs`` names a projected CRS to use
    instead of the local transverse Mercator; its grid is then aligned to
    multiples of ``cell_km`` (useful when the data are cells of that CRS).
    """

    name: str = "imported"
    cell_km: float = 1.0
    tasks: int = 80
    charges: int = 20
    agents: tuple[int, int, int] = (50, 30, 20)
    online_min: float = 60.0
    online_max: float | None = None
    box: tuple[float, float, float, float] | None = None
    window_km: tuple[float, float] | None = None
    centre: tuple[float, float] | None = None
    crs: str | None = None
    weight_agg: WeightAgg = "sum"
    task_cost: float = 3.0
    charge_rate: float = 10.0
    span_min: float = defaults.SPAN_MIN
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ScenarioError(f"import: {what}")

        need(self.cell_km > 0 and math.isfinite(self.cell_km), f"cell_km must be > 0, got {self.cell_km}")
        need(self.tasks >= 1, f"tasks must be >= 1, got {self.tasks}")
        need(self.charges >= 0, f"charges must be >= 0, got {self.charges}")
        need(len(self.agents) == 3 and all(a >= 0 for a in self.agents),
             f"agents must be three counts >= 0 (workers, uavs, vehicles), got {self.agents}")
        hi = self.online_hi
        need(0 < self.online_min <= hi < self.span_min,
             f"online times must satisfy 0 < online_min ({self.online_min}) <= online_max ({hi}) "
             f"< span ({self.span_min})")
        need(self.task_cost > 0 and self.charge_rate > 0,
             f"task_cost and charge_rate must be > 0, got {self.task_cost}, {self.charge_rate}")
        need(self.weight_agg in ("sum", "max", "mean"),
             f"weight_agg must be sum, max or mean, got {self.weight_agg!r}")
        if self.box is not None:
            s, w, n, e = self.box
            need(-90 <= s < n <= 90 and -180 <= w < e <= 180,
                 f"box must be lat_min,lon_min,lat_max,lon_max with min < max, got {self.box}")
        if self.window_km is not None:
            need(len(self.window_km) == 2 and all(v > 0 for v in self.window_km),
                 f"window_km must be two sizes > 0, got {self.window_km}")
            need(self.box is None, "give a box or a window, not both")
        if self.centre is not None:
            need(-90 < self.centre[0] < 90 and -180 <= self.centre[1] <= 180,
                 f"centre must be a lat,lon, got {self.centre}")

    @property
    def online_hi(self) -> float:
        return self.online_min if self.online_max is None else self.online_max


@dataclass(frozen=True)
class ImportResult:
    """The scenario and what the import did (also stored in ``scenario.meta['import']``)."""

    scenario: Scenario
    summary: dict[str, Any]


@dataclass(frozen=True)
class _Area:
    x0: float
    y0: float
    width: float
    height: float


def _choose_window(x: FloatArray, y: FloatArray, w: FloatArray, spec: ImportSpec,
                   proj: LocalProjection) -> _Area:
    ww, wh = spec.window_km  # type: ignore[misc]
    c = spec.cell_km
    if spec.centre is not None:
        cx, cy = proj.forward([spec.centre[0]], [spec.centre[1]])
        x0, y0 = float(cx[0]) - ww / 2, float(cy[0]) - wh / 2
        if spec.crs is not None:
            x0, y0 = math.floor(x0 / c) * c, math.floor(y0 / c) * c
        return _Area(x0, y0, ww, wh)

    def offsets(v: FloatArray, size: float) -> FloatArray:
        lo, hi = float(v.min()), float(v.max())
        if hi - lo <= size:  # the data fit: centre the window on them
            return np.array([(lo + hi) / 2 - size / 2])
        # windows may stick out past the extent: a cluster at the data's edge can then
        # still sit in the middle of its window
        base = lo - size
        if spec.crs is not None:
            base = math.floor(base / c) * c
        n = math.ceil((hi - base) / c) + 1
        return (base + c * np.arange(max(n, 1))).astype(np.float64)

    ox, oy = offsets(x, ww), offsets(y, wh)
    if len(ox) * len(oy) == 1:
        return _Area(float(ox[0]), float(oy[0]), ww, wh)
    # demand in every window: prefix sums over a fine grid would be exact only on
    # grid-aligned data, so count directly; the candidate count is small (extent / cell).
    xs = np.sort(x)
    order = np.argsort(x, kind="stable")
    ys, ws = y[order], w[order]
    best, ties = -1.0, [(float(ox[0]), float(oy[0]))]
    eps = 1e-9
    for a in ox:
        lo_i, hi_i = np.searchsorted(xs, [a, a + ww], side="left")
        yy, wwts = ys[lo_i:hi_i], ws[lo_i:hi_i]
        if len(yy) == 0:
            continue
        yo = np.argsort(yy, kind="stable")
        ysorted, csum = yy[yo], np.concatenate([[0.0], np.cumsum(wwts[yo])])
        lo_j = np.searchsorted(ysorted, oy, side="left")
        hi_j = np.searchsorted(ysorted, oy + wh, side="left")
        tot = csum[hi_j] - csum[lo_j]
        m = float(tot.max())
        if m > best + eps:
            best, ties = m, []
        if m >= best - eps:
            ties += [(float(a), float(oy[j])) for j in np.flatnonzero(tot >= m - eps)]
    # several placements hold the same demand (a compact cluster fits in many): take the
    # middle one, so the cluster sits in the middle of the area rather than at its edge
    tx = np.array([t[0] for t in ties])
    ty = np.array([t[1] for t in ties])
    k = int(np.argmin((tx - tx.mean()) ** 2 + (ty - ty.mean()) ** 2))
    best_xy = ties[k]
    return _Area(best_xy[0], best_xy[1], ww, wh)


def _kmeans_depots(px: FloatArray, py: FloatArray, w: FloatArray, k: int, seed: int) -> list[int]:
    """Indices of ``k`` demand events acting as depots: weighted k-means, snapped to events."""
    pts = np.column_stack([px, py])
    uniq, inv = np.unique(pts, axis=0, return_inverse=True)
    uw = np.bincount(inv.ravel(), weights=w, minlength=len(uniq))
    k = min(k, len(uniq))
    rng = generator(seed, "import-charges", k)
    # k-means++ seeding on the distinct positions, weighted by demand
    centres = [uniq[int(rng.choice(len(uniq), p=uw / uw.sum()))]]
    d2 = ((uniq - centres[0]) ** 2).sum(axis=1)
    for _ in range(1, k):
        p = uw * d2
        if p.sum() <= 0:
            break
        centres.append(uniq[int(rng.choice(len(uniq), p=p / p.sum()))])
        d2 = np.minimum(d2, ((uniq - centres[-1]) ** 2).sum(axis=1))
    cen = np.array(centres)
    for _ in range(30):  # Lloyd iterations; converges in a handful on these sizes
        lab = np.argmin(((uniq[:, None, :] - cen[None, :, :]) ** 2).sum(axis=2), axis=1)
        new = cen.copy()
        for j in range(len(cen)):
            m = lab == j
            if m.any():
                new[j] = (uniq[m] * uw[m, None]).sum(axis=0) / uw[m].sum()
        if np.allclose(new, cen):
            break
        cen = new
    chosen: list[int] = []
    for c in cen:  # snap each depot to the nearest distinct demand position not taken yet
        d = ((uniq - c) ** 2).sum(axis=1)
        d[chosen] = np.inf
        chosen.append(int(np.argmin(d)))
    first_event = {int(u): int(i) for i, u in reversed(list(enumerate(inv.ravel())))}
    return [first_event[u] for u in chosen]


def build_scenario(points: Points, stations: Stations | None, spec: ImportSpec,
                   seed: int = 0) -> ImportResult:
    """Turn demand events (and stations) into a :class:`Scenario` following ``spec``."""
    if seed < 0:
        raise ScenarioError(f"import: seed must be >= 0, got {seed}")
    if len(points) == 0:
        raise ScenarioError("import: no demand events")
    lat, lon = points.lat, points.lon
    keep = np.ones(len(points), dtype=bool)
    if spec.box is not None:
        s, w_, n, e = spec.box
        keep = (lat >= s) & (lat <= n) & (lon >= w_) & (lon <= e)
        if not keep.any():
            raise ScenarioError(f"import: no event lies inside the box {spec.box}")
    if spec.crs is not None:
        proj = LocalProjection.from_crs(spec.crs)
    else:
        if spec.centre is not None:
            lat0, lon0 = spec.centre
        elif spec.box is not None:
            lat0, lon0 = (spec.box[0] + spec.box[2]) / 2, (spec.box[1] + spec.box[3]) / 2
        else:
            lat0 = (float(lat.min()) + float(lat.max())) / 2
            lon0 = (float(lon.min()) + float(lon.max())) / 2
        proj = LocalProjection.centred(lat0, lon0)
    x, y = proj.forward(lat, lon)
    weights = points.weight if points.weight is not None else np.ones(len(points))
    c = spec.cell_km

    if spec.window_km is not None:
        area = _choose_window(x[keep], y[keep], weights[keep], spec, proj)
        if spec.centre is None and spec.crs is None:
            # re-centre the projection on the chosen window: the data's extent may be far
            # larger than the window, and the projection is exact near its centre
            clat, clon = proj.inverse([area.x0 + area.width / 2], [area.y0 + area.height / 2])
            proj = LocalProjection.centred(float(clat[0]), float(clon[0]))
            x, y = proj.forward(lat, lon)
            area = _Area(-area.width / 2, -area.height / 2, area.width, area.height)
    elif spec.box is not None:
        s, w_, n, e = spec.box
        blat = np.array([s, s, n, n, s, n, (s + n) / 2, (s + n) / 2])
        blon = np.array([w_, e, w_, e, (w_ + e) / 2, (w_ + e) / 2, w_, e])
        bx, by = proj.forward(blat, blon)
        area = _Area(float(bx.min()), float(by.min()), float(bx.max() - bx.min()),
                     float(by.max() - by.min()))
    else:
        kx, ky = x[keep], y[keep]
        x0, y0 = float(kx.min()), float(ky.min())
        if spec.crs is not None:
            x0, y0 = math.floor(x0 / c) * c, math.floor(y0 / c) * c
        # floor(+1) so that the event at the far edge still has a cell of its own
        area = _Area(x0, y0, (math.floor((float(kx.max()) - x0) / c) + 1) * c,
                     (math.floor((float(ky.max()) - y0) / c) + 1) * c)
    nx, ny = max(1, math.ceil(area.width / c - 1e-9)), max(1, math.ceil(area.height / c - 1e-9))
    px, py = x - area.x0, y - area.y0
    keep &= (px >= 0) & (px < area.width) & (py >= 0) & (py < area.height)
    if not keep.any():
        raise ScenarioError("import: no event lies inside the chosen area")
    idx = np.flatnonzero(keep)
    px, py, wk = px[idx], py[idx], weights[idx]
    ix = np.minimum((px // c).astype(np.int64), nx - 1)
    iy = np.minimum((py // c).astype(np.int64), ny - 1)
    cell = iy * nx + ix

    # --- tasks: the K cells of highest demand
    occupied, inv = np.unique(cell, return_inverse=True)
    inv = inv.ravel()
    if points.weight is None:
        score = np.bincount(inv, minlength=len(occupied)).astype(float)
    elif spec.weight_agg == "sum":
        score = np.bincount(inv, weights=wk, minlength=len(occupied))
    elif spec.weight_agg == "mean":
        score = (np.bincount(inv, weights=wk, minlength=len(occupied))
                 / np.bincount(inv, minlength=len(occupied)))
    else:
        score = np.full(len(occupied), -np.inf)
        np.maximum.at(score, inv, wk)
    order = np.lexsort((occupied, -score))  # highest demand first; ties: lower cell index
    top = order[: spec.tasks]
    sx = np.bincount(inv, weights=wk * px, minlength=len(occupied))
    sy = np.bincount(inv, weights=wk * py, minlength=len(occupied))
    sw = np.bincount(inv, weights=wk, minlength=len(occupied))
    strongest: dict[int, int] = {}
    if points.weight is not None and spec.weight_agg == "max":
        for j in np.lexsort((np.arange(len(wk)), -wk)):  # first strongest event per cell
            strongest.setdefault(int(inv[j]), int(j))
    tasks: list[TaskPoint] = []
    for tid, k in enumerate(top):
        k = int(k)
        if k in strongest:
            tx, ty = float(px[strongest[k]]), float(py[strongest[k]])
        else:
            tx, ty = float(sx[k] / sw[k]), float(sy[k] / sw[k])
        tw = 1.0 if points.weight is None else float(score[k])
        tasks.append(TaskPoint(id=tid, x=_clamp(tx, area.width), y=_clamp(ty, area.height),
                               cost=spec.task_cost, weight=round(tw, 6)))

    # --- charge points
    charge_summary: dict[str, Any]
    charges: list[ChargePoint] = []
    if stations is not None and len(stations):
        sxk, syk = proj.forward(stations.lat, stations.lon)
        sxk, syk = sxk - area.x0, syk - area.y0
        inside = np.flatnonzero((sxk >= 0) & (sxk <= area.width) & (syk >= 0) & (syk <= area.height))
        if len(inside) == 0:
            olat, olon = proj.inverse([area.x0], [area.y0])
            raise ScenarioError(
                f"import: none of the {len(stations)} stations lies inside the area "
                f"({area.width:g} x {area.height:g} km north-east of {float(olat[0]):.5f}, "
                f"{float(olon[0]):.5f}); are the stations and the events in the same place?")
        catch = np.zeros(len(inside))
        for a in range(0, len(px), 8192):  # chunks keep the distance matrix small
            d = ((px[a:a + 8192, None] - sxk[None, inside]) ** 2
                 + (py[a:a + 8192, None] - syk[None, inside]) ** 2)
            catch += np.bincount(np.argmin(d, axis=1), weights=wk[a:a + 8192], minlength=len(inside))
        pick = np.lexsort((np.arange(len(inside)), -catch))[: spec.charges]
        for cid, j in enumerate(sorted(int(p) for p in pick)):
            s_ = int(inside[j])
            charges.append(ChargePoint(id=cid, x=_clamp(float(sxk[s_]), area.width),
                                       y=_clamp(float(syk[s_]), area.height)))
        charge_summary = {
            "rule": "stations inside the area; the ones with the largest demand catchment",
            "stations": len(stations), "inside_area": len(inside), "used": len(charges),
            "station_ids": [stations.ids[int(inside[j])] for j in sorted(int(p) for p in pick)]}
    elif spec.charges > 0:
        chosen = _kmeans_depots(px, py, wk, spec.charges, seed)
        charges = [ChargePoint(id=cid, x=float(px[j]), y=float(py[j]))
                   for cid, j in enumerate(chosen)]
        charge_summary = {"rule": "weighted k-means of the demand, depots snapped to demand events",
                          "used": len(charges)}
    else:
        charge_summary = {"rule": "none requested", "used": 0}

    # --- agents: start cell and time of day from one drawn event each
    pres = points.presence[idx] if points.presence is not None else np.ones(len(idx))
    if not (pres > 0).any():
        raise ScenarioError("import: every presence weight inside the area is zero")
    prob = pres / pres.sum()
    tod = points.minute_of_day[idx] if points.minute_of_day is not None else None
    t_lo = float(tod.min()) if tod is not None else 0.0
    t_hi = float(tod.max()) if tod is not None else 0.0
    n_workers, n_uavs, n_vehicles = spec.agents
    counts = {"uav": n_uavs, "worker": n_workers, "vehicle": n_vehicles}
    kinds_order = ("uav", "worker", "vehicle")  # ids in this order, as scenarios.generate does
    built: dict[str, list[Any]] = {k: [] for k in kinds_order}
    next_id = 0
    for ki, kind in enumerate(kinds_order):
        n = counts[kind]
        rng = generator(seed, "import-agents", ki)
        ev = rng.choice(len(idx), size=n, p=prob)
        jx, jy = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        online = rng.uniform(spec.online_min, spec.online_hi, n)
        free = rng.uniform(0, 1, n)
        for a in range(n):
            e = int(ev[a])
            ax = _clamp((int(ix[e]) + float(jx[a])) * c, area.width)
            ay = _clamp((int(iy[e]) + float(jy[a])) * c, area.height)
            on = float(online[a])
            if tod is not None:
                frac = (float(tod[e]) - t_lo) / (t_hi - t_lo) if t_hi > t_lo else 0.5
            else:
                frac = float(free[a])
            up = frac * (spec.span_min - on)
            common = {"id": next_id, "x": ax, "y": ay, "radius": defaults.RADIUS,
                      "uptime": up, "downtime": up + on}
            if kind == "uav":
                built[kind].append(Uav(**common, speed=defaults.UAV_SPEED,
                                       full_power=defaults.FULL_POWER, power=defaults.FULL_POWER))
            elif kind == "worker":
                built[kind].append(Worker(**common, speed=defaults.WORKER_SPEED))
            else:
                built[kind].append(Vehicle(**common, speed=defaults.VEHICLE_SPEED,
                                           charge_rate=spec.charge_rate))
            next_id += 1

    olat, olon = proj.inverse([area.x0], [area.y0])
    summary: dict[str, Any] = {
        "projection": proj.description,
        "origin_lat_lon": [round(float(olat[0]), 7), round(float(olon[0]), 7)],
        "area_rule": ("window centred on a given point" if spec.window_km and spec.centre else
                      "window holding the most demand" if spec.window_km else
                      "box" if spec.box else "extent of the data"),
        "cell_km": c, "grid_cells": [nx, ny], "events": len(points),
        "events_in_area": len(idx), "events_outside_area": int(len(points) - len(idx)),
        "occupied_cells": len(occupied),
        "tasks": {"requested": spec.tasks, "built": len(tasks),
                  "demand": "count" if points.weight is None else f"{spec.weight_agg} of weight"},
        "charges": {"requested": spec.charges} | charge_summary,
        "agents (workers, uavs, vehicles)": list(spec.agents),
        "online_min": [spec.online_min, spec.online_hi],
        "uptime_rule": (f"event time of day {t_lo / 60:.2f} h .. {t_hi / 60:.2f} h mapped onto "
                        f"[0, {spec.span_min:g} - online]" if tod is not None
                        else f"uniform on [0, {spec.span_min:g} - online]"),
        "reads": [r.as_dict() for r in points.reports]
        + ([r.as_dict() for r in stations.reports] if stations is not None else []),
    }
    scenario = Scenario(
        name=spec.name, width=round(area.width, 9), height=round(area.height, 9),
        uavs=built["uav"], workers=built["worker"], vehicles=built["vehicle"],
        tasks=tasks, charges=charges, meta={**spec.meta, "seed": seed, "import": summary})
    return ImportResult(scenario, summary)


def _clamp(v: float, hi: float) -> float:
    return min(max(v, 0.0), round(hi, 9))
