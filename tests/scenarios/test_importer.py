"""The importer on small synthetic CSVs written into tmp_path (no real data needed)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from scenarios.geo import LocalProjection, geodesic_km
from scenarios.importer import (
    ImportSpec,
    Points,
    build_scenario,
    minute_of_day,
    read_points,
    read_stations,
)
from scenarios.model import (
    ChargePoint,
    Scenario,
    ScenarioError,
    TaskPoint,
    Uav,
    Worker,
    load_scenario,
    save_scenario,
)
from tools.commands.cli import main
from tools.runs.single import RunSpec, run_once


def _csv(path: Path, text: str) -> Path:
    path.write_text(text.lstrip("\n"), encoding="utf-8")
    return path


def _dist(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


# --------------------------------------------------------------------------- projection

# Lengths of one degree on the WGS84 ellipsoid (standard geodesy tables, km).
@pytest.mark.parametrize(("lat", "dlat", "dlon", "km_per_degree"), [
    (45.0, 0.1, 0.0, 111.132),   # a degree of latitude at 45 deg
    (0.0, 0.1, 0.0, 110.574),    # ... at the equator
    (0.0, 0.0, 0.1, 111.320),    # a degree of longitude at the equator
    (45.0, 0.0, 0.1, 78.847),    # ... at 45 deg
    (60.0, 0.0, 0.1, 55.800),    # ... at 60 deg (degrees-as-km would be 2x off here)
])
def test_projected_distance_matches_known_length_of_a_degree(
        lat: float, dlat: float, dlon: float, km_per_degree: float) -> None:
    proj = LocalProjection.centred(lat, 10.0)
    x, y = proj.forward([lat - dlat / 2, lat + dlat / 2], [10.0 - dlon / 2, 10.0 + dlon / 2])
    got = math.hypot(x[1] - x[0], y[1] - y[0])
    want = km_per_degree * (dlat + dlon)
    assert got == pytest.approx(want, rel=0.005)


@pytest.mark.parametrize(("a", "b"), [
    ((40.70, -74.05), (40.80, -73.90)),  # a 17 km diagonal across Manhattan
    ((41.00, -8.80), (41.30, -8.40)),    # 48 km across Porto, ends 20+ km from the centre
])
def test_projected_distance_matches_the_ellipsoidal_geodesic(
        a: tuple[float, float], b: tuple[float, float]) -> None:
    proj = LocalProjection.centred((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
    x, y = proj.forward([a[0], b[0]], [a[1], b[1]])
    assert math.hypot(x[1] - x[0], y[1] - y[0]) == pytest.approx(geodesic_km(*a, *b), rel=0.005)


def test_projection_puts_east_on_x_north_on_y_and_inverts() -> None:
    proj = LocalProjection.centred(41.15, -8.61)
    x, y = proj.forward([41.15, 41.16, 41.15], [-8.61, -8.61, -8.60])
    assert abs(x[0]) < 1e-9 and abs(y[0]) < 1e-9
    assert y[1] > 1.0 and abs(x[1]) < 1e-6
    assert x[2] > 0.8 and abs(y[2]) < 0.01
    lat, lon = proj.inverse(x, y)
    assert np.allclose(lat, [41.15, 41.16, 41.15]) and np.allclose(lon, [-8.61, -8.61, -8.60])


def test_unknown_crs_is_a_clear_error() -> None:
    with pytest.raises(ScenarioError, match="not a known CRS"):
        LocalProjection.from_crs("EPSG:99999999")


# --------------------------------------------------------------------------- densest cells

# Four sites ~3 km apart; each site's events share one position, so each site is one cell.
SITES = {"A": (40.700, -74.000), "B": (40.727, -74.000), "C": (40.700, -73.964),
         "D": (40.727, -73.964)}


def _events(counts: dict[str, int], weights: dict[str, float] | None = None) -> str:
    lines = ["lat,lon,w"]
    for site, n in counts.items():
        la, lo = SITES[site]
        lines += [f"{la},{lo},{(weights or {}).get(site, 1.0)}"] * n
    return "\n".join(lines) + "\n"


def _task_sites(sc: Scenario, proj_sites: dict[str, tuple[float, float]]) -> list[str]:
    """Which site each task sits at (by matching distances between tasks and sites)."""
    return [min(proj_sites, key=lambda s: _dist((t.x, t.y), proj_sites[s])) for t in sc.tasks]


def _site_xy(sc: Scenario) -> dict[str, tuple[float, float]]:
    imp = sc.meta["import"]
    proj = LocalProjection.from_crs(imp["projection"])
    ox, oy = proj.forward([imp["origin_lat_lon"][0]], [imp["origin_lat_lon"][1]])
    out = {}
    for s, (la, lo) in SITES.items():
        x, y = proj.forward([la], [lo])
        out[s] = (float(x[0] - ox[0]), float(y[0] - oy[0]))
    return out


def test_tasks_are_the_k_densest_cells_in_order_of_demand(tmp_path: Path) -> None:
    pts = read_points(_csv(tmp_path / "p.csv", _events({"A": 2, "B": 7, "C": 1, "D": 4})))
    sc = build_scenario(pts, None, ImportSpec(tasks=2, charges=0, agents=(1, 1, 0))).scenario
    sites = _site_xy(sc)
    assert _task_sites(sc, sites) == ["B", "D"]
    for t, s in zip(sc.tasks, ("B", "D"), strict=True):  # at the events, not a cell corner
        assert _dist((t.x, t.y), sites[s]) < 1e-6
        assert t.weight == 1.0 and t.cost == 3.0


def test_weight_column_makes_heavier_cells_win_and_becomes_the_task_weight(tmp_path: Path) -> None:
    path = _csv(tmp_path / "p.csv", _events({"A": 2, "B": 7, "C": 1, "D": 4},
                                            {"A": 10.0, "B": 1.0, "C": 30.0, "D": 1.0}))
    pts = read_points(path, weight="w")
    sc = build_scenario(pts, None, ImportSpec(tasks=3, charges=0, agents=(1, 1, 0))).scenario
    assert _task_sites(sc, _site_xy(sc)) == ["C", "A", "B"]  # sums 30, 20, 7 (D has 4)
    assert [t.weight for t in sc.tasks] == [30.0, 20.0, 7.0]
    mx = build_scenario(pts, None, ImportSpec(tasks=2, charges=0, agents=(1, 1, 0),
                                              weight_agg="max")).scenario
    assert [t.weight for t in mx.tasks] == [30.0, 10.0]


def test_fewer_occupied_cells_than_k_gives_fewer_tasks_never_invented_ones(tmp_path: Path) -> None:
    pts = read_points(_csv(tmp_path / "p.csv", _events({"A": 3, "B": 1})))
    res = build_scenario(pts, None, ImportSpec(tasks=50, charges=0, agents=(2, 2, 0)))
    assert len(res.scenario.tasks) == 2
    assert res.summary["tasks"] == {"requested": 50, "built": 2, "demand": "count"}


# --------------------------------------------------------------------------- charge points


def test_stations_outside_the_area_are_dropped_and_the_busiest_kept(tmp_path: Path) -> None:
    pts = read_points(_csv(tmp_path / "p.csv", _events({"A": 5, "B": 1, "C": 3, "D": 1})))
    la, lo = SITES["A"]
    stations = read_stations(_csv(tmp_path / "s.csv", f"""
