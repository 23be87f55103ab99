"""One run, one key: a scenario is read, resolved and hashed once, where the run is asked
for; a grid hands its workers the resolved document, never the path; so a scenario file
that changes while a grid runs cannot store a result under a key of another document,
and a grid with the changed file runs again instead of reusing the old results. Bounds
are keyed the same way: a file by its content (the shipped table keeps its names), so a
file that changes never keeps its old bound."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scenarios.generate import generate
from scenarios.model import save_scenario
from scenarios.resolve import resolve_run
from swarm.runtime.run import RunSpec
from tools.bounds.cache import bound_key, shipped_bounds
from tools.runs.compare import Cell, run_grid

ROOT = Path(__file__).resolve().parents[2]
SWARM = [sys.executable, "-m", "tools.commands.cli"]


def _results(out: Path) -> list[dict[str, object]]:
    return [json.loads(f.read_text()) | {"_dir": str(f.parent)}
            for f in sorted(out.rglob("result.json"))]


@pytest.mark.slow  # a compare of 12 runs in worker processes, the file edited meanwhile
def test_a_scenario_file_changed_during_a_compare_keys_every_result_by_what_ran(
        tmp_path: Path) -> None:
    f = save_scenario(generate("random_10", 0), tmp_path / "s.json")
    before = hashlib.sha256(resolve_run(RunSpec(scenario=str(f))).scenario_json.encode()
                            ).hexdigest()
    out = tmp_path / "cmp"
    args = ["compare", "--algos", "greedy,kwta", "--scenarios", str(f), "--seeds", "0-5",
            "--limit-time", "10", "--jobs", "2", "--quiet", "--bound", "off", "--out",
            str(out)]
    p = subprocess.Popen([*SWARM, *args], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 300
    while not list(out.rglob("result.json")):  # the first run is written: edit the file
        assert p.poll() is None and time.monotonic() < end, p.communicate()
        time.sleep(0.02)
    save_scenario(generate("random_10", 1), f)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    first = _results(out)
    assert len(first) == 12
    for r in first:  # every result is of the document it ran, and keyed by it
        ran = (Path(str(r["_dir"])) / "scenario.json").read_bytes()
        assert hashlib.sha256(ran).hexdigest() == r["params"]["scenario_digest"] == before  # type: ignore[index]
    # the changed file is another setting: nothing is reused, everything runs again
    again = subprocess.run([*SWARM, *args], cwd=ROOT, capture_output=True, text=True,
                           timeout=600)
    assert again.returncode == 0, again.stderr
    assert "12/12 runs (0 resumed)" in again.stdout, again.stdout
    after = hashlib.sha256(f.read_bytes()).hexdigest()
    assert {r["params"]["scenario_digest"] for r in _results(out)} == {after}  # type: ignore[index]


def test_a_file_is_keyed_by_its_content_in_the_bound_tables(tmp_path: Path) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    save_scenario(generate("random_10", 0), a)
    save_scenario(generate("random_10", 0), b)
    key_a = bound_key(resolve_run(RunSpec(scenario=str(a))))
    assert key_a == bound_key(resolve_run(RunSpec(scenario=str(b))))  # same content
    assert bound_key(resolve_run(RunSpec(scenario=str(a), radius=3.0))) == key_a  # no radius
    save_scenario(generate("random_10", 1), a)
    assert bound_key(resolve_run(RunSpec(scenario=str(a)))) != key_a  # changed: another
    doc = generate("random_10", 0)  # a document is keyed by its content too
    assert bound_key(resolve_run(RunSpec(scenario=doc))) == key_a
    renamed = doc.model_copy(update={"name": "other", "meta": {"x": 1}})
    assert bound_key(resolve_run(RunSpec(scenario=renamed))) == key_a


def test_the_shipped_names_keep_their_keys() -> None:
    run = resolve_run(RunSpec(scenario="random_10", seed=0, limit_time=60.0))
    key = bound_key(run)
    assert json.loads(key)[0] == "random_10" and key in shipped_bounds()


def test_a_file_that_changes_does_not_keep_its_old_bound(tmp_path: Path) -> None:
    from tools.bounds import cache

    f = save_scenario(generate("random_10", 0), tmp_path / "s.json")
    cells = [Cell("greedy", str(f), 0, "x", (("limit_time", 10.0),))]
    out = tmp_path / "cmp"
    first = run_grid(cells, out, jobs=1, progress=False)
    assert first.bounds_solved == 1
    table = json.loads((out / "bounds.json").read_text())
    assert [json.loads(k)[0][:7] for k in table] == ["sha256:"]
    save_scenario(generate("random_10", 5), f)  # other points: another bound
    cache._MEMO.clear()
    second = run_grid(cells, out, jobs=1, progress=False)
    assert second.resumed == 0 and second.bounds_solved == 1
    assert len(json.loads((out / "bounds.json").read_text())) == 2
