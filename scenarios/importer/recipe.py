"""One call from a file to a scenario: pick the reader, read, build. The command line's
``swarm scenario import`` and the Python API's ``swarm.import_points`` both use it."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from scenarios.importer.build import build_scenario
from scenarios.importer.csvfile import read_points, read_stations
from scenarios.importer.geojson import read_geojson
from scenarios.importer.records import Points
from scenarios.importer.spec import ImportResult, ImportSpec
from scenarios.importer.trajectories import Demand, read_trajectories
from scenarios.model import ScenarioError

Format = Literal["auto", "csv", "geojson", "trajectories"]
FORMATS: tuple[str, ...] = ("auto", "csv", "geojson", "trajectories")


def detect_format(path: Path) -> str:
    """``geojson`` for a ``.geojson`` / ``.json`` name or a file starting with ``{``,
    ``trajectories`` when a trajectory column is named, else ``csv``."""
    if path.suffix.lower() in (".geojson", ".json"):
        return "geojson"
    try:
        with path.open("rb") as f:
            head = f.read(64).lstrip()
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read ({err.strerror})") from None
    return "geojson" if head[:1] == b"{" else "csv"


def read_any(path: str | Path, *, fmt: Format = "auto", lat: str | None = None,
             lon: str | None = None, time: str | None = None, weight: str | None = None,
             detect_time: bool = True, header_row: bool | None = None,
             trajectory_column: str | None = None, demand: Demand = "ends",
             order: Literal["lonlat", "latlon"] = "lonlat", sample_s: float | None = None
             ) -> Points:
    """Demand events from a CSV, GeoJSON or trajectory file (``fmt`` auto: by name/content;
    a given ``trajectory_column`` means a trajectory file)."""
    p = Path(path)
    if fmt not in FORMATS:
        raise ScenarioError(f"import: format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    kind = fmt if fmt != "auto" else ("trajectories" if trajectory_column else detect_format(p))
    if kind == "geojson":
        return read_geojson(p, weight=weight, time=time)
    if kind == "trajectories":
        return read_trajectories(p, column=trajectory_column, demand=demand, order=order,
                                 time=time, sample_s=sample_s, header_row=header_row)
    return read_points(p, lat=lat, lon=lon, time=time, weight=weight, detect_time=detect_time,
                       header_row=header_row)


def import_file(path: str | Path, *, charges: str | Path | None = None,
                charges_lat: str | None = None, charges_lon: str | None = None,
                charges_id: str | None = None, seed: int = 0,
                spec: ImportSpec | None = None, **read: Any) -> ImportResult:
    """Read ``path`` (options of :func:`read_any` as keywords), optional stations from
    ``charges``, and build the scenario ``spec`` describes (default: its defaults, named
    after the file)."""
    p = Path(path)
    points = read_any(p, **read)
    stations = (read_stations(charges, lat=charges_lat, lon=charges_lon, id_column=charges_id)
                if charges is not None else None)
    if spec is None:
        spec = ImportSpec(name=p.stem, meta={"imported_from": str(p)}
                          | ({"charges_from": str(charges)} if charges else {}))
    return build_scenario(points, stations, spec, seed)