id,latitude,longitude
s1,{la + 0.001},{lo}
s2,{SITES["B"][0]},{SITES["B"][1]}
s3,{SITES["C"][0]},{SITES["C"][1]}
far,41.5,-73.0
"""))
    res = build_scenario(pts, stations, ImportSpec(tasks=4, charges=2, agents=(1, 1, 1)))
    assert res.summary["charges"]["inside_area"] == 3
    assert res.summary["charges"]["station_ids"] == ["s1", "s3"]  # catchments 5, 3 (s2 has 1 + D's 1)
    assert len(res.scenario.charges) == 2


def test_without_stations_charge_points_sit_on_demand_events(tmp_path: Path) -> None:
    pts = read_points(_csv(tmp_path / "p.csv", _events({"A": 5, "B": 1, "C": 3, "D": 1})))
    sc = build_scenario(pts, None, ImportSpec(tasks=4, charges=3, agents=(1, 1, 1))).scenario
    sites = _site_xy(sc)
    assert len(sc.charges) == 3
    for c in sc.charges:
        assert min(_dist((c.x, c.y), xy) for xy in sites.values()) < 1e-6
    assert len({(c.x, c.y) for c in sc.charges}) == 3


# --------------------------------------------------------------------------- bad input


def test_malformed_rows_are_reported_with_line_numbers_and_counted(tmp_path: Path) -> None:
    path = _csv(tmp_path / "p.csv", """
