"""Trajectory files: one trip per row, its path a JSON list of coordinates in a column
(a POLYLINE-style column, as in the ECML/PKDD 2015 Porto taxi data).

Each trip gives demand at its pick-up (first point), its drop-off (last point),
both ends, or every point. Points are ``[lon, lat]`` (the GeoJSON order, and
Porto's) unless ``order="latlon"``. With a start-time column and a sampling
period, every point gets its time of day (start + period x its index).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import numpy as np

from scenarios.importer.columns import TIME_NAMES, _find_column, describe_columns, short
from scenarios.importer.csvfile import _open_rows, _sound_rows
from scenarios.importer.records import BadRow, Points, ReadReport
from scenarios.importer.values import minute_of_day, parse_lat_lon
from scenarios.model import ScenarioError

Demand = Literal["pickup", "dropoff", "ends", "every"]
DEMANDS: tuple[str, ...] = ("pickup", "dropoff", "ends", "every")
#: column names taken for the path when none is given
PATH_NAMES = ("polyline", "trajectory", "path", "coordinates", "geometry", "route", "track")


def read_trajectories(path: str | Path, *, column: str | None = None, demand: Demand = "ends",
                      order: Literal["lonlat", "latlon"] = "lonlat", time: str | None = None,
                      sample_s: float | None = None, header_row: bool | None = None) -> Points:
    """Demand events from trips (see the module docstring). ``time`` names the trip's
    start-time column (e.g. Unix seconds); ``sample_s`` the seconds between points."""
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
    report = ReadReport(p.name, columns={"trajectory": header[icol], "demand": demand}
                        | ({"time": header[itime]} if itime is not None else {}))
    lats: list[float] = []
    lons: list[float] = []
    mins: list[float] = []
    for line, row in _sound_rows(rows, len(header), report):
        try:
            try:
                pts = json.loads(row[icol])
            except (json.JSONDecodeError, RecursionError):
                raise ValueError(f"{header[icol]} {short(row[icol])} is not a JSON list of "
                                 f"points") from None
            if not isinstance(pts, list) or not pts:
                raise ValueError(f"{header[icol]} has no points")
            idx = {"pickup": [0], "dropoff": [len(pts) - 1],
                   "ends": [0, len(pts) - 1], "every": list(range(len(pts)))}[demand]
            t0 = minute_of_day(row[itime]) if itime is not None else 0.0
            got = []
            for k in idx:
                pt = pts[k]
                if not (isinstance(pt, list) and len(pt) == 2):
                    raise ValueError(f"point {short(json.dumps(pt))} is not a coordinate pair")
                a, b = (pt[1], pt[0]) if order == "lonlat" else (pt[0], pt[1])
                la, lo = parse_lat_lon(str(a), str(b))
                mi = (t0 + (sample_s or 0.0) * k / 60.0) % 1440.0
                got.append((la, lo, mi))
        except ValueError as err:
            report.bad.append(BadRow(line, str(err)))
            continue
        for la, lo, mi in got:
            lats.append(la)
            lons.append(lo)
            mins.append(mi)
    report.used = report.rows - len(report.bad)
    if not lats:
        detail = f"; first problems: {'; '.join(str(b) for b in report.bad[:3])}" if report.bad else ""
        raise ScenarioError(f"{source}: no usable trips ({report.rows} rows, "
                            f"{len(report.bad)} bad){detail}")
    return Points(np.array(lats), np.array(lons), np.array(mins) if itime is not None else None,
                  None, None, (report,))
