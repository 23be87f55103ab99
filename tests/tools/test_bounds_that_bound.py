"""Bounds that are bounds: an LLM answer ends within its documented bound whatever the
server does (a body dripped a byte a second included) and a Ctrl-C is honoured within
5 s while requests are in flight; a scenario's size and counts are checked before it is
parsed; ``--jobs`` is capped, with a warning, at the cores the process may use; every
number is finite and within its limit, and a grid says so before it runs a cell."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scenarios.generate import generate
from scenarios.model import Scenario, ScenarioError, load_scenario, parse_scenario
from swarm import limits
from tests.helpers import swarm_here

ROOT = Path(__file__).resolve().parents[2]
SWARM = [sys.executable, "-m", "tools.commands.cli"]


def _one_line(p: subprocess.CompletedProcess[str], starts: str) -> None:
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and p.stderr.count("\n") == 1, p.stderr
    assert p.stderr.startswith(f"swarm: error: {starts}"), p.stderr


# ------------------------------------------------------------------ the LLM's deadline
@pytest.fixture
def drip(tmp_path: Path):  # type: ignore[no-untyped-def]
    pytest.importorskip("openai")
    from tests.llm_server import Scripted

    s = Scripted(tmp_path, "--fault", "drip", "--drip-s", "1")
    yield s
    s.stop()


@pytest.mark.slow  # a scripted HTTP server process
def test_an_answer_dripped_a_byte_a_second_ends_within_the_documented_bound(
        drip: object, tmp_path: Path) -> None:
    """Headers at once, then one byte a second (no read ever waits long): each answer
    ends, counted as a timeout, within answer_bound_s (3 s per attempt, one retry)."""
    from swarm.agent.registry import make_params
    from swarm.algorithms import get_algorithm
    from swarm.algorithms.llm import answer_bound_s, ask, schema_of

    url = drip.url  # type: ignore[attr-defined]
    p = make_params(get_algorithm("llm"), {"endpoint": url, "model": "scripted",
                                           "timeout_s": 1.5, "retries": 1, "backoff_s": 0.2})
    bound = answer_bound_s(p)  # type: ignore[arg-type]
    assert bound == pytest.approx(2 * 1.5 + 0.2)
    t0 = time.monotonic()
    ans = ask(p, [{"role": "user", "content": "go"}], schema_of(["stay", "task:1"]))  # type: ignore[arg-type]
    took = time.monotonic() - t0
    assert ans.failure == "timeout" and ans.retries == 1, ans
    assert ans.answer_s <= bound + 0.5 and took <= bound + 1.0, (ans, took)
    # a whole run against it: every answer within the bound, the run ends (a failed run:
    # no answer was valid)
    out = tmp_path / "out"
    r = subprocess.run([*SWARM, "run", "random_10", "--seed", "2", "--limit-time", "10",
                        "--algo", "llm", "--transport", "memory", "--quiet", "--out", str(out),
                        "--param", f"endpoint={url}", "--param", "model=scripted",
                        "--param", "timeout_s=1", "--param", "retries=0"],
                       capture_output=True, text=True, timeout=600, cwd=ROOT)
    # (every answer failed: the run is written, and exits 3 saying so)
    assert r.returncode == 3 and "error: llm: all " in r.stderr, r.stderr
    llm = json.loads((out / "result.json").read_text())["decision"]["llm"]
    assert llm["invalid"] == {"timeout": llm["requests"]} and llm["requests"] > 0
    assert llm["answer_s_p99"] <= 1.0 + 0.5, llm


@pytest.mark.slow  # a scripted HTTP server process
@pytest.mark.parametrize(("sig", "where"), [
    (signal.SIGINT, ["--transport", "memory"]), (signal.SIGTERM, ["--transport", "memory"]),
    # the requests in host processes, whose agents wait for their answers: deaf to the
    # world's stop (it waited 5 s for them before it ended them)
    (signal.SIGINT, ["--processes", "2"]), (signal.SIGTERM, ["--processes", "2"])])
def test_a_signal_while_requests_drip_ends_the_run_within_5_s(
        drip: object, tmp_path: Path, sig: signal.Signals, where: list[str]) -> None:
    from tests.terminal import start
    from tests.tools.test_interrupts import EXPECT, _finish, _group_is_empty

    url = drip.url  # type: ignore[attr-defined]
    p = start("run", "random_10", "--seed", "2", "--limit-time", "30", "--algo", "llm", *where,
              "--quiet", "--out", str(tmp_path / "out"), "--param", f"endpoint={url}",
              "--param", "model=scripted", "--param", "timeout_s=600", "--param", "retries=0",
              command=SWARM, cwd=ROOT)
    end = time.monotonic() + 120
    while not drip.requests():  # type: ignore[attr-defined]  # a request in flight
        assert time.monotonic() < end and p.poll() is None, p.stderr
        time.sleep(0.05)  # (polling the server's log for the event, not waiting it out)
    t = time.monotonic()
    os.killpg(p.pid, sig)
    code, lines = _finish(p)
    took = time.monotonic() - t
    assert code == EXPECT[sig][0] and lines[-1].startswith(EXPECT[sig][1]), (code, lines)
    assert "Traceback" not in "\n".join(lines), lines
    assert took < 5.0, took
    assert _group_is_empty(p.pid)


# ------------------------------------------------------------------ sizes before parsing
def test_a_scenario_of_too_many_points_is_refused_before_it_is_validated(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The counts are read off the decoded document before pydantic builds anything: the
    error is the count's, though every point is invalid, and a file of three times the
    limit never reaches the model's validation (a file of 3,000,000 such points once took
    270 s and 6 GB in it)."""
    doc = json.loads(generate("random_1", 0).model_dump_json())
    for key, limit, what in (("tasks", limits.MAX_TASKS, "task points"),
                             ("charges", limits.MAX_CHARGES, "charge points")):
        bad = dict(doc, **{key: [{}] * (limit + 1)})
        with pytest.raises(ScenarioError, match=rf"s.json: the scenario has {limit + 1:,} "
                                                rf"{what}; the limit is {limit:,}"):
            parse_scenario(bad, "s.json")
    f = tmp_path / "big.json"
    f.write_text(json.dumps(dict(doc, tasks=[[0]] * (3 * limits.MAX_TASKS))))

    def no_validation(*_a: object, **_k: object) -> None:
        raise AssertionError("the scenario model validated a document over the limits")

    monkeypatch.setattr(Scenario, "model_validate", no_validation)
    with pytest.raises(ScenarioError, match=rf"{3 * limits.MAX_TASKS:,} task points; the "
                                            rf"limit is {limits.MAX_TASKS:,}"):
        load_scenario(f)


