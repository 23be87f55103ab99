"""Real-world scenarios: thin recipes over :mod:`scenarios.importer`, one per data set.

``bicycle``, ``taxi`` and ``ridehail`` stand in for the paper's BicycleOrder,
TaxiTrajectories and DidiOrders (Table 1); ``napa`` is a real disaster layer.
They read the public files shipped in ``scenarios/data/real`` as they are (see
its ``PROVENANCE.md``; :mod:`scenarios.datafiles`), or those in the folder named
by the environment variable ``SWARM_DATA_DIR``. Every choice made where the data
differ from the paper is recorded in ``scenario.meta`` and in docs/scenarios.md.
"""

from __future__ import annotations

import xml.parsers.expat
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

# DATA_ENV and data_dir are re-exported: callers and tests name them from here
from scenarios.datafiles import BUILDER_FILES, data_files
from scenarios.datafiles import BUILDER_NAMES as BUILDER_NAMES
from scenarios.datafiles import DATA_ENV as DATA_ENV
from scenarios.datafiles import data_dir as data_dir
from scenarios.importer import (
    ImportResult,
    ImportSpec,
    Points,
    ReadReport,
    Stations,
    build_scenario,
    nothing_usable,
    parse_lat_lon,
    parsed_rows,
    read_points,
    read_stations,
    read_trajectories,
)
from scenarios.model import ScenarioError

#: Sampling period of the Porto GPS traces (ECML/PKDD 2015 challenge description).
PORTO_SAMPLE_S = 15.0

#: Epicentre of the 2014-08-24 M6.0 South Napa earthquake (USGS ComCat, event nc72282711).
NAPA_EPICENTRE = (38.2152, -122.3123)

#: The online time of Table 1 is a lower bound (">70 min"); agents draw theirs
#: from ``[T, ONLINE_STRETCH * T]`` so they are online "more than T" while the
#: whole window still fits in the 240-minute span with room for start times.
ONLINE_STRETCH = 1.5


@dataclass(frozen=True)
class PaperRow:
    """A row of the paper's Table 1 (area in cells of 1 km; agents = workers, UAVs, vehicles)."""

    data: str
    area: tuple[int, int]
    tasks: int
    charges: int
    online_min: float
    agents: tuple[int, int, int]
    task_cost: float = 3.0
    charge_rate: float = 10.0


TABLE_1_REAL: dict[str, PaperRow] = {
    "bicycle": PaperRow("BicycleOrder", (25, 16), 99, 30, 70.0, (54, 17, 34)),
    "taxi": PaperRow("TaxiTrajectories", (30, 30), 102, 60, 90.0, (76, 32, 40)),
    "ridehail": PaperRow("DidiOrders", (10, 9), 34, 10, 50.0, (34, 18, 24)),
    # not in the paper: sized as Random_1, the default scenario, so the two compare directly
    "napa": PaperRow("Random_1 (sizes only)", (30, 30), 80, 20, 60.0, (50, 30, 20)),
}

FILES = BUILDER_FILES  # the data files of each builder (named in scenarios.datafiles)


def _files(name: str, folder: Path | None) -> list[Path]:
    try:
        return data_files(FILES[name], folder)
    except ScenarioError as err:
        raise ScenarioError(f"scenario {name!r} {err}") from None


def _spec(name: str, seed: int, row: PaperRow, **changes: Any) -> ImportSpec:
    base: dict[str, Any] = {
        "name": f"{name}-s{seed}", "tasks": row.tasks, "charges": row.charges, "agents": row.agents,
        "online_min": row.online_min, "online_max": ONLINE_STRETCH * row.online_min,
        "task_cost": row.task_cost, "charge_rate": row.charge_rate,
    }
    base.update(changes)
    meta = {"builder": name, "stands_in_for": row.data,
            "table_1": asdict(row) | {"area": f"{row.area[0]}x{row.area[1]}"},
            "source_files": list(FILES[name])} | base.pop("meta", {})
    return ImportSpec(**base, meta=meta)


# --------------------------------------------------------------------------- bicycle

#: Jersey City (the Citi Bike JC system): the trips file also holds two Manhattan
#: stations (479, 501) reached by a few trips; the box leaves them out.
JERSEY_CITY_BOX = (40.69, -74.11, 40.76, -74.02)


