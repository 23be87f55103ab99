"""An algorithm's ``preload`` (what every host would load anyway: torch and a checkpoint
for the learned rows) runs once in the world, before it forks its hosts, and the hosts'
agents find it loaded; its failure is left to the hosts, which meet it making their
agents. The learned rows' preload gives the schedule the hosts' own loading gave."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any, ClassVar

import pytest

from swarm.agent.algorithm import Algorithm, Params
from swarm.runtime import launch
from tests.helpers import REPO_ROOT

#: a greedy plugin that marks, at preload, the process it ran in; each agent says, at
#: every epoch start, which process it runs in, its parent and the mark it found there
PROBE = '''
import json
import os
from typing import ClassVar

from swarm.agent.registry import register
from swarm.algorithms.greedy import Greedy

MARK = {}


@register
class PreloadProbe(Greedy):
    name: ClassVar[str] = "preload-probe"

    @classmethod
    def preload(cls, params):
        if os.environ.get("PROBE_FAIL"):
            raise RuntimeError("the preload fails on purpose")
        MARK["by"] = os.getpid()

    def on_epoch_start(self, view):
        with open(os.environ["PROBE_OUT"], "a") as f:
            f.write(json.dumps([os.getpid(), os.getppid(), MARK.get("by")]) + "\\n")
        return super().on_epoch_start(view)
'''


def _run(tmp_path: Path, **env: str) -> tuple[subprocess.CompletedProcess[str],
                                               list[list[Any]]]:
    site = tmp_path / "site"
    site.mkdir(exist_ok=True)
    (site / "preload_probe.py").write_text(PROBE)
    seen = tmp_path / "seen.jsonl"
    seen.unlink(missing_ok=True)
    full = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(REPO_ROOT)]),
            "PROBE_OUT": str(seen), "SWARM_PLUGINS": "", **env}
    p = subprocess.run([str(REPO_ROOT / ".venv" / "bin" / "swarm"), "run", "random_10",
                        "--algo", "preload-probe", "--plugin", "preload_probe",
                        "--processes", "2", "--limit-time", "15", "--quiet",
                        "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=600, env=full)
    lines = seen.read_text().splitlines() if seen.exists() else []
    return p, [json.loads(x) for x in lines]


@pytest.mark.slow
def test_the_world_preloads_once_and_its_forked_hosts_find_it_loaded(tmp_path: Path) -> None:
    p, seen = _run(tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    worlds = {parent for _pid, parent, _by in seen}
    assert seen and len(worlds) == 1, seen  # agents ran, in hosts of one world
    assert not {pid for pid, *_ in seen} & worlds, seen  # (in the hosts, not the world)
    assert {by for *_, by in seen} == worlds, seen  # each found the mark the world made


@pytest.mark.slow
def test_a_preload_that_fails_leaves_the_run_to_the_hosts(tmp_path: Path) -> None:
    p, seen = _run(tmp_path, PROBE_FAIL="1")
    assert p.returncode == 0, p.stderr[-2000:]
    assert seen and all(by is None for *_, by in seen), seen  # nothing was preloaded
    assert "Traceback" not in p.stderr and "fails on purpose" not in p.stderr


class _Counted(Algorithm):
    name = "counted"
    calls: ClassVar[list[Params]] = []

    @classmethod
    def preload(cls, params: Params) -> None:
        cls.calls.append(params)

    def on_epoch_start(self, view: Any) -> Any:
        raise NotImplementedError

    def on_phase(self, inbox: Any) -> Any:
        raise NotImplementedError


class _Spec:
    algorithm = _Counted
    params = Params()


def test_nothing_is_preloaded_where_the_hosts_would_be_spawned(
        monkeypatch: pytest.MonkeyPatch) -> None:
    _Counted.calls.clear()
    monkeypatch.setattr(launch.processes, "can_fork", lambda: False)
    launch.preload(_Spec())  # type: ignore[arg-type]
    assert _Counted.calls == []
    monkeypatch.setattr(launch.processes, "can_fork", lambda: True)
    launch.preload(_Spec())  # type: ignore[arg-type]
    assert _Counted.calls == [_Spec.params]


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["madl", "qmix"])
def test_a_learned_row_whose_hosts_inherit_its_network_keeps_its_pinned_schedule(
        tmp_path: Path, algo: str) -> None:
    """From the command line (one thread: the hosts are forked, after the world loaded
    torch and the checkpoint) a learned row over four processes gives the schedule pinned
    for every runtime (tests/swarm/runtime/test_runtime_equivalence.py, whose own runs
    start their hosts from a threaded test process, so spawned, each loading it again)."""
    from tests.swarm.runtime.test_runtime_equivalence import CAUSAL, PINNED, SETTINGS

    out = tmp_path / "out"
    p = subprocess.run([str(REPO_ROOT / ".venv" / "bin" / "swarm"), "run", "random_1",
                        "--algo", algo, "--seed", "2", "--processes", "4",
                        "--limit-time", str(SETTINGS["random_1"]),
                        "--latency-ms", str(CAUSAL["radio"]["latency_ms"]),  # type: ignore[index]
                        "--agent-cpu-scale", str(CAUSAL["agent_cpu_scale"]),
                        "--hop-us", str(CAUSAL["hop_us"]), "--quiet", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads((out / "result.json").read_text())
    assert doc["phase_timeouts"] == 0 and doc["agent_errors"] == 0
    assert (doc["schedule_digest"][:16], doc["tasks_completed"]) == PINNED[f"{algo}|random_1"]