def test_a_scenario_file_beyond_its_size_limit_is_not_read(tmp_path: Path) -> None:
    f = tmp_path / "huge.json"
    with f.open("wb") as out:  # a sparse file: its size, without writing it
        out.truncate(limits.MAX_SCENARIO_BYTES + 1)
    with pytest.raises(ScenarioError, match=rf"huge.json: {limits.MAX_SCENARIO_BYTES + 1:,} "
                                            rf"bytes; a scenario file is at most"):
        load_scenario(f)


def test_a_scenario_of_the_largest_allowed_counts_fits_the_file_limit() -> None:
    """The size limit does not refuse a document within the counts (estimated from the
    bytes per record of a generated scenario)."""
    doc = generate("random_1", 0)
    text = doc.model_dump_json(indent=1)
    per_agent = len(text) / (len(doc.agents) + len(doc.tasks) + len(doc.charges))
    worst = per_agent * (limits.MAX_AGENTS + limits.MAX_TASKS + limits.MAX_CHARGES)
    assert worst < limits.MAX_SCENARIO_BYTES / 2, worst


# ------------------------------------------------------------------ --jobs
def test_jobs_beyond_the_cores_are_capped_with_a_warning(tmp_path: Path) -> None:
    from tools.runs.compare import capped_jobs, usable_cores

    cores = usable_cores()
    assert capped_jobs(10_000, 50) == min(cores, 50)
    assert capped_jobs(None, 1) == 1 and capped_jobs(1, 50) == 1
    p = swarm_here("compare", "--algos", "greedy", "--scenarios", "random_10", "--seeds",
                   "0-2", "--limit-time", "10", "--jobs", "10000", "--quiet", "--bound",
                   "off", "--out", str(tmp_path / "c"))
    assert p.returncode == 0, p.stderr
    assert (f"warning: --jobs 10000 is more than the {cores} cores this process may use; "
            f"running {min(cores, 3)} worker process(es)") in p.stderr



