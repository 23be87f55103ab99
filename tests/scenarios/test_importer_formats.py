"""The wider importer: GeoJSON, headerless CSV, trajectories, column names beyond
English, short error quotes, the area warning, --bbox and the antimeridian.
Every fixture is written by the test."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scenarios.importer import ImportSpec, import_file, read_any, read_geojson, read_points
from scenarios.importer.geojson import polygon_centroid
from scenarios.importer.trajectories import read_trajectories
from scenarios.model import ScenarioError, load_scenario
from tools.commands.cli import main

# a small cluster in Porto, 0.01 degree apart (about 1 km)
LAT0, LON0 = 41.15, -8.61


def _pts(n: int = 12) -> list[tuple[float, float]]:
    return [(LAT0 + 0.01 * (k % 4), LON0 + 0.01 * (k // 4)) for k in range(n)]


def _geojson(path: Path) -> Path:
    feats = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [lo, la]},
              "properties": {"damage": 1 + k % 3}} for k, (la, lo) in enumerate(_pts())]
    # a square polygon around (LAT0 + 0.015, LON0 + 0.015): its centroid is an event
    c_la, c_lo, d = LAT0 + 0.015, LON0 + 0.015, 0.002
    ring = [[c_lo - d, c_la - d], [c_lo + d, c_la - d], [c_lo + d, c_la + d],
            [c_lo - d, c_la + d], [c_lo - d, c_la - d]]
    feats.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
                  "properties": {"damage": 5}})
    feats.append({"type": "Feature", "geometry": {"type": "LineString",
                                                  "coordinates": [[0, 0], [1, 1]]},
                  "properties": {"damage": 1}})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def test_geojson_points_and_a_polygon_centroid_with_a_property_as_weight(tmp_path: Path) -> None:
    p = read_geojson(_geojson(tmp_path / "d.geojson"), weight="damage")
    assert len(p) == 13 and p.weight is not None
    assert p.weight[-1] == 5.0 and sorted(set(p.weight[:12])) == [1.0, 2.0, 3.0]
    assert p.lat[-1] == pytest.approx(LAT0 + 0.015, abs=1e-6)
    assert p.lon[-1] == pytest.approx(LON0 + 0.015, abs=1e-6)
    (report,) = p.reports
    assert report.rows == 14 and len(report.bad) == 1
    assert "LineString" in report.bad[0].reason and "feature 14" in report.bad[0].reason


def test_polygon_with_a_hole_moves_the_centroid_away_from_it() -> None:
    outer = [[0, 0], [0.02, 0], [0.02, 0.01], [0, 0.01], [0, 0]]
    hole = [[0.011, 0.001], [0.019, 0.001], [0.019, 0.009], [0.011, 0.009], [0.011, 0.001]]
    la, lo = polygon_centroid([[outer]])
    _, lo_h = polygon_centroid([[outer, hole]])
    assert lo == pytest.approx(0.01, abs=1e-6) and la == pytest.approx(0.005, abs=1e-6)
    assert lo_h < lo - 1e-3  # the hole is on the east side


def test_cli_imports_geojson_by_its_name(tmp_path: Path) -> None:
    out = tmp_path / "g.json"
    assert main(["scenario", "import", str(_geojson(tmp_path / "d.geojson")), "--weight",
                 "damage", "--tasks", "5", "--charges-k", "2", "--agents", "2,2,1",
                 "--out", str(out)]) == 0
    sc = load_scenario(out)
    assert len(sc.tasks) == 5 and max(t.weight for t in sc.tasks) >= 5.0


def test_a_headerless_file_is_read_with_columns_by_number(tmp_path: Path) -> None:
    path = tmp_path / "h.csv"
    path.write_text("".join(f"{k},{lo},{la},3\n" for k, (la, lo) in enumerate(_pts())))
    with pytest.raises(ScenarioError, match=r"no header row .*--lat 1 --lon 2"):
        read_points(path)
    p = read_points(path, lat="3", lon="2", weight="4")
    assert len(p) == 12 and p.reports[0].rows == 12  # the first row is data, not a header
    assert p.lat[0] == LAT0 and p.lon[0] == LON0 and p.weight is not None
    with pytest.raises(ScenarioError, match=r"column number 9 .* the file has 4 columns"):
        read_points(path, lat="9", lon="2")


def test_no_header_flag_reads_a_first_row_of_text_as_data_too(tmp_path: Path) -> None:
    path = tmp_path / "h.csv"
    path.write_text("".join(f"x{k},{la},{lo}\n" for k, (la, lo) in enumerate(_pts())))
    assert len(read_points(path, lat="2", lon="3", header_row=False)) == 12


def _trips(path: Path) -> Path:
    rows = ["TRIP_ID,TIMESTAMP,POLYLINE"]
    for k in range(5):
        poly = [[LON0 + 0.01 * j, LAT0 + 0.002 * k] for j in range(4)]
        rows.append(f'{k},{1_400_000_000 + 3600 * k},"{json.dumps(poly)}"')
    rows.append('9,1400000000,"[]"')
    rows.append('10,1400000000,"[[1, 2"')
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(("demand", "n", "lon"), [
    ("pickup", 5, LON0), ("dropoff", 5, LON0 + 0.03), ("ends", 10, None), ("every", 20, None)])
def test_trajectories_give_pickups_dropoffs_or_every_point(
        tmp_path: Path, demand: str, n: int, lon: float | None) -> None:
    p = read_trajectories(_trips(tmp_path / "t.csv"), demand=demand)  # type: ignore[arg-type]
    assert len(p) == n
    if lon is not None:
        assert np.allclose(p.lon, lon)
    (report,) = p.reports
    assert report.columns["trajectory"] == "POLYLINE" and len(report.bad) == 2
    assert "no GPS points" in str(report.bad[0]) and "not a JSON list" in str(report.bad[1])


def test_trajectory_point_times_follow_the_sampling_period(tmp_path: Path) -> None:
    p = read_trajectories(_trips(tmp_path / "t.csv"), demand="every", time="TIMESTAMP",
                          sample_s=60)
    assert p.minute_of_day is not None
    first = p.minute_of_day[:4]
    assert np.allclose(np.diff(first), 1.0)  # one minute between points


def test_cli_imports_trajectories(tmp_path: Path) -> None:
    out = tmp_path / "t.json"
    assert main(["scenario", "import", str(_trips(tmp_path / "t.csv")), "--trajectory-column",
                 "POLYLINE", "--demand", "dropoff", "--tasks", "3", "--charges-k", "1",
                 "--agents", "1,1,1", "--out", str(out)]) == 0
    assert load_scenario(out).meta["import"]["reads"][0]["columns"]["demand"] == "dropoff"


@pytest.mark.parametrize(("lat", "lon"), [("latitud", "longitud"), ("Breite", "Länge"),
                                          ("LATITUDINE", "longitudine"), ("y", "x"),
                                          ("pickup_lat", "pickup_lng")])
def test_column_names_beyond_english_are_detected(tmp_path: Path, lat: str, lon: str) -> None:
    path = tmp_path / "p.csv"
    path.write_text(f"id,{lat},{lon}\n" + "".join(f"{k},{la},{lo}\n"
                                                 for k, (la, lo) in enumerate(_pts())))
    p = read_points(path)
    assert p.reports[0].columns == {"lat": lat, "lon": lon}


def test_no_latitude_column_lists_what_was_tried(tmp_path: Path) -> None:
    path = tmp_path / "p.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ScenarioError) as err:
        read_points(path)
    msg = str(err.value)
    assert "found no latitude column" in msg and "latitud" in msg and "breite" in msg
    assert "columns are: 1='a', 2='b'" in msg


def test_a_bad_file_is_quoted_by_a_short_prefix_only(tmp_path: Path) -> None:
    big = tmp_path / "big.csv"  # GeoJSON under a .csv name: 100 KB on its first line
    big.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [1.0, 2.0]},
         "properties": {"k": "v" * 50}} for _ in range(1000)]}))
    with pytest.raises(ScenarioError) as err:
        read_points(big)
    assert len(str(err.value)) < 300 + len(str(big))
    assert "--format geojson" in str(err.value)
    assert read_any(big, fmt="geojson").reports[0].rows == 1000
    wide = tmp_path / "wide.csv"  # a header of one enormous field
    wide.write_text("q" * 50_000 + "\n1\n")
    with pytest.raises(ScenarioError) as err2:
        read_points(wide)
    assert len(str(err2.value)) < 1200 + len(str(wide))


def _wide_area(path: Path) -> Path:
    # events 5 degrees apart: an area of hundreds of km
    path.write_text("lat,lon\n" + "".join(f"{40 + 5 * (k % 2) + 0.001 * k},{-5 + 5 * (k // 2)}\n"
                                           for k in range(6)))
    return path


def test_an_area_no_agent_could_cross_gives_a_warning_suggesting_bbox(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "w.json"
    assert main(["scenario", "import", str(_wide_area(tmp_path / "w.csv")), "--tasks", "3",
                 "--charges-k", "1", "--agents", "1,1,1", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: the area is" in err and "--bbox" in err and "--cell-km" in err
    assert load_scenario(out).meta["import"]["warnings"]
    small = import_file(tmp_path / "w.csv", spec=ImportSpec(tasks=1, charges=1, agents=(1, 1, 1),
                                                           box=(39.9, -5.1, 40.1, -4.9)))
    assert "warnings" not in small.summary  # --bbox cropped it to a reachable area


def test_points_across_the_antimeridian_make_a_small_area(tmp_path: Path) -> None:
    path = tmp_path / "fiji.csv"
    lons = [179.95, 179.98, -179.99, -179.96, 179.97, -179.97]
    path.write_text("lat,lon\n" + "".join(f"{-17.0 + 0.01 * k},{lo}\n" for k, lo in enumerate(lons)))
    res = import_file(path, spec=ImportSpec(tasks=3, charges=1, agents=(1, 1, 1)))
    sc = res.scenario
    assert sc.width < 15 and sc.height < 10  # km, not the 40,000 km the long way round
    assert "warnings" not in res.summary
    boxed = import_file(path, spec=ImportSpec(tasks=3, charges=1, agents=(1, 1, 1),
                                              box=(-17.1, 179.9, -16.9, -179.9)))
    assert boxed.summary["events_in_area"] == 6 and boxed.scenario.width < 25
