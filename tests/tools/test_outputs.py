"""What a run and an experiment leave behind: a versioned result document with its
schema, a trajectory that names its values, and experiments that report failed runs
before drawing and skip panels whose data cannot be had."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tools.commands.cli import main
from tools.outputs.result_schema import RESULT_SCHEMA_VERSION, STATUS_NAMES, RunResult


@pytest.fixture
def run_dir(finished_run: Path) -> Path:
    return finished_run


def test_result_json_is_versioned_and_valid_against_its_schema(
        run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc = json.loads((run_dir / "result.json").read_text())
    assert doc["schema_version"] == RESULT_SCHEMA_VERSION
    res = RunResult.model_validate(doc)
    done = [tid for _, tid in res.task_completions]
    assert sorted(done) == sorted(res.tasks_done_ids)  # which task was done when
    assert [t for t, _ in res.task_completions] == res.task_completion_times_min
    assert main(["schema", "result"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["$id"] == f"swarm-result-v{RESULT_SCHEMA_VERSION}"
    assert {"schema_version", "completion_rate", "epochs", "task_completions"} <= set(
        schema["properties"])
    assert set(schema["required"]) <= set(doc)


def test_trajectory_csv_names_kinds_statuses_and_online(
        run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with (run_dir / "trajectory.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["kind"] for r in rows} == {"uav", "worker", "vehicle"}
    assert {r["online"] for r in rows} == {"true", "false"}
    assert {r["status"] for r in rows} <= set(STATUS_NAMES.values())
    assert "moving" in {r["status"] for r in rows}
    assert main(["schema", "trajectory"]) == 0
    described = json.loads(capsys.readouterr().out)["columns"]["status"]
    assert described["enum"] == list(STATUS_NAMES.values())


def test_experiment_skips_a_panel_without_data_and_exits_nonzero_on_a_failed_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("SWARM_DATA_DIR", str(tmp_path / "nothing-here"))
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    rc = main(["experiment", "paln-vs-raln", "--scenarios", f"bicycle,random_10,{broken}",
               "--seeds", "0", "--limit-time", "10", "--jobs", "1", "--quiet", "--out",
               str(tmp_path / "e")])
    out = capsys.readouterr()
    assert rc == 1
    assert "skipped panel paln-vs-raln/bicycle: needs" in out.err
    assert f"failed: hoas-raln on {broken}" in out.err and "not valid JSON" in out.err
    assert "2 run(s) failed, 1 panel(s) skipped" in out.err
    # the figure is still drawn from the runs that worked, after the failures were said
    assert (tmp_path / "e" / "paln-vs-raln" / "paln-vs-raln.png").is_file()
    assert "wrote" in out.out
