"""CSV readers: demand events (:func:`read_points`) and stations (:func:`read_stations`)."""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from scenarios.importer.columns import (
    LAT_AXIS,
    LAT_NAMES,
    LON_AXIS,
    LON_NAMES,
    TIME_NAMES,
    _find_column,
    _norm,
    not_found,
    short,
)
from scenarios.importer.records import BadRow, Points, ReadReport, Stations, nothing_usable, parsed_rows
from scenarios.importer.values import _number, minute_of_day, parse_lat_lon
from scenarios.model import ScenarioError

_GLUED = re.compile(r"^\s*([+-]?\d+(?:\.\d+)?)([+-]\d+(?:\.\d+)?)\s*$")
#: a number written with a decimal comma (``40,7128``), as spreadsheets in much of Europe
#: save it in a file delimited by ``;`` or tabs
_DECIMAL_COMMA = re.compile(r"^\s*[+-]?\d+,\d+\s*$")


def _points(row: list[str]) -> list[str]:
    """``row`` with every decimal comma of a number a decimal point (only in a file whose
    delimiter is not the comma: there a comma inside a field cannot separate two)."""
    return [f.replace(",", ".") if _DECIMAL_COMMA.match(f) else f for f in row]


def _delimiter(line: str) -> str:
    """The delimiter of a CSV whose first line is ``line``: the sniffer's, but where it
    says comma and the line splits on ``;``, a tab or ``|`` into fields whose commas are
    all decimal commas (``40,7128;-74,0060``: a headerless European file), that one."""
    try:
        found = csv.Sniffer().sniff(line, delimiters=",;\t|").delimiter
    except csv.Error:
        found = ","
    if found == ",":
        for other in ";\t|":
            fields = line.split(other)
            if len(fields) > 1 and all(_DECIMAL_COMMA.match(f) for f in fields if "," in f):
                return other
    return found


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _open_rows(path: Path, header_row: bool | None = None
               ) -> tuple[list[str], Iterator[tuple[int, list[str]]], str]:
    """Header and ``(line, fields)`` rows of a CSV; the line is where the record starts.

    ``header_row`` None detects it: a first row of numbers only is data, and the
    columns are then named by number (``"1"``, ``"2"``, ...)."""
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
    if text.lstrip()[:1] in ("{", "["):
        raise ScenarioError(f"{source}: starts like JSON ({short(text.lstrip()[:30])}), not a CSV "
                            f"table; for GeoJSON use --format geojson (or a .geojson name)")
    delimiter = _delimiter(text[:8192].splitlines()[0])
    # strict: a quote that is never closed is an error naming its line, not one field that
    # swallows every row after it
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=delimiter, strict=True)
    header: list[str] | None = None
    header_line = 0
    first: list[str] | None = None

    def bad(err: csv.Error, line: int) -> ScenarioError:
        why = str(err)
        if "unexpected end of data" in why:
            why = "a quoted field starts here and is never closed (an unmatched \")"
        return ScenarioError(f"{source}: line {line}: not a well-formed CSV record: {why}")

    decimal_comma = delimiter != ","
    try:
        for row in reader:
            if row and any(f.strip() for f in row):
                header = [h.strip() for h in (_points(row) if decimal_comma else row)]
                header_line = reader.line_num
                break
    except csv.Error as err:
        raise bad(err, header_line + 1) from None
    if header is None:
        raise ScenarioError(f"{source}: no header row")
    if header_row is False or (header_row is None and all(
            _is_number(h) for h in header if h)):
        first, header = header, [str(i + 1) for i in range(len(header))]

    def rows() -> Iterator[tuple[int, list[str]]]:
        prev = header_line
        if first is not None:
            yield header_line, first
        while True:
            try:
                row = next(reader)
            except StopIteration:
                return
            except csv.Error as err:
                raise bad(err, prev + 1) from None
            start, prev = prev + 1, reader.line_num
            if row and any(f.strip() for f in row):
                yield start, _points(row) if decimal_comma else row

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