@pytest.mark.slow  # a grid in worker processes
def test_a_grid_of_jobs_beyond_the_cores_starts_no_more_workers_than_cores(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The cap reaches the pool: ``jobs=10000`` over six cells starts at most one worker
    process per usable core (counted by the pool itself), and every cell runs."""
    import tools.runs.compare as compare
    from swarm.infra.processes import Workers
    from tools.runs.compare import Cell, run_grid, usable_cores

    pools: list[tuple[int, int]] = []

    class Counted(Workers):
        def close(self, *, interrupted: bool = False) -> None:
            pools.append((self.jobs, self._started))
            super().close(interrupted=interrupted)

    monkeypatch.setattr(compare, "Workers", Counted)
    cells = [Cell(a, "random_10", s, "x", (("limit_time", 10.0),))
             for a in ("greedy", "kwta") for s in range(3)]
    run_grid(cells, tmp_path / "grid", jobs=10_000, progress=False, bound="off")
    cores = min(usable_cores(), len(cells))
    assert pools and all(jobs == cores and started <= cores for jobs, started in pools), pools
    assert len(list((tmp_path / "grid").rglob("result.json"))) == len(cells)
    assert f"--jobs 10000 is more than the {usable_cores()} cores" in capsys.readouterr().err

# ------------------------------------------------------------------ finite numbers
@pytest.mark.parametrize(("args", "says"), [
    (["--seeds", "99999999999999999999"], "seeds '99999999999999999999': "
                                          "99999999999999999999 is more than the largest seed"),
    (["--seeds", "0,3000000000"], "seeds '0,3000000000': 3000000000 is more than"),
    (["--limit-time", "-1"], "--limit-time / --interval: limit_time must be a positive"),
    (["--interval", "0"], "--limit-time / --interval: interval must be a positive"),
    (["--limit-time", "inf"], "--limit-time / --interval: limit_time must be a positive"),
    (["--radius", "nan"], "--radius must be > 0 km"),
    (["--param", "greedy.tau=1"], "algorithm 'greedy'"),
])
def test_a_grid_refuses_bad_numbers_before_it_runs_a_cell(tmp_path: Path, args: list[str],
                                                          says: str) -> None:
    out = tmp_path / "c"
    p = swarm_here("compare", "--algos", "greedy", "--scenarios", "random_10", "--quiet",
                   "--bound", "off", "--out", str(out), *args)
    _one_line(p, says)
    assert not (out / "runs.csv").exists()


def test_a_grid_whose_every_cell_fails_to_resolve_is_bad_input(tmp_path: Path) -> None:
    from tools.runs.compare import Cell, run_grid

    with pytest.raises(ValueError, match="interval must be a positive number"):
        run_grid([Cell("greedy", "random_10", 0, "x", (("interval", -5.0),))], tmp_path,
                 progress=False, unresolved_is_bad_input=True)
    p = swarm_here("compare", "--algos", "greedy", "--scenarios", "nope.json,nope2.json",
                   "--quiet", "--bound", "off", "--out", str(tmp_path / "c"))
    _one_line(p, "nope.json: no such scenario file")


@pytest.mark.parametrize("value", ["Infinity", "-Infinity", "NaN", "1e999"])
def test_a_parameter_that_is_not_finite_is_refused_for_every_algorithm(
        value: str, tmp_path: Path) -> None:
    from swarm.agent.registry import AlgorithmError, make_params
    from swarm.algorithms import get_algorithm, registered

    p = swarm_here("run", "random_10", "--transport", "memory", "--quiet", "--param",
                   f"tau={value}", "--out", str(tmp_path / "o"))
    _one_line(p, "algorithm 'hoas-paln': parameter tau: Input should be a finite number")
    for name, algo in registered().items():  # every float parameter of every algorithm
        for field, info in algo.params_type.model_fields.items():
            if info.annotation is float:
                with pytest.raises(AlgorithmError, match="finite number"):
                    make_params(get_algorithm(name), {field: float(value)})


@pytest.mark.parametrize(("args", "says"), [
    (["--transport", "memory", "--processes", "2"], "--processes, --remote-hosts, --listen"),
    (["--listen", "tcp/10.0.0.1:7447"], "--listen tcp/10.0.0.1:7447 is not a loopback"),
    (["--listen", "tls/127.0.0.1:7447", "--key-file", "KEY"], "--listen tls/127.0.0.1:7447 "
                                                               "needs --tls-cert"),
    (["--connect", "tcpx"], "zenoh endpoint 'tcpx' is not of the form"),
    (["--auth-user", "u"], "TLS and --auth-user options need --key-file too"),
    (["--auth-user", "u", "--key-file", "KEY"], "--auth-user and --auth-password-file go"),
    (["--tls-ca", "/no/such.pem", "--key-file", "KEY"], "--tls-ca /no/such.pem: no such file"),
    (["--key-file", "BADKEY"], "--key-file BADKEY: not a key (64 hex digits)"),
    (["--run-id", "a/b"], "--run-id 'a/b': 1 to 64 letters"),
    (["--param", "tau=Infinity"], "algorithm 'hoas-paln': parameter tau: Input should be a "
                                  "finite number"),
])
def test_a_run_input_error_is_one_line_before_anything_is_said(
        tmp_path: Path, args: list[str], says: str) -> None:
    """Each is refused by the resolver, before the run's opening line (it was two lines:
    the banner, then the error)."""
    key, bad = tmp_path / "run.key", tmp_path / "bad.key"
    key.write_text("ab" * 32 + "\n")
    bad.write_text("not hex\n")
    for k in (key, bad):
        k.chmod(0o600)
    args = [a.replace("BADKEY", str(bad)).replace("KEY", str(key)) for a in args]
    p = swarm_here("run", "random_10", "--limit-time", "10", "--quiet", "--out",
                   str(tmp_path / "o"), *args)
    _one_line(p, says.replace("BADKEY", str(bad)))
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("args", "says"), [
    (["bound", "random_10", "--time-limit", "nan"], "--time-limit must be > 0 and at most "
                                                    "86400 seconds, got nan"),
    (["bound", "random_10", "--time-limit", "-1"], "--time-limit must be > 0"),
    (["bound", "random_10", "--time-limit", "1e10"], "--time-limit must be > 0"),
    (["train", "qmix", "--episodes", "99999999999999", "--out", "T.pt"],
     "--episodes must be 0 to 1,000,000, got 99999999999999"),
    (["train", "qmix", "--seed", "99999999999999999999", "--out", "T.pt"],
     "--seed must be 0 to 2147483647"),
    (["train", "qmix", "--checkpoint-every", "-1", "--out", "T.pt"],
     "--checkpoint-every must be 0 to 1,000,000"),
])
def test_the_other_commands_numbers_are_finite_and_bounded(tmp_path: Path, args: list[str],
                                                          says: str) -> None:
    """``swarm bound --time-limit nan`` (or -1) solved with no limit at all, and ``swarm
    train --episodes 10**14`` trained for ever: each is refused before any work."""
    p = swarm_here(*[a.replace("T.pt", str(tmp_path / "t.pt")) for a in args])
    _one_line(p, says)
    assert list(tmp_path.iterdir()) == []


def test_the_bounds_solver_refuses_a_time_limit_that_is_no_limit() -> None:
    from swarm.analysis.bounds import upper_bound
    from tests.helpers import world_of

    for bad in (float("nan"), -1.0, 0.0, float("inf")):
        with pytest.raises(ValueError, match="the solve's time limit must be > 0"):
            upper_bound(world_of("random_10"), limit_time=30.0, interval=5.0,
                        time_limit_s=bad)