lat,lon,when,w
40.70,-74.00,2015-09-21 08:00:00,1
abc,-74.00,2015-09-21 08:00:00,1
40.71,-74.01
95.0,-74.00,2015-09-21 08:00:00,1

40.72,-74.02,2015-09-21 25:00:00,1
40.73,-74.03,2015-09-21 09:00:00,-2
40.74-74.04,2015-09-21 10:00:00,1
40.75,-74.05,2015-09-21 11:30:00,1
""")
    pts = read_points(path, time="when", weight="w")
    (rep,) = pts.reports
    assert [b.line for b in rep.bad] == [3, 4, 5, 7, 8]
    reasons = [b.reason for b in rep.bad]
    assert "latitude 'abc' is not a number" in reasons[0]
    assert "expected 4 fields, found 2" in reasons[1]
    assert "outside [-90, 90]" in reasons[2]
    assert "hour must be in 0..23" in reasons[3]
    assert "not positive" in reasons[4]
    assert [r.line for r in rep.recovered] == [9]
    assert rep.rows == 8 and rep.used == 3 and len(pts) == 3
    assert np.allclose(pts.lat, [40.70, 40.74, 40.75]) and np.allclose(pts.lon, [-74.0, -74.04, -74.05])
    assert np.allclose(pts.minute_of_day, [480.0, 600.0, 690.0])
    summary = build_scenario(pts, None, ImportSpec(tasks=2, charges=1, agents=(1, 1, 1))).summary
    assert summary["reads"][0]["bad"] == 5
    assert summary["reads"][0]["bad_rows"][0].startswith("line 3: ")


def test_decimal_commas_are_read_where_the_delimiter_is_not_the_comma(tmp_path: Path) -> None:
    # a European spreadsheet's CSV: ';' between fields, ',' before the decimals
    pts = read_points(_csv(tmp_path / "p.csv", "lat;lon;w\n40,7;-73,95;2,5\n40,71;-73,9;1\n"),
                      weight="w")
    assert np.allclose(pts.lat, [40.7, 40.71]) and np.allclose(pts.lon, [-73.95, -73.9])
    assert np.allclose(pts.weight, [2.5, 1.0])
    tabs = read_points(_csv(tmp_path / "t.csv", 'lat\tlon\tnote\n40,7\t-73,9\t"5,5 km, east"\n'))
    assert np.allclose(tabs.lat, [40.7]) and np.allclose(tabs.lon, [-73.9])
    # a headerless one: the first line's commas are all decimal commas, so ';' (or a tab)
    # is the delimiter, and the columns are named by number
    for sep in (";", "\t"):
        bare = read_points(_csv(tmp_path / "b.csv", f"40,7128{sep}-74,0060\n40,72{sep}-74,01\n"),
                           lat="1", lon="2")
        assert np.allclose(bare.lat, [40.7128, 40.72]) and np.allclose(bare.lon, [-74.006, -74.01])
    # a comma file with a ';' in its first line, not between decimal commas, stays one
    text = read_points(_csv(tmp_path / "s.csv", "id;name,lat,lon\na,40.7,-73.9\nb,40.8,-73.8\n"))
    assert np.allclose(text.lat, [40.7, 40.8])
    # where the comma is the delimiter, nothing changes: "40,7" is two fields
    with pytest.raises(ScenarioError, match="expected 2 fields, found 4"):
        read_points(_csv(tmp_path / "c.csv", 'lat,lon\n40,7,-73,9\n'))


def test_empty_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="empty"):
        read_points(_csv(tmp_path / "p.csv", ""))


def test_header_only_file_has_no_usable_rows(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"no usable rows \(0 data rows"):
        read_points(_csv(tmp_path / "p.csv", "lat,lon\n"))


def test_file_whose_rows_are_all_bad_names_the_first_problems(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"no usable rows \(2 data rows, 2 bad\).*line 2: latitude"):
        read_points(_csv(tmp_path / "p.csv", "lat,lon\nx,1\ny,2\n"))


def test_wrong_column_name_lists_the_columns_there_are(tmp_path: Path) -> None:
    path = _csv(tmp_path / "p.csv", "Latitude,Longitude\n40.7,-74.0\n")
    with pytest.raises(ScenarioError, match=r"no column 'lat_deg' for latitude \(--lat\); "
                                            r"columns are: 1='Latitude', 2='Longitude'"):
        read_points(path, lat="lat_deg")


def test_columns_are_detected_and_ambiguity_is_an_error(tmp_path: Path) -> None:
    ok = read_points(_csv(tmp_path / "a.csv", "Pickup Time,LATITUDE,Lng\n08:30,40.7,-74.0\n"))
    assert ok.reports[0].columns == {"lat": "LATITUDE", "lon": "Lng", "time": "Pickup Time"}
    assert ok.minute_of_day is not None and ok.minute_of_day[0] == 510.0
    path = _csv(tmp_path / "b.csv", "start lat,start lon,end lat,end lon\n1,2,3,4\n")
    with pytest.raises(ScenarioError, match="several columns could be the latitude: "
                                            "'start lat', 'end lat'; choose one with --lat"):
        read_points(path)
    nolat = _csv(tmp_path / "c.csv", "a,b\n1,2\n")
    with pytest.raises(ScenarioError, match="found no latitude"):
        read_points(nolat)


def test_cli_reports_bad_input_as_an_error_message_not_a_traceback(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _csv(tmp_path / "p.csv", "a,b\n1,2\n")
    code = main(["scenario", "import", str(path), "--lat", "nope", "--out", str(tmp_path / "o.json")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("swarm: error: ") and "no column 'nope'" in err
    assert "Traceback" not in err and not (tmp_path / "o.json").exists()


def test_a_file_whose_stem_cannot_be_a_name_says_so_and_takes_name(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the stem is the default name: one with a newline, or of 210 characters, was
    # pydantic's four-line ValidationError from inside the build
    rows = "lat,lon\n" + "".join(f"{40.70 + k * 0.001},{-74.00 + k * 0.001}\n" for k in range(30))
    for stem, why in (("a\nb", "'a\\nb' must not hold control characters (found U+000A)"),
                      ("p" * 210, "must be 1 to 200 characters, not 210")):
        path = _csv(tmp_path / f"{stem}.csv", rows)
        args = ["scenario", "import", str(path), "--tasks", "3", "--charges-k", "1",
                "--agents", "1,1,0", "--out", str(tmp_path / "o.json")]
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and err.startswith("swarm: error: import: the name '"), err
        assert why in err and err.endswith("(give one with --name)"), err
        assert not (tmp_path / "o.json").exists()
        assert main([*args, "--name", "mine"]) == 0
        assert json.loads((tmp_path / "o.json").read_text())["name"] == "mine"
        (tmp_path / "o.json").unlink()
        capsys.readouterr()


@pytest.mark.parametrize(("text", "minutes"), [
    ("2015-09-21 14:53:16", 14 * 60 + 53 + 16 / 60),
    ("2014/4/1 00:11:00", 11.0),
    ("2013-07-01T23:05:00+01:00", 23 * 60 + 5),
    ("4/30/2014 11:59:00 PM", 23 * 60 + 59),
    ("1372636858", 0 * 60 + 58 / 60 + 60 * 0),  # 2013-07-01 00:00:58 UTC
    ("07:45", 465.0),
])
def test_times_of_day_are_read_from_the_usual_layouts(text: str, minutes: float) -> None:
    assert minute_of_day(text) == pytest.approx(minutes, abs=1e-9)


# --------------------------------------------------------------------------- agents and time


def _timed(path: Path, early: int, late: int) -> Path:
    la, lo = SITES["A"]
    lb, lob = SITES["D"]
    rows = ["lat,lon,time"]
    rows += [f"{la},{lo},2015-09-21 06:{i % 60:02d}:00" for i in range(early)]
    rows += [f"{lb},{lob},2015-09-21 18:{i % 60:02d}:00" for i in range(late)]
    return _csv(path, "\n".join(rows) + "\n")


def _fraction_early(sc: Scenario, spec: ImportSpec) -> float:
    agents = sc.agents
    for a in agents:
        on = a.downtime - a.uptime
        assert spec.online_min - 1e-9 <= on <= spec.online_hi + 1e-9
        assert a.uptime >= 0 and a.downtime <= spec.span_min + 1e-9
    return sum(a.uptime / (spec.span_min - (a.downtime - a.uptime)) < 0.2 for a in agents) / len(agents)


def test_time_column_shapes_online_windows(tmp_path: Path) -> None:
    spec = ImportSpec(tasks=2, charges=1, agents=(40, 40, 20), online_min=60, online_max=90)
    morning = build_scenario(read_points(_timed(tmp_path / "m.csv", 90, 10)), None, spec).scenario
    evening = build_scenario(read_points(_timed(tmp_path / "e.csv", 10, 90)), None, spec).scenario
    untimed = build_scenario(read_points(_timed(tmp_path / "m.csv", 90, 10), detect_time=False),
                             None, spec).scenario
    assert _fraction_early(morning, spec) > 0.8  # 90 % of the demand at 06:xx: early windows
    assert _fraction_early(evening, spec) < 0.2
    assert 0.05 < _fraction_early(untimed, spec) < 0.4  # docs/spec.md's uniform rule: about 0.2
    # an agent comes online when and where its drawn event happened: early agents start at A
    sites = _site_xy(morning)
    for a in morning.agents:
        early = a.uptime / (spec.span_min - (a.downtime - a.uptime)) < 0.5
        near = min(sites, key=lambda s: _dist((a.x, a.y), sites[s]))
        assert near == ("A" if early else "D")


def test_agents_have_every_field_and_ids_unique_across_kinds(tmp_path: Path) -> None:
    pts = read_points(_csv(tmp_path / "p.csv", _events({"A": 5, "B": 3})))
    sc = build_scenario(pts, None, ImportSpec(tasks=2, charges=1, agents=(4, 3, 2))).scenario
    assert (len(sc.workers), len(sc.uavs), len(sc.vehicles)) == (4, 3, 2)
    assert sorted(a.id for a in sc.agents) == list(range(9))
    assert all(u.power == u.full_power > 0 for u in sc.uavs)
    assert all(v.charge_rate == 10.0 for v in sc.vehicles)


def test_same_seed_same_file_other_seed_other_agents(tmp_path: Path) -> None:
    path = _timed(tmp_path / "p.csv", 30, 30)
    spec = ImportSpec(tasks=2, charges=2, agents=(5, 5, 5))

    def write(seed: int, name: str) -> bytes:
        sc = build_scenario(read_points(path), None, spec, seed).scenario
        return save_scenario(sc, tmp_path / name).read_bytes()

    assert write(3, "a.json") == write(3, "b.json")
    assert write(3, "a.json") != write(4, "c.json")


def test_points_concat_refuses_mixed_columns() -> None:
    a = Points(np.array([1.0]), np.array([2.0]), np.array([3.0]))
    b = Points(np.array([1.0]), np.array([2.0]))
    with pytest.raises(ValueError, match="minute_of_day is present in some parts only"):
        Points.concat([a, b])


# --------------------------------------------------------------------------- command line


def test_cli_import_writes_a_valid_scenario_and_plot_draws_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pts = _timed(tmp_path / "p.csv", 20, 20)
    st = _csv(tmp_path / "s.csv", f"ID,Latitude,Longitude\n1,{SITES['B'][0]},{SITES['B'][1]}\n")
    out = tmp_path / "sc.json"
    assert main(["scenario", "import", str(pts), "--charges", str(st), "--tasks", "5",
                 "--agents", "3,2,1", "--online", "70,105", "--out", str(out)]) == 0
    sc = load_scenario(out)
    assert (len(sc.tasks), len(sc.charges), len(sc.workers), len(sc.uavs), len(sc.vehicles)) == (
        2, 1, 3, 2, 1)
    assert all(70 <= a.downtime - a.uptime <= 105 for a in sc.agents)
    assert "tasks 2 (asked 5)" in capsys.readouterr().err
    png = tmp_path / "sc.png"
    assert main(["scenario", "plot", str(out), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- weighted tasks


def test_weighted_completion_counts_the_weight_of_completed_tasks(tmp_path: Path) -> None:
    """One UAV-worker pair sits on a task of weight 1; a task of weight 3 is out of their range.

    (The charge point is in range: constraint 7 needs a known charge point to come back to.)"""
    common = {"radius": 1.0, "uptime": 0.0, "downtime": 200.0}
    sc = Scenario(
        name="weighted", width=10, height=10,
        uavs=[Uav(id=0, x=1, y=1, speed=1.0, full_power=30, power=30, **common)],
        workers=[Worker(id=1, x=1, y=1, speed=0.2, **common)], vehicles=[],
        tasks=[TaskPoint(id=0, x=1, y=1, cost=3, weight=1.0),
               TaskPoint(id=1, x=9, y=9, cost=3, weight=3.0)],
        charges=[ChargePoint(id=0, x=1.5, y=1)])
    path = save_scenario(sc, tmp_path / "w.json")
    res = run_once(RunSpec(scenario=str(path), algorithm="hoas-paln", limit_time=20))
    assert res["tasks_completed"] == 1
    assert res["completion_rate"] == 0.5
    assert res["weighted_completion_rate"] == pytest.approx(0.25)
    doc = json.loads(path.read_text())
    assert [t["weight"] for t in doc["tasks"]] == [1.0, 3.0]


def test_window_lands_where_demand_is_densest_and_the_projection_is_centred_there(
        tmp_path: Path) -> None:
    rows = ["lat,lon"]
    rows += [f"{40.75 + 0.001 * (i % 7)},{-73.98 + 0.001 * (i % 5)}" for i in range(60)]  # dense
    rows += [f"{42.36 + 0.01 * i},{-71.06}" for i in range(10)]  # sparse, ~300 km away
    pts = read_points(_csv(tmp_path / "p.csv", "\n".join(rows) + "\n"))
    res = build_scenario(pts, None, ImportSpec(tasks=5, charges=1, agents=(1, 1, 1),
                                               window_km=(10.0, 9.0)))
    assert (res.scenario.width, res.scenario.height) == (10.0, 9.0)
    assert res.summary["events_in_area"] == 60 and res.summary["events_outside_area"] == 10
    proj = LocalProjection.from_crs(res.summary["projection"])
    x, y = proj.forward([40.753], [-73.978])
    assert math.hypot(float(x[0]), float(y[0])) < 5.0  # centred on the window, not on the extent


# --------------------------------------------------------------------------- builders' own readers


def test_porto_reader_takes_trip_ends_and_reports_broken_trips_by_line(tmp_path: Path) -> None:
    from scenarios.builders import read_porto_trips

    path = _csv(tmp_path / "t.csv", '''
"TRIP_ID","TIMESTAMP","MISSING_DATA","POLYLINE"
"1","1372636800","False","[[-8.61,41.14],[-8.62,41.15],[-8.63,41.16]]"
"2","1372636800","False","[]"
"3","1372636800","True","[[-8.61,41.14],[-8.62,41.15]]"
"4","1372636800","False","[[-8.61,41.14"
"5","1372640400","False","[[-8.60,41.10]]"
''')
    pts = read_porto_trips(path)
    (rep,) = pts.reports
    assert [(b.line, b.reason.split(" (")[0]) for b in rep.bad] == [
        (3, "POLYLINE has no GPS points"), (4, "MISSING_DATA is True"),
        (5, "POLYLINE '[[-8.61,41.14' is not a JSON list")]
    assert np.allclose(pts.lat, [41.14, 41.16, 41.10, 41.10])  # [lon, lat] order respected
    assert np.allclose(pts.lon, [-8.61, -8.63, -8.60, -8.60])
    assert pts.minute_of_day is not None
    assert np.allclose(pts.minute_of_day, [0.0, 0.5, 60.0, 60.0])  # drop-off 2 x 15 s later


def test_dyfi_reader_takes_intensity_as_weight_and_reports_bad_cells_by_line(tmp_path: Path) -> None:
    from scenarios.builders import read_dyfi

    path = _csv(tmp_path / "d.xml", """
<shakemap-data>
  <stationlist>
    <station code="a" lat="38.30" lon="-122.30" intensity="7.5" nresp="12"/>
    <station code="b" lat="38.31" lon="-122.30" nresp="3"/>
    <station code="c" lat="38.32" lon="-122.30" intensity="4.0" nresp="3"/>
  </stationlist>
</shakemap-data>
""")
    pts = read_dyfi(path)
    (rep,) = pts.reports
    assert [b.line for b in rep.bad] == [4] and "intensity" in rep.bad[0].reason
    assert pts.weight is not None and list(pts.weight) == [7.5, 4.0]
    assert pts.presence is not None and list(pts.presence) == [12.0, 3.0]
    broken = _csv(tmp_path / "e.xml", "<shakemap-data><station lat='1'")
    with pytest.raises(ScenarioError, match="not well-formed XML"):
        read_dyfi(broken)
