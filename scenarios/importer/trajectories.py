"""Trajectory files: one trip per row, its path a JSON list of coordinates in a column
(a POLYLINE-style column, as in the ECML/PKDD 2015 Porto taxi data).

Each trip gives demand at its pick-up (first point), its drop-off (last point),
both ends, or every point. Points are ``[lon, lat]`` (the GeoJSON order, and
Porto's) unless ``order="latlon"``. With a start-time column and a sampling
period, every point gets its time of day (start + period x its index). A column of
incomplete-path flags (Porto's ``MISSING_DATA``) makes each flagged trip a bad row.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Literal

import numpy as np

from scenarios.importer.columns import TIME_NAMES, _find_column, describe_columns, short
from scenarios.importer.csvfile import _open_rows, _sound_rows
from scenarios.importer.records import Points, ReadReport, nothing_usable, parsed_rows
from scenarios.importer.values import minute_of_day, parse_lat_lon
from scenarios.model import ScenarioError

Demand = Literal["pickup", "dropoff", "ends", "every"]
DEMANDS: tuple[str, ...] = ("pickup", "dropoff", "ends", "every")
#: column names taken for the path when none is given
PATH_NAMES = ("polyline", "trajectory", "path", "coordinates", "geometry", "route", "track")


def read_trajectories(path: str | Path, *, column: str | None = None, demand: Demand = "ends",
                      order: Literal["lonlat", "latlon"] = "lonlat", time: str | None = None,
                      sample_s: float | None = None, header_row: bool | None = None,
                      incomplete: str | None = None) -> Points:
    """Demand events from trips (see the module docstring). ``time`` names the trip's
    start-time column (e.g. Unix seconds); ``sample_s`` the seconds between points;
    ``incomplete`` a column whose ``true`` marks a trip whose path is incomplete (its last
    point is not its drop-off): such a trip is a bad row."""
    if demand not in DEMANDS:
        raise ScenarioError(f"trajectories: demand must be one of {', '.join(DEMANDS)}, "
                            f"got {demand!r}")
    if order not in ("lonlat", "latlon"):
        raise ScenarioError(f"trajectories: order must be lonlat or latlon, got {order!r}")
    if sample_s is not None and not sample_s > 0:
        raise ScenarioError(f"trajectories: the sampling period must be > 0 s, got {sample_s}")
    p = Path(path)
    header, rows, source = _open_rows(p, header_row)
    icol = _find_column(header, column, "trajectory", PATH_NAMES, source, "--trajectory-column")
    if icol is None:
        raise ScenarioError(f"{source}: found no trajectory column (--trajectory-column NAME or "
                            f"NUMBER); tried the names {', '.join(PATH_NAMES)}; columns are: "
                            f"{describe_columns(header)}")
    itime = _find_column(header, time, "start time", TIME_NAMES, source, "--time") if time else None
    iflag = (_find_column(header, incomplete, "incomplete-path flag", (), source, "incomplete")
             if incomplete else None)
    if incomplete and iflag is None:
        raise ScenarioError(f"{source}: no column {incomplete!r} (the incomplete-path flag); "
                            f"columns are: {describe_columns(header)}")
    report = ReadReport(p.name, columns={"trajectory": header[icol], "demand": demand}
                        | ({"time": header[itime]} if itime is not None else {}))
    def trip(row: list[str]) -> list[tuple[float, float, float]]:
        if iflag is not None and row[iflag].strip().lower() == "true":
            raise ValueError(f"{header[iflag]} is True (the last GPS point is not the drop-off)")
        try:
            pts = json.loads(row[icol])
        except json.JSONDecodeError:
            raise ValueError(f"{header[icol]} {short(row[icol])} is not a JSON list") from None
        if not isinstance(pts, list) or not pts:
            raise ValueError(f"{header[icol]} has no GPS points")
        idx = {"pickup": [0], "dropoff": [len(pts) - 1],
               "ends": [0, len(pts) - 1], "every": list(range(len(pts)))}[demand]
        at = _clock(row[itime]) if itime is not None else (None, 0.0)
        got = []
        for k in idx:
            pt = pts[k]
            if not (isinstance(pt, list) and len(pt) == 2):
                raise ValueError(f"point {short(json.dumps(pt))} is not a coordinate pair")
            a, b = (pt[1], pt[0]) if order == "lonlat" else (pt[0], pt[1])
            la, lo = parse_lat_lon(str(a), str(b))
            got.append((la, lo, _minute(at, (sample_s or 0.0) * k)))
        return got

    events = [e for t in parsed_rows(_sound_rows(rows, len(header), report), trip, report)
              for e in t]
    if not events:
        raise nothing_usable(source, report, "trips", "rows")
    lats, lons, mins = (list(c) for c in zip(*events, strict=True))
    return Points(np.array(lats), np.array(lons), np.array(mins) if itime is not None else None,
                  None, None, (report,))


def _clock(text: str) -> tuple[float | None, float]:
    """A start time as (Unix seconds, 0) when it is a number, else (None, minute of day)."""
    try:
        seconds = float(text.strip())
    except ValueError:
        return None, minute_of_day(text)
    if not math.isfinite(seconds):
        return None, minute_of_day(text)  # raises: not a time
    return seconds, 0.0


def _minute(at: tuple[float | None, float], offset_s: float) -> float:
    """The time of day, minutes, ``offset_s`` after the start ``at`` (:func:`_clock`); a
    start in seconds is offset in seconds, so that the fold into a day is exact."""
    seconds, minute = at
    if seconds is not None:
        return ((seconds + offset_s) % 86400.0) / 60.0
    return (minute + offset_s / 60.0) % 1440.0
