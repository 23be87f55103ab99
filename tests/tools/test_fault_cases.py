"""Fault and bad-input cases, each tried as a hostile or unlucky user would: every one
ends in a clear error (one line naming the file, the field, the figure and its limit,
or the likely cause) or a warning, never a traceback, a hang or a silent success.

Runs that fail are failures: a plugin whose agents raise makes ``swarm run`` exit 3 with
one summary line and one traceback (the rest in the run folder's agent-errors.log),
and makes its compare row a failed row with the reason."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from scenarios.model import ScenarioError, load_scenario, save_scenario
from scenarios.resolve import resolve_scenario
from swarm.runtime.security import key_from_file
from tests.helpers import REPO_ROOT, SWARM, swarm_here
from tools.runs.compare import MAX_GRID_RUNS, Cell, parse_seeds, run_grid

ROOT = REPO_ROOT

RAISER = '''
from typing import ClassVar

from swarm.agent.registry import register
from swarm.algorithms.greedy import Greedy


@register
class Raiser(Greedy):
    """Greedy whose agents raise in every phase after the first."""

    name: ClassVar[str] = "raiser"

    def on_phase(self, inbox):
        raise RuntimeError(f"raiser agent {self.agent_id} fails on purpose")
'''


def _swarm(*args: str, cwd: Path = ROOT, extra_path: Path | None = None
           ) -> subprocess.CompletedProcess[str]:
    if cwd == ROOT and extra_path is None:
        return swarm_here(*args)
    env = dict(os.environ)
    if extra_path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(extra_path), str(ROOT)])
    return subprocess.run([*SWARM, *args], capture_output=True, text=True, timeout=600,
                          cwd=cwd, env=env)


def _one_error_line(p: subprocess.CompletedProcess[str], text: str) -> None:
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    assert p.stderr.strip().splitlines()[-1] == f"swarm: error: {text}", p.stderr[-2000:]


#: a plugin whose agents cannot be made at all
UNMAKEABLE = '''
from typing import ClassVar

from swarm.agent.registry import register
from swarm.algorithms.greedy import Greedy


@register
class Unmakeable(Greedy):
    """Greedy whose agents cannot be made."""

    name: ClassVar[str] = "unmakeable"

    def __init__(self, agent_id, params, seed):
        raise RuntimeError("no agent of this kind can be made")
'''


# -------------------------------------------------------------- errors that fail
@pytest.fixture
def raiser(tmp_path: Path) -> Path:
    site = tmp_path / "site"
    site.mkdir()
    (site / "raiser.py").write_text(RAISER)
    (site / "unmakeable.py").write_text(UNMAKEABLE)
    return site


@pytest.mark.parametrize("runtime", [
    ["--transport", "memory"], ["--transport", "zenoh"],
    pytest.param(["--processes", "2"], marks=pytest.mark.slow)])
def test_agents_that_cannot_be_made_fail_the_run_at_once_naming_why(
        tmp_path: Path, raiser: Path, runtime: list[str]) -> None:
    # over Zenoh the world waited its whole join timeout (60 s) for the hosts' ready, and
    # then said "timed out waiting for hosts to configure", under the host's traceback
    p = _swarm("run", "random_10", "--algo", "unmakeable", "--plugin", "unmakeable",
               "--limit-time", "20", "--join-timeout", "30", "--quiet", "--out",
               str(tmp_path / "out"), *runtime, extra_path=raiser)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-3000:]
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("swarm: error: ") and last.endswith(
        "no agent of this kind can be made"), p.stderr[-3000:]
    if runtime != ["--transport", "memory"]:  # (whichever host said it first)
        assert re.fullmatch(r"swarm: error: agent host h\d+ could not make its agents: "
                            r"RuntimeError: no agent of this kind can be made", last), last
    assert not (tmp_path / "out" / "result.json").exists()


@pytest.mark.parametrize("runtime", [["--transport", "memory"],
                                     pytest.param(["--processes", "2"],
                                                  marks=pytest.mark.slow)])
def test_a_plugin_that_raises_fails_the_run_with_one_traceback(
        tmp_path: Path, raiser: Path, runtime: list[str]) -> None:
    out = tmp_path / "out"
    p = _swarm("run", "random_10", "--algo", "raiser", "--plugin", "raiser", "--limit-time",
               "20", "--quiet", "--out", str(out), *runtime, extra_path=raiser)
    assert p.returncode == 3, p.stderr[-3000:]
    assert p.stderr.count("Traceback") == 1, p.stderr[-3000:]
    assert "raiser agent" in p.stderr and "fails on purpose" in p.stderr
    doc = json.loads((out / "result.json").read_text())
    last = p.stderr.strip().splitlines()[-1]
    assert last == (f"error: {doc['agent_errors']} agent errors, {doc['invalid_commits']} "
                    f"invalid commits, {doc['phase_timeouts']} phase timeouts; every error "
                    f"in {out / 'agent-errors.log'}"), last
    assert doc["agent_errors"] >= 4
    log = (out / "agent-errors.log").read_text()
    assert log.count("RuntimeError: raiser agent") == doc["agent_errors"]


def test_a_compare_reports_a_run_whose_agents_raised_as_a_failed_row(tmp_path: Path,
                                                                     raiser: Path) -> None:
    p = _swarm("compare", "--algos", "greedy,raiser", "--plugin", "raiser", "--scenarios",
               "random_10", "--seeds", "0", "--limit-time", "20", "--jobs", "1", "--quiet",
               "--out", str(tmp_path / "cmp"), extra_path=raiser)
    assert p.returncode == 1, p.stderr[-2000:]
    assert "1/2 runs" in p.stdout
    assert "raiser" in p.stderr and "AgentErrors: " in p.stderr and " agent errors (" in (
        p.stderr), p.stderr[-2000:]
    rows = (tmp_path / "cmp" / "runs.csv").read_text()
    assert "greedy" in rows and "raiser" not in rows


# -------------------------------------------------------------- grids
def test_grids_are_limited_before_anything_is_allocated() -> None:
    with pytest.raises(ValueError, match=rf"seeds '0-1000000000': 1000000001 seeds, more "
                                         rf"than the limit of {MAX_GRID_RUNS} runs"):
        parse_seeds("0-1000000000")
    with pytest.raises(ValueError, match="the grid is empty"):
        run_grid([], Path("/nonexistent/never/made"))
    with pytest.raises(ValueError, match="--jobs must be at least 1, got 0"):
        run_grid([Cell("greedy", "random_10", 0)], Path("/nonexistent/never/made"), jobs=0)


def test_the_cli_refuses_an_empty_or_huge_grid_and_no_jobs(tmp_path: Path) -> None:
    base = ["compare", "--scenarios", "random_10", "--out", str(tmp_path / "c")]
    _one_error_line(_swarm(*base, "--algos", "greedy", "--seeds", "0-1000000000"),
                    f"seeds '0-1000000000': 1000000001 seeds, more than the limit of "
                    f"{MAX_GRID_RUNS} runs of a grid")
    _one_error_line(_swarm(*base, "--algos", ""),
                    "the grid is empty: no algorithm, scenario or seed to run (check --algos, "
                    "--scenarios and --seeds)")
    _one_error_line(_swarm(*base, "--algos", "greedy", "--jobs", "0"),
                    "--jobs must be at least 1, got 0 (leave it out for one per core)")
    assert not (tmp_path / "c").exists()
    (tmp_path / "c").write_text("a file")  # an --out that is not a folder: named as given
    for cmd in (["compare", "--algos", "greedy", "--scenarios", "random_10"],
                ["experiment", "interval", "--quick"], ["run", "random_10"]):
        _one_error_line(_swarm(*cmd, "--out", str(tmp_path / "c")),
                        f"{tmp_path / 'c'}: is a file, expected a folder")
    # a checkpoint whose folder is a file, or that is a folder: before any episode
    _one_error_line(_swarm("train", "madl", "--episodes", "1", "--out",
                           str(tmp_path / "c" / "m.pt")),
                    f"{tmp_path / 'c'}: is a file, expected a folder")
    _one_error_line(_swarm("train", "madl", "--episodes", "1", "--out", str(tmp_path)),
                    f"{tmp_path}: is a folder, expected a file")
    assert (tmp_path / "c").read_text() == "a file"


def test_a_folder_to_read_that_is_not_one_is_named_for_what_it_is(tmp_path: Path) -> None:
    # a file, a named pipe and a link to nothing used to be "no such folder" to view and
    # plot trajectory, and "F/runs.csv: is a file, expected a folder" to report
    (tmp_path / "file").write_text("a file")
    os.mkfifo(tmp_path / "pipe")
    (tmp_path / "link").symlink_to(tmp_path / "gone")
    said = {"file": "is a file, expected a folder",
            "pipe": "is not a folder (nor a file: a named pipe, a socket or a device)",
            "link": f"a symbolic link to {tmp_path / 'gone'}, which is not there",
            "none": "no such folder"}
    for name, what in said.items():
        d = str(tmp_path / name)
        for cmd in (["view", d], ["report", d], ["plot", "trajectory", d],
                    ["plot", "completion", d, "--out", str(tmp_path / "c.png")]):
            _one_error_line(_swarm(*cmd), f"{d}: {what}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "link", "pipe"]


def test_a_name_given_twice_is_an_error_not_a_second_sample(tmp_path: Path) -> None:
    # one run twice would be run again into its own folder and counted twice in the
    # summary's mean and confidence interval
    base = ["compare", "--seeds", "0", "--limit-time", "10", "--out", str(tmp_path / "c")]
    for option, given, twice in (("--algos", "greedy,kwta,greedy", "greedy"),
                                 ("--scenarios", "random_10,random_10", "random_10"),
                                 ("--radios", "wifi,ideal,wifi", "wifi")):
        args = {"--algos": "greedy", "--scenarios": "random_10", option: given}
        _one_error_line(_swarm(*base, *(x for kv in args.items() for x in kv)),
                        f"{option}: {twice!r} is given twice")
    _one_error_line(_swarm("experiment", "interval", "--quick", "--algos", "greedy,greedy",
                           "--out", str(tmp_path / "c")), "--algos: 'greedy' is given twice")
    assert not (tmp_path / "c").exists()
    cell = Cell("greedy", "random_10", 0, "limit_time=10", (("limit_time", 10.0),))
    with pytest.raises(ValueError, match=r"the grid has one run twice: greedy on random_10 "
                                         r"\[limit_time=10\] seed 0"):
        run_grid([cell, Cell("kwta", "random_10", 0), cell], tmp_path / "c")
    assert not (tmp_path / "c").exists()
    import swarm

    with pytest.raises(ValueError, match="algos: 'greedy' is given twice"):
        swarm.compare(["greedy", "greedy"], "random_10", 1, out=tmp_path / "c")
    with pytest.raises(ValueError, match="scenarios: 'random_10' is given twice"):
        swarm.compare(["greedy"], ["random_10", "random_10"], 1, out=tmp_path / "c")
    with pytest.raises(ValueError, match="radios: 'radio=wifi' is given twice"):
        swarm.compare(["greedy"], "random_10", 1, radios=["wifi", "wifi"], out=tmp_path / "c")


def test_a_grid_folder_another_grid_is_writing_is_refused(tmp_path: Path) -> None:
    # two grids into one folder: each writes runs.csv from the rows it read at its start,
    # so the later one would drop the other's rows. Another process holds the folder:
    out = tmp_path / "c"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys; fd = os.open(sys.argv[1], os.O_RDONLY); "
         "fcntl.flock(fd, fcntl.LOCK_EX); print('held', flush=True); sys.stdin.read()",
         str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        _one_error_line(_swarm("compare", "--algos", "greedy", "--scenarios", "random_10",
                               "--seeds", "0", "--limit-time", "10", "--out", str(out)),
                        f"{out}: another grid (a swarm compare or experiment) is running "
                        f"there; wait for it to end, or give another --out")
        assert list(out.iterdir()) == []
    finally:
        holder.communicate(timeout=30)  # (its stdin closed: it ends, and the lock with it)
    # once it has ended, the folder is free
    p = _swarm("compare", "--algos", "greedy", "--scenarios", "random_10", "--seeds", "0",
               "--limit-time", "10", "--quiet", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert (out / "runs.csv").is_file()


@pytest.mark.parametrize(("call", "kind", "says"), [
    # names that are not text were AttributeErrors ('int' object has no attribute 'lower')
    (lambda sw: sw.run("random_10", algo=3, transport="memory", limit_time=10),
     ValueError, "algorithm must be a text, got 3"),
    (lambda sw: sw.compare([3], "random_10", 1), ValueError,
     "an algorithm is a name (swarm algos lists them), got int 3"),
    # a run's other keywords, of the wrong kind, were TypeErrors from deep inside, or taken
    (lambda sw: sw.run("random_10", transport="zenoh", processes=2.5), ValueError,
     "processes must be a whole number, got 2.5"),
    (lambda sw: sw.run("random_10", transport="memory", join_timeout_s="x"), ValueError,
     "join_timeout_s must be a number, got 'x'"),
    (lambda sw: sw.run("random_10", transport="memory", authenticate="no"), ValueError,
     "authenticate must be True or False, got 'no'"),
    (lambda sw: sw.run("random_10", transport="memory", listen=0), ValueError,
     "listen must be a text, got 0"),
    # a result saved onto a file: the folder it should be, named (was 'File exists')
    (lambda sw: sw.run("random_10", transport="memory", limit_time=10).save("/dev/null"),
     NotADirectoryError, "[Errno 20] Not a directory: '/dev/null'"),
    (lambda sw: sw.generate(None), ValueError, "a generator is a name (random_1 ... "
                                               "random_27), got NoneType None"),
    (lambda sw: sw.generate("random_99"), ValueError, "unknown generator 'random_99'"),
    (lambda sw: sw.build(["taxi"]), ValueError, "a builder is a name (bicycle, taxi"),
    # a count of seeds beyond the grid limit was an OverflowError; a float was taken whole
    (lambda sw: sw.compare(["greedy"], "random_10", 10**30), ValueError,
     "seeds: a count from 1 to 100000"),
    (lambda sw: sw.compare(["greedy"], "random_10", 2.5), TypeError, "seeds: a count, a list"),
    (lambda sw: sw.compare(["greedy"], "random_10", [0, "1"]), TypeError,
     "seeds: each seed is an integer, got '1'"),
    # a float jobs ran a grid with a warning about 'inf' cores
    (lambda sw: sw.compare(["greedy"], "random_10", 1, jobs=float("inf")), ValueError,
     "--jobs must be a whole number of processes, got inf"),
])
def test_the_api_names_a_value_of_the_wrong_kind(call: Any, kind: type[Exception],
                                                 says: str) -> None:
    import swarm

    with pytest.raises(kind) as err:
        call(swarm)
    assert says in str(err.value), str(err.value)


# -------------------------------------------------------------- input files
def test_a_deep_geojson_is_a_clear_error(tmp_path: Path) -> None:
    f = tmp_path / "deep.geojson"
    f.write_text("[" * 100_000)
    _one_error_line(_swarm("scenario", "import", str(f), "--out", str(tmp_path / "s.json")),
                    f"{f}: JSON nested too deeply to read (GeoJSON needs a few levels only)")


@pytest.mark.parametrize("bad", ['"1000"', "1000.0", "true"])
def test_scenario_ids_are_strict_integers(tmp_path: Path, bad: str) -> None:
    path = save_scenario(resolve_scenario("random_10", 0), tmp_path / "s.json")
    doc = json.loads(path.read_text())
    first = doc["tasks"][0]["id"]
    text = path.read_text().replace(f'"id": {first},', f'"id": {bad},', 1)
    assert text != path.read_text()
    path.write_text(text)
    kind = {'"1000"': "str", "1000.0": "float", "true": "bool"}[bad]
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: invalid scenario")
    assert f"uavs[0].id: must be an integer, not a {kind} (got {bad})" in str(err.value)


def test_a_key_file_readable_by_others_is_warned_about(tmp_path: Path) -> None:
    key = tmp_path / "run.key"
    key_from_file(key)
    os.chmod(key, 0o644)
    p = subprocess.run([sys.executable, "-c", "import sys; from pathlib import Path; "
                        "from swarm.runtime.security import read_key_file; "
                        "read_key_file(Path(sys.argv[1]))", str(key)],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert p.returncode == 0
    assert p.stderr.strip() == (f"warning: --key-file {key} is readable by others (mode 0644); "
                                f"anyone who reads it can join the run: chmod 600 {key}")
    os.chmod(key, 0o600)
    p = subprocess.run(p.args, capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert p.stderr == ""


# -------------------------------------------------------------- a host no world admits
@pytest.mark.slow
def test_a_host_no_world_admits_gives_up_naming_the_cause(tmp_path: Path) -> None:
    from transport.zenoh_transport import free_tcp_endpoint

    ep = free_tcp_endpoint()
    key, wrong = tmp_path / "k", tmp_path / "wrong"
    key_from_file(key)
    key_from_file(wrong)
    world = subprocess.Popen([*SWARM, "run", "random_10", "--remote-hosts", "1", "--listen", ep,
                              "--run-id", "admit", "--key-file", str(key), "--quiet", "--out",
                              str(tmp_path / "w")], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, cwd=ROOT)
    try:
        # a wrong key: the world is there, but its token is not signed with this key (the
        # host never takes it for its world, so it never sends it a hello)
        p = _swarm("host", "--connect", ep, "--run-id", "admit", "--key-file", str(wrong),
                   "--join-timeout", "10")
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
        assert (f"a world runs run id 'admit' at {ep}, but its token is not signed with this "
                f"--key-file: the key is not that run's") in p.stderr, p.stderr
        # a wrong run id: no world runs it there
        p = _swarm("host", "--connect", ep, "--run-id", "nobody", "--key-file", str(key),
                   "--join-timeout", "5")
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
        assert (f"no world runs run id 'nobody' at {ep} (none seen within 5 s): check "
                f"--run-id") in p.stderr, p.stderr
    finally:
        world.kill()
        world.communicate(timeout=30)
