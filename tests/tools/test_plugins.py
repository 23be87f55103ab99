"""An algorithm from a package outside the repository: the one docs/algorithms.md walks
through, written by this test into a throw-away folder, found through its entry point
(a dist-info, as pip writes it) or through ``--plugin``, run over Zenoh with two
agent-host processes, and checked with the conformance kit."""

from __future__ import annotations

import importlib
import json
import os
import re
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarm.agent import registry
from swarm.agent.actions import Action
from swarm.testing import ConformanceError, check_algorithm
from tests.helpers import REPO_ROOT

ROOT = REPO_ROOT
DOC = ROOT / "docs" / "algorithms.md"
SWARM = str(Path(sys.executable).with_name("swarm"))
#: the docs' package is installed under a name of this test's own, so that a reader who
#: installed ``nearpair`` itself, as the docs invite, does not change what these tests see
NAME = "nearpair_under_test"


def _blocks() -> dict[str, str]:
    """The doc's code blocks whose first line is ``# <file name>``, by file name."""
    out = {}
    for body in re.findall(r"```(?:python|toml)[^\n]*\n(.*?)```", DOC.read_text(), re.S):
        first, _, rest = body.partition("\n")
        if first.startswith("# ") and ("/" in first or first.endswith(".toml")):
            out[first[2:].strip()] = rest
    return out


def _write_package(site: Path, *, dist_info: bool) -> None:
    blocks = {k: v.replace("nearpair", NAME) for k, v in _blocks().items()}
    (site / NAME).mkdir(parents=True)
    (site / NAME / "__init__.py").write_text(blocks["nearpair/__init__.py"])
    if dist_info:  # what `pip install` leaves: metadata and the entry points
        meta = tomllib.loads(blocks["pyproject.toml"])["project"]
        info = site / f"{meta['name']}-{meta['version']}.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {meta['name']}\n"
                                       f"Version: {meta['version']}\n")
        eps = "".join(f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in entries.items())
                      for group, entries in meta["entry-points"].items())
        (info / "entry_points.txt").write_text(eps)


def _swarm(site: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(ROOT)]))
    env.pop("SWARM_PLUGINS", None)
    return subprocess.run([SWARM, *args], capture_output=True, text=True, env=env, timeout=600,
                          cwd=site)


def test_the_docs_code_is_what_this_test_installs() -> None:
    assert {"nearpair/__init__.py", "pyproject.toml"} <= set(_blocks())


@pytest.mark.slow
def test_an_installed_entry_point_runs_over_zenoh_with_two_host_processes(tmp_path: Path) -> None:
    site = tmp_path / "site"
    _write_package(site, dist_info=True)
    algos = _swarm(site, "algos")
    assert algos.returncode == 0, algos.stderr
    assert re.search(rf"^{NAME}\s+local\s+reserve_km=2\.0", algos.stdout, re.M)
    z = _swarm(site, "run", "random_10", "--algo", NAME, "--processes", "2",
               "--limit-time", "30", "--quiet", "--out", str(tmp_path / "z"))
    assert z.returncode == 0, z.stderr[-3000:]
    m = _swarm(site, "run", "random_10", "--algo", NAME, "--transport", "memory",
               "--limit-time", "30", "--quiet", "--out", str(tmp_path / "m"))
    assert m.returncode == 0, m.stderr[-3000:]
    rz = json.loads((tmp_path / "z" / "result.json").read_text())
    rm = json.loads((tmp_path / "m" / "result.json").read_text())
    assert rz["params"]["processes"] == 2 and rz["phase_timeouts"] == 0
    assert rz["agent_errors"] == 0 and sum(e["agents"] for e in rz["epochs"]) > 0
    assert rz["schedule_digest"] == rm["schedule_digest"]  # same schedule across processes


@pytest.mark.slow
def test_plugin_option_reaches_the_spawned_hosts(tmp_path: Path) -> None:
    site = tmp_path / "site"
    _write_package(site, dist_info=False)  # importable, but no entry point
    plain = _swarm(site, "run", "random_10", "--algo", NAME, "--transport", "memory")
    assert plain.returncode == 2 and f"unknown algorithm '{NAME}'" in plain.stderr
    z = _swarm(site, "run", "random_10", "--algo", NAME, "--plugin", NAME,
               "--processes", "2", "--limit-time", "20", "--quiet", "--out", str(tmp_path / "z"))
    assert z.returncode == 0, z.stderr[-3000:]
    assert json.loads((tmp_path / "z" / "result.json").read_text())["agent_errors"] == 0
    bad = _swarm(site, "algos", "--plugin", f"{NAME}_missing")
    assert bad.returncode == 2 and f"plugin '{NAME}_missing' could not be loaded" in bad.stderr


@pytest.fixture
def imported(tmp_path: Path) -> Iterator[str]:
    site = tmp_path / "site"
    _write_package(site, dist_info=False)
    sys.path.insert(0, str(site))
    try:
        importlib.import_module(NAME)  # registers the algorithm in this process

        yield NAME
    finally:  # leave this process's registry as the other tests expect it
        sys.path.remove(str(site))
        sys.modules.pop(NAME, None)
        registry._REGISTRY.pop(NAME, None)


def test_the_outside_algorithm_passes_the_conformance_kit(imported: str) -> None:
    check_algorithm(imported)  # raises ConformanceError naming every failed check


def test_the_kit_tells_the_author_what_is_wrong(imported: str) -> None:
    NearPair = importlib.import_module(imported).NearPair

    class Wanders(NearPair):  # commits a point it cannot know: outside its action set
        name = "nearpair-wanders"

        def _choose(self, heard: list[object]) -> Action:  # type: ignore[override]
            return Action.task(10_000 + self.agent_id)

    try:
        with pytest.raises(ConformanceError) as err:
            check_algorithm(Wanders)
        assert "nearpair-wanders: stays in its action set" in str(err.value)
        assert "committed task 1000" in str(err.value)
    finally:
        registry._REGISTRY.pop("nearpair-wanders", None)