def read_points(path: str | Path, *, lat: str | None = None, lon: str | None = None,
                time: str | None = None, weight: str | None = None,
                detect_time: bool = True, header_row: bool | None = None) -> Points:
    """Demand events from a CSV (see the module docstring for the rules).

    ``lat``/``lon`` name the columns, else they are detected (``lat``,
    ``latitude``, ``lon``, ``lng``, ``longitude``, or a header with one of those
    words). ``time`` likewise (``time``, ``timestamp``, ``datetime``, or a header
    with one of those words) when ``detect_time``; an ambiguous time column is
    not used and a note says so. ``weight`` is used only when given; weights
    must be positive numbers. Any column may be given by its 1-based number; a
    file without a header row (detected, or ``header_row=False``) needs that.
    Raises :class:`ScenarioError` for an unreadable file, a missing column or no
    usable rows.
    """
    p = Path(path)
    header, rows, source = _open_rows(p, header_row)
    headerless = header == [str(i + 1) for i in range(len(header))]
    if headerless and (lat is None or lon is None):
        raise ScenarioError(f"{source}: no header row (its first row is {len(header)} numbers); "
                            f"name the columns by number, e.g. --lat 1 --lon 2")
    ilat, ilon = _lat_lon_columns(header, lat, lon, source, "--")
    report = ReadReport(p.name)
    itime: int | None = None
    if time is not None:
        itime = _find_column(header, time, "time", TIME_NAMES, source, "--time")
    elif detect_time and not headerless:
        try:
            itime = _find_column(header, None, "time", TIME_NAMES, source, "--time")
        except ScenarioError as err:
            report.notes.append(f"no time column used: {err.args[0].split(': ', 1)[1]}")
    iweight = (_find_column(header, weight, "weight", (), source, "--weight")
               if weight is not None else None)
    report.columns = {"lat": header[ilat], "lon": header[ilon]}
    if itime is not None:
        report.columns["time"] = header[itime]
    if iweight is not None:
        report.columns["weight"] = header[iweight]

    def event(row: list[str]) -> tuple[float, float, float, float]:
        la, lo = parse_lat_lon(row[ilat], row[ilon])
        mi = minute_of_day(row[itime]) if itime is not None else 0.0
        w = 1.0
        if iweight is not None:
            w = _number(row[iweight], "weight")
            if not w > 0:
                raise ValueError(f"weight {w:g} is not positive")
        return la, lo, mi, w

    events = parsed_rows(_sound_rows(rows, len(header), report), event, report)
    if not events:
        raise nothing_usable(source, report)
    lats, lons, mins, ws = (list(c) for c in zip(*events, strict=True))
    return Points(np.array(lats), np.array(lons),
                  np.array(mins) if itime is not None else None,
                  np.array(ws) if iweight is not None else None, None, (report,))


def _lat_lon_columns(header: list[str], lat: str | None, lon: str | None, source: str,
                     flag: str) -> tuple[int, int]:
    """The latitude and longitude columns (given, or detected by name or by their values'
    axis), or the error naming what was tried; ``flag`` prefixes the options' names."""
    found = []
    for given, role, names, axis, opt in ((lat, "latitude", LAT_NAMES, LAT_AXIS, "lat"),
                                          (lon, "longitude", LON_NAMES, LON_AXIS, "lon")):
        i = _find_column(header, given, role, names, source, flag + opt, axis)
        if i is None:
            raise not_found(source, role, flag + opt, names, axis, header)
        found.append(i)
    return found[0], found[1]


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
    ilat, ilon = _lat_lon_columns(header, lat, lon, source, "--charges-")
    iid = (_find_column(header, id_column, "station id", (), source, "id column")
           if id_column is not None else
           next((i for i, h in enumerate(header) if _norm(h) == "id"), None))
    report = ReadReport(p.name, columns={"lat": header[ilat], "lon": header[ilon]}
                        | ({"id": header[iid]} if iid is not None else {}))
    def station(row: list[str]) -> tuple[str, float, float]:
        la, lo = parse_lat_lon(row[ilat], row[ilon])
        sid = row[iid].strip() if iid is not None else str(report.rows)
        if not sid:
            raise ValueError("empty station id")
        return sid, la, lo

    found = parsed_rows(_sound_rows(rows, len(header), report), station, report)
    if not found:
        raise nothing_usable(source, report, "station rows")
    ids, lats, lons = zip(*found, strict=True)
    return Stations(tuple(ids), np.array(lats), np.array(lons), (report,))