def bicycle(seed: int, folder: Path | None = None) -> ImportResult:
    """BicycleOrder stand-in: both ends of every Citi Bike Jersey City trip are demand.

    Trip ends sit at 35 station coordinates inside Jersey City, which fill only
    22 cells of 1 km; Table 1 asks for 99 tasks. Cells of 0.25 km give each
    station its own cell, so every station with demand is a task point (35, the
    most the data allow without inventing points). Stations are the charge
    points (the 30 with the largest catchment of trip ends).
    """
    (trips,) = _files("bicycle", folder)
    row = TABLE_1_REAL["bicycle"]
    ends = Points.concat([
        read_points(trips, lat="Start Station Latitude", lon="Start Station Longitude",
                    time="Start Time"),
        read_points(trips, lat="End Station Latitude", lon="End Station Longitude",
                    time="Stop Time"),
    ])
    stations = Stations.union([
        read_stations(trips, lat="Start Station Latitude", lon="Start Station Longitude",
                      id_column="Start Station ID"),
        read_stations(trips, lat="End Station Latitude", lon="End Station Longitude",
                      id_column="End Station ID"),
    ])
    spec = _spec("bicycle", seed, row, cell_km=0.25, meta={"choices": [
                     "demand = both ends (start and stop) of every trip, at the stations' positions",
                     "area = extent of the trip ends inside Jersey City (box "
                     f"{JERSEY_CITY_BOX}); 2 Manhattan stations are outside it",
                     "cells of 0.25 km so that each station is its own cell: tasks = every "
                     "station with demand (fewer than Table 1's 99; no point is invented)",
                     "charge points = the stations with the largest catchment of trip ends",
                 ]})
    # the box says which events count; the area is then the extent of those events
    # (an importer box would make the area the whole box, mostly water and Manhattan)
    return build_scenario(_in_box(ends, JERSEY_CITY_BOX), stations, spec, seed)


