"""A run folder is one run: its files are written as a set, a failed write (a full disk)
leaves the earlier run whole, and every reader refuses a mixed, truncated or foreign
folder with one line naming the file (never a traceback, never a silent empty figure)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from scenarios.model import ScenarioError
from tests.helpers import REPO_ROOT, swarm_here
from tools.outputs.runfolder import check_run_folder
from tools.runs.single import RunSpec, run_once, write_results

ROOT = REPO_ROOT


def _swarm(*args: str) -> subprocess.CompletedProcess[str]:
    return swarm_here(*args)


@pytest.fixture(scope="module")
def runs() -> dict[str, dict[str, object]]:
    return {"short": run_once(RunSpec(scenario="random_10", seed=1, limit_time=20.0)),
            "long": run_once(RunSpec(scenario="random_10", seed=2, limit_time=150.0))}


def test_a_written_run_names_its_files_and_reads_back(tmp_path: Path,
                                                      runs: dict[str, dict[str, object]]) -> None:
    write_results(runs["short"], tmp_path)
    doc = check_run_folder(tmp_path)
    assert set(doc["files"]) == {"trajectory.csv", "scenario.json", "channel.json"}
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_a_folder_mixing_two_runs_is_refused_naming_the_file(
        tmp_path: Path, runs: dict[str, dict[str, object]]) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    write_results(runs["short"], a)
    write_results(runs["long"], b)
    shutil.copyfile(b / "trajectory.csv", a / "trajectory.csv")  # what a kill could leave
    with pytest.raises(ScenarioError, match=r"trajectory.csv: not the file written with"):
        check_run_folder(a)
    for cmd in (["view", str(a), "--out", str(tmp_path / "r.html")],
                ["plot", "trajectory", str(a), "--out", str(tmp_path / "t.png")]):
        p = _swarm(*cmd)
        assert p.returncode == 2, p.stderr
        assert p.stderr.strip().count("\n") == 0 and "Traceback" not in p.stderr
        assert f"{a / 'trajectory.csv'}: not the file written with" in p.stderr


def test_a_truncated_trajectory_is_refused_naming_the_file(
        tmp_path: Path, runs: dict[str, dict[str, object]]) -> None:
    write_results(runs["short"], tmp_path)
    t = tmp_path / "trajectory.csv"
    t.write_bytes(t.read_bytes()[: t.stat().st_size // 2])  # cut mid-row
    for cmd in (["view", str(tmp_path), "--out", str(tmp_path / "r.html")],
                ["plot", "trajectory", str(tmp_path), "--out", str(tmp_path / "t.png")]):
        p = _swarm(*cmd)
        assert p.returncode == 2 and f"{t}:" in p.stderr and "Traceback" not in p.stderr, (
            p.stderr)
    # a folder whose result names no checksums checks nothing: refused as such
    doc = json.loads((tmp_path / "result.json").read_text())
    del doc["files"]
    (tmp_path / "result.json").write_text(json.dumps(doc))
    with pytest.raises(ScenarioError, match=r"result.json: holds no checksum of trajectory"):
        check_run_folder(tmp_path)


def test_an_empty_result_document_is_refused_naming_the_file_and_field(
        tmp_path: Path, runs: dict[str, dict[str, object]]) -> None:
    write_results(runs["short"], tmp_path)
    (tmp_path / "result.json").write_text("{}")
    p = _swarm("view", str(tmp_path), "--out", str(tmp_path / "r.html"))
    assert p.returncode == 2
    assert f"{tmp_path / 'result.json'}: not a result document: " in p.stderr, p.stderr


def test_a_runs_table_cut_mid_row_is_refused_naming_the_file_and_line(tmp_path: Path) -> None:
    p = _swarm("compare", "--algos", "greedy", "--scenarios", "random_10", "--seeds", "0-1",
               "--limit-time", "20", "--jobs", "1", "--quiet", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    runs = tmp_path / "runs.csv"
    data = runs.read_text()
    runs.write_text(data[: data.rindex(",", 0, len(data) - 5)])  # the last row cut
    p = _swarm("report", str(tmp_path))
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert f"swarm: error: {runs}: cut short (line 3 does not end)" in p.stderr


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A tmpfs of 128 KiB: a real full disk (needs root and mount). The short run takes
    about 45 KiB of it, the long one 130 KiB more."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("needs root and mount(8) for a small tmpfs")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=128k", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_a_full_disk_leaves_the_earlier_run_whole(small_disk: Path,
                                                  runs: dict[str, dict[str, object]]) -> None:
    out = small_disk / "run"
    write_results(runs["short"], out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(OSError) as err:  # the long run's files do not fit beside it
        write_results(runs["long"], out)
    assert err.value.strerror == os.strerror(28) and err.value.filename, err.value
    assert Path(err.value.filename).parent == out  # the error names the file
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # whole, no .tmp
    assert check_run_folder(out)["schedule_digest"] == runs["short"]["schedule_digest"]
