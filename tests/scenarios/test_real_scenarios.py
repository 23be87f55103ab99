"""The real-world builders on the public data shipped in the package, and every algorithm
on what they build. The data are package data: these tests never skip."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from scenarios.builders import BUILDER_NAMES, DATA_ENV, FILES, TABLE_1_REAL, build, data_dir
from scenarios.datafiles import PROVENANCE, check_folder, packaged_dir, parse_sums
from scenarios.importer import ImportResult
from scenarios.model import Scenario, ScenarioError, save_scenario
from swarm.algorithms import registered
from tests.helpers import REPO_ROOT
from tools.commands.cli import main
from tools.runs.single import RunSpec, run_once


def test_the_shipped_data_match_their_provenance_sums() -> None:
    folder = packaged_dir()
    assert folder.is_relative_to(REPO_ROOT / "scenarios")
    sums = parse_sums((folder / PROVENANCE).read_text())
    # every file a builder reads is listed and shipped, and every listed file matches
    assert {f for files in FILES.values() for f in files} <= set(sums)
    assert check_folder(folder) == []


def test_a_damaged_copy_is_named_with_its_sha256(tmp_path: Path) -> None:
    shutil.copy(packaged_dir() / PROVENANCE, tmp_path / PROVENANCE)
    shutil.copy(packaged_dir() / "porto_taxistands.csv", tmp_path / "porto_taxistands.csv")
    assert check_folder(tmp_path, ["porto_taxistands.csv"]) == []
    with (tmp_path / "porto_taxistands.csv").open("a") as f:
        f.write("\n")
    (problem,) = check_folder(tmp_path, ["porto_taxistands.csv"])
    assert "porto_taxistands.csv: sha256" in problem and "does not match" in problem


def test_the_data_are_found_without_the_environment_variable(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(DATA_ENV, raising=False)
    assert data_dir() == packaged_dir()


@pytest.fixture(scope="module")
def built() -> dict[str, ImportResult]:
    return {name: build(name, seed=0) for name in BUILDER_NAMES}


def _sizes(sc: Scenario) -> tuple[int, int, tuple[int, int, int]]:
    return len(sc.tasks), len(sc.charges), (len(sc.workers), len(sc.uavs), len(sc.vehicles))


def _online_respects_table_1(sc: Scenario, name: str) -> None:
    t = TABLE_1_REAL[name].online_min
    for a in sc.agents:
        assert t <= a.downtime - a.uptime <= 1.5 * t + 1e-9
        assert a.uptime >= 0 and a.downtime <= 240 + 1e-9


def test_bicycle_has_a_task_per_station_with_demand_and_table_1_charges_and_agents(
        built: dict[str, ImportResult]) -> None:
    res = built["bicycle"]
    sc, s = res.scenario, res.summary
    # 35 Jersey City stations, each its own 0.25 km cell: every one is a task (not Table 1's 99)
    assert s["occupied_cells"] == 35 and s["cell_km"] == 0.25
    assert _sizes(sc) == (35, 30, (54, 17, 34))
    assert sc.width < 25 and sc.height < 16  # the data's extent, not Table 1's 25 x 16
    assert s["reads"][1]["notes"] == [
        "2 events outside the box (40.69, -74.11, 40.76, -74.02) (all reads) not used"]
    assert set(s["charges"]["station_ids"]) <= {str(i) for i in range(3183, 3226)}
    _online_respects_table_1(sc, "bicycle")


def test_taxi_recovers_the_stand_row_without_a_comma_and_matches_table_1(
        built: dict[str, ImportResult]) -> None:
    res = built["taxi"]
    sc, s = res.scenario, res.summary
    assert (sc.width, sc.height) == (30.0, 30.0)
    assert _sizes(sc) == (102, 60, (76, 32, 40))
    stands = next(r for r in s["reads"] if r["source"] == "porto_taxistands.csv")
    assert stands["used"] == 63 and stands["bad"] == 0
    assert stands["recovered"] == ["line 42: field 3 '41.163066654-8.67598304213' split into "
                                   "'41.163066654' and '-8.67598304213' (missing delimiter)"]
    trips = next(r for r in s["reads"] if r["source"] == "porto_train.1k.csv")
    assert trips["bad"] == 1 and trips["bad_rows"] == ["line 764: POLYLINE has no GPS points"]
    _online_respects_table_1(sc, "taxi")


def test_ridehail_is_the_busiest_10_by_9_km_window_in_new_york(
        built: dict[str, ImportResult]) -> None:
    res = built["ridehail"]
    sc, s = res.scenario, res.summary
    assert (sc.width, sc.height) == (10.0, 9.0)
    assert _sizes(sc) == (34, 10, (34, 18, 24))
    assert s["events_in_area"] > 0.8 * s["events"]  # Manhattan holds most of the pickups
    lat, lon = s["origin_lat_lon"]
    assert 40.6 < lat < 40.8 and -74.1 < lon < -73.9
    _online_respects_table_1(sc, "ridehail")


def test_napa_tasks_are_the_strongest_shaking_with_intensity_as_weight(
        built: dict[str, ImportResult]) -> None:
    res = built["napa"]
    sc, s = res.scenario, res.summary
    assert _sizes(sc) == (80, 20, (50, 30, 20))
    assert s["events_in_area"] == s["occupied_cells"]  # one DYFI cell per scenario cell (UTM grid)
    weights = [t.weight for t in sc.tasks]
    assert weights == sorted(weights, reverse=True)
    assert max(weights) == 8.4  # the strongest cell of the event lies in the window
    assert min(weights) >= 5.0
    assert len({t.weight for t in sc.tasks}) > 5


def test_same_seed_builds_the_same_file(tmp_path: Path) -> None:
    a = save_scenario(build("napa", 7).scenario, tmp_path / "a.json").read_bytes()
    b = save_scenario(build("napa", 7).scenario, tmp_path / "b.json").read_bytes()
    c = save_scenario(build("napa", 8).scenario, tmp_path / "c.json").read_bytes()
    assert a == b and a != c


def test_data_dir_override_points_builders_elsewhere(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(DATA_ENV, str(tmp_path))
    assert data_dir() == tmp_path
    with pytest.raises(ScenarioError, match=f"needs .*JC-201509-citibike-tripdata.csv.*{DATA_ENV}"):
        build("bicycle", 0)


def test_cli_build_then_show_prints_the_sizes_next_to_table_1(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ridehail.json"
    assert main(["scenario", "build", "ridehail", "--seed", "0", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["scenario", "show", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "tasks                              34" in shown
    assert "paper Table 1 (DidiOrders)" in shown and "agents (34, 18, 24)" in shown


@pytest.mark.slow
@pytest.mark.parametrize("algo", sorted(registered()))
@pytest.mark.parametrize("name", BUILDER_NAMES)
def test_every_algorithm_runs_on_every_built_scenario(
        name: str, algo: str, built: dict[str, ImportResult], tmp_path: Path) -> None:
    sc = built[name].scenario
    path = save_scenario(sc, tmp_path / f"{name}.json")
    # a short mission that still holds three decision epochs with agents online: fast, and
    # every algorithm really negotiates on the scenario
    first = min(a.uptime for a in sc.agents)
    limit = 5.0 * math.ceil(first / 5.0) + 15.0
    res = run_once(RunSpec(scenario=str(path), algorithm=algo, seed=0, limit_time=limit))
    assert res["tasks_total"] == len(sc.tasks)
    assert sum(e["agents"] for e in res["epochs"]) > 0  # someone actually decided
    assert 0.0 <= res["completion_rate"] <= 1.0
    assert 0.0 <= res["weighted_completion_rate"] <= 1.0
    assert res["invalid_commits"] == 0 and res["agent_errors"] == 0


def test_the_taxi_build_is_pinned() -> None:
    """The taxi builder reads Porto's POLYLINE column with the generic trajectory reader;
    the scenario it writes is byte for byte the one its own reader wrote before."""
    import hashlib

    text = build("taxi", 0).scenario.model_dump_json(indent=1) + "\n"
    assert hashlib.sha256(text.encode()).hexdigest() == (
        "05b4631f9cc784de09830b77264fd7acb5906faae037ded00432f097ffda0675")