def _in_box(p: Points, box: tuple[float, float, float, float]) -> Points:
    s, w, n, e = box
    m = (p.lat >= s) & (p.lat <= n) & (p.lon >= w) & (p.lon <= e)
    dropped = int((~m).sum())
    reports = p.reports
    if dropped:
        reports = (*reports[:-1], _with_note(reports[-1], f"{dropped} events outside the box {box} "
                                                          "(all reads) not used"))

    def sel(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[m]

    return Points(p.lat[m], p.lon[m], sel(p.minute_of_day), sel(p.weight), sel(p.presence), reports)


def _with_note(r: ReadReport, note: str) -> ReadReport:
    return ReadReport(r.source, r.rows, r.used, r.bad, r.recovered, [*r.notes, note], r.columns)


# --------------------------------------------------------------------------- taxi


def read_porto_trips(path: Path) -> Points:
    """Pickups and drop-offs of the Porto trips: first and last GPS point of each POLYLINE.

    POLYLINE is a JSON list of ``[lon, lat]`` sampled every 15 s from TIMESTAMP
    (Unix seconds); the drop-off time is ``TIMESTAMP + 15 s * (points - 1)``.
    A trip with no points, a broken POLYLINE or MISSING_DATA true (its last
    point is not its drop-off) is a bad row. The generic trajectory reader does the
    reading; the report names the columns as this builder uses them.
    """
    points = read_trajectories(path, column="POLYLINE", demand="ends", order="lonlat",
                               time="TIMESTAMP", sample_s=PORTO_SAMPLE_S, header_row=True,
                               incomplete="MISSING_DATA")
    (report,) = points.reports
    report.columns = {"lat/lon": "POLYLINE", "time": "TIMESTAMP"}
    return points


def taxi(seed: int, folder: Path | None = None) -> ImportResult:
    """TaxiTrajectories stand-in: Porto taxi pickups and drop-offs; taxi stands charge."""
    trips, stands = _files("taxi", folder)
    row = TABLE_1_REAL["taxi"]
    spec = _spec("taxi", seed, row, window_km=(30.0, 30.0), meta={"choices": [
        "demand = pickup and drop-off (first and last GPS point) of each of the 999 trips",
        "area = the 30 x 30 km window of Table 1 holding the most demand "
        "(the data's extent fits in it, so it is centred on the data)",
        "times: Unix seconds folded to UTC time of day (Porto was UTC+1 then)",
        "charge points = the taxi stands with the largest catchment of demand; the stand "
        "row with a missing comma is recovered (reported in meta.import.reads)",
    ]})
    return build_scenario(read_porto_trips(trips), read_stations(stands), spec, seed)


# --------------------------------------------------------------------------- ridehail


def ridehail(seed: int, folder: Path | None = None) -> ImportResult:
    """DidiOrders stand-in: New York Uber pickups in the 10 x 9 km window that holds the most."""
    (pickups,) = _files("ridehail", folder)
    row = TABLE_1_REAL["ridehail"]
    spec = _spec("ridehail", seed, row, window_km=(10.0, 9.0), meta={"choices": [
        "demand = Uber pickups, 1-6 April 2014",
        "area = the 10 x 9 km window (Table 1's DidiOrders size) holding the most pickups, "
        "searched on a 1 km grid of offsets",
        "charge points: the data have no depot positions (Base is a company code), so the "
        "importer's rule applies: weighted k-means of the pickups, snapped to a pickup",
    ]})
    return build_scenario(read_points(pickups, lat="Lat", lon="Lon", time="Date/Time"), None,
                          spec, seed)


# --------------------------------------------------------------------------- napa


def read_dyfi(path: Path) -> Points:
    """USGS "Did You Feel It?" cells: position, intensity (weight) and responses (presence)."""
    report = ReadReport(path.name, columns={"lat": "lat", "lon": "lon", "weight": "intensity",
                                            "presence": "nresp"})
    stations: list[tuple[int, dict[str, str]]] = []
    parser = xml.parsers.expat.ParserCreate()

    def start(tag: str, attrs: dict[str, str]) -> None:
        if tag == "station":
            report.rows += 1
            stations.append((parser.CurrentLineNumber, dict(attrs)))

    def cell(attrs: dict[str, str]) -> tuple[float, float, float, float]:
        la, lo = parse_lat_lon(attrs.get("lat", ""), attrs.get("lon", ""))
        mmi = float(attrs.get("intensity", "nan"))
        if not 1.0 <= mmi <= 12.0:
            raise ValueError(f"intensity {attrs.get('intensity')!r} is not in [1, 12]")
        nresp = float(attrs.get("nresp", "1"))
        if not nresp > 0:
            raise ValueError(f"nresp {attrs.get('nresp')!r} is not positive")
        return la, lo, mmi, nresp

    parser.StartElementHandler = start
    try:
        with path.open("rb") as f:
            parser.ParseFile(f)
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read ({err.strerror})") from None
    except xml.parsers.expat.ExpatError as err:
        raise ScenarioError(f"{path}: not well-formed XML ({err})") from None
    cells = parsed_rows(stations, cell, report)
    if not cells:
        raise nothing_usable(str(path), report, "<station> elements", "found")
    lats, lons, ws, ns = (list(c) for c in zip(*cells, strict=True))
    return Points(np.array(lats), np.array(lons), None, np.array(ws), np.array(ns), (report,))


def napa(seed: int, folder: Path | None = None) -> ImportResult:
    """2014 South Napa earthquake: tasks where shaking was strongest, weighted by intensity."""
    (dyfi,) = _files("napa", folder)
    row = TABLE_1_REAL["napa"]
    spec = _spec("napa", seed, row, window_km=(30.0, 30.0), centre=NAPA_EPICENTRE,
                 crs="EPSG:32610", weight_agg="max", meta={"choices": [
                     "sizes of Random_1 (the paper has no disaster instance)",
                     f"area = 30 x 30 km centred on the epicentre {NAPA_EPICENTRE}, on the "
                     "UTM 10N km grid the DYFI cells use, so one DYFI cell = one scenario cell",
                     "tasks = the 80 cells of strongest intensity; task weight = intensity (MMI)",
                     "charge points: no depot data, so the importer's rule: intensity-weighted "
                     "k-means of the cells, snapped to a cell (depots sit where the damage is)",
                     "agent starts: cells drawn in proportion to their number of citizen "
                     "reports (where people are); online windows uniform (no time data)",
                 ]})
    return build_scenario(read_dyfi(dyfi), None, spec, seed)


BUILDERS: dict[str, Callable[[int, Path | None], ImportResult]] = {
    "bicycle": bicycle, "taxi": taxi, "ridehail": ridehail, "napa": napa,
}
if tuple(BUILDERS) != BUILDER_NAMES:  # (one list of names: the data files', in this order)
    raise ImportError(f"scenarios.builders: builders {tuple(BUILDERS)} are not the ones "
                      f"scenarios.datafiles names, {BUILDER_NAMES}")


def build(name: str, seed: int = 0, folder: Path | None = None) -> ImportResult:
    """Build the real-world scenario ``name`` (``bicycle``, ``taxi``, ``ridehail``, ``napa``)."""
    if not isinstance(name, str):
        raise ScenarioError(f"a builder is a name ({', '.join(BUILDER_NAMES)}), got "
                            f"{type(name).__name__} {name!r:.40}")
    key = name.lower()
    if key not in BUILDERS:
        raise ScenarioError(f"unknown scenario builder {name!r}; valid: {', '.join(BUILDER_NAMES)}")
    if seed < 0:
        raise ScenarioError(f"scenario seed must be >= 0, got {seed}")
    return BUILDERS[key](seed, folder)
