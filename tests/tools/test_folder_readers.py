"""Every reader of a run or grid folder says what is wrong with it in one line naming the
file, and never counts what is not one whole run: a result that is not a result document
(``{}``, ``[]``, ``null``), a file in another encoding, a result that names no checksums,
a ``runs.csv`` cut short, an interrupted run among finished ones."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from tests.helpers import swarm_here
from tools.runs.single import RunSpec, run_once, write_results


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run") / "r"
    write_results(run_once(RunSpec(scenario="random_10", limit_time=15.0)), out)
    return out


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _one_line(args: list[str], text: str) -> None:
    p = swarm_here(*args)
    assert p.returncode == 2, (args, p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and p.stderr.strip().count("\n") == 0, (args, p.stderr)
    assert text in p.stderr, (args, p.stderr)


def _readers(folder: Path, tmp: Path) -> list[list[str]]:
    return [["view", str(folder), "--out", str(tmp / "v.html")],
            ["plot", "trajectory", str(folder), "--out", str(tmp / "t.png")],
            ["plot", "completion", str(folder), "--out", str(tmp / "c.png")],
            ["run", "random_10", "--transport", "memory", "--limit-time", "15", "--quiet",
             "--out", str(folder), "--resume"]]


@pytest.mark.parametrize("content", ["{}", "[]", "null", '"text"', "3"])
def test_a_result_that_is_not_a_result_document_is_one_line_in_every_reader(
        run_dir: Path, tmp_path: Path, content: str) -> None:
    folder = _copy(run_dir, tmp_path / "f")
    (folder / "result.json").write_text(content)
    for args in _readers(folder, tmp_path):
        _one_line(args, f"{folder / 'result.json'}: ")


@pytest.mark.parametrize("name", ["result.json", "scenario.json"])
def test_a_utf16_file_is_named_with_its_encoding(run_dir: Path, tmp_path: Path,
                                                  name: str) -> None:
    folder = _copy(run_dir, tmp_path / "f")
    (folder / name).write_bytes((run_dir / name).read_text().encode("utf-16"))
    if name != "result.json":  # its checksum in the result too: the folder is consistent
        doc = json.loads((folder / "result.json").read_text())
        doc["files"][name] = hashlib.sha256((folder / name).read_bytes()).hexdigest()
        (folder / "result.json").write_text(json.dumps(doc))
    for args in _readers(folder, tmp_path)[:2]:
        _one_line(args, f"{folder / name}: UTF-16 text; save it as UTF-8")
    if name == "result.json":
        _one_line(_readers(folder, tmp_path)[3], f"{folder / name}: UTF-16 text")


def test_a_utf16_negotiation_record_is_named_with_its_encoding(run_dir: Path,
                                                                tmp_path: Path) -> None:
    folder = _copy(run_dir, tmp_path / "f")
    assert swarm_here("view", str(folder), "--negotiation").returncode == 0
    rec = folder / "negotiation.json"
    rec.write_bytes(rec.read_text().encode("utf-16"))
    _one_line(["view", str(folder)], f"{rec}: ")


def test_a_result_without_the_checksums_of_its_files_is_refused(run_dir: Path,
                                                                 tmp_path: Path) -> None:
    """Without ``files`` nothing tells one run's folder from a mix of two: refused."""
    folder = _copy(run_dir, tmp_path / "f")
    doc = json.loads((folder / "result.json").read_text())
    del doc["files"]
    (folder / "result.json").write_text(json.dumps(doc))
    for args in _readers(folder, tmp_path)[:2]:
        _one_line(args, f"{folder / 'result.json'}: holds no checksum of ")


def _grid(out: Path, seeds: str = "0-1") -> None:
    p = swarm_here("compare", "--algos", "greedy", "--scenarios", "random_10", "--seeds",
                   seeds, "--limit-time", "15", "--jobs", "1", "--quiet", "--bound", "off",
                   "--out", str(out))
    assert p.returncode == 0, p.stderr


def test_a_compare_into_a_folder_whose_runs_table_is_cut_stops_before_running(
        tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    _grid(out)
    table = out / "runs.csv"
    text = table.read_text()
    table.write_text(text[: text.rindex(",", 0, len(text) - 40)])  # cut inside the last row
    before = sorted(p.name for p in out.rglob("*"))
    p = swarm_here("compare", "--algos", "greedy,kwta", "--scenarios", "random_10",
                   "--seeds", "0-1", "--limit-time", "15", "--jobs", "1", "--quiet",
                   "--bound", "off", "--out", str(out))
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert f"swarm: error: {table}: cut short" in p.stderr and "move runs.csv away" in p.stderr
    assert sorted(p.name for p in out.rglob("*")) == before  # nothing ran, nothing written
    _one_line(["report", str(out)], f"{table}: cut short")


def test_an_interrupted_run_in_a_grid_folder_is_not_counted_as_a_whole_run(
        tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    _grid(out)
    res = sorted(out.rglob("result.json"))
    assert len(res) == 2
    doc = json.loads(res[0].read_text())
    doc.update(status="interrupted", epochs_done=1)
    res[0].write_text(json.dumps(doc))
    p = swarm_here("plot", "completion", str(out), "--out", str(tmp_path / "c.png"))
    assert p.returncode == 0, p.stderr
    assert "warning: left out 1 interrupted run(s)" in p.stderr and str(res[0]) in p.stderr
    from tools.outputs.result_figures import collect_results

    got = collect_results([out])
    assert [d["status"] for d in got] == ["complete"]
    # a run folder given by itself is drawn as it is: it is what was asked for
    assert [d["status"] for d in collect_results([res[0].parent])] == ["interrupted"]
