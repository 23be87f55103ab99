"""Bad input and extreme flags: a clear one-line error naming what is wrong (exit 2), never
a traceback, an OOM or a NaN in result.json; metrics that stay sparse at 100,000 agents."""

from __future__ import annotations

import json
import socket
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from scenarios.generate import generate
from scenarios.model import ScenarioError, load_scenario
from scenarios.resolve import resolve_run
from swarm import limits
from swarm.agent.messages import Beacon, MessageCodec, MessageError
from swarm.metrics import coupling_strength, coupling_strength_dense, coupling_strength_sparse
from swarm.runtime.backplane import (
    BackplaneError,
    EpochStart,
    HostReport,
    commits_from_wire,
    host_config_from_wire,
    host_config_to_wire,
    pack,
    small_from_wire,
)
from swarm.runtime.spec import HostSpec
from swarm.simulation import RunConfig
from tools.commands.cli import main
from tools.runs.compare import Cell, run_grid
from tools.runs.single import RunSpec, finite_json, run_once, write_results
from transport.frame import Frame, FrameError, decode_batch, decode_frame, encode_frame


def _errors(capsys: pytest.CaptureFixture[str]) -> list[str]:
    """Standard error without the run's opening line (``swarm run X ... -> OUT``)."""
    return [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("swarm run ")]


def _doc() -> dict[str, Any]:
    return json.loads(generate("random_1", 0).model_dump_json())


def _edit(path: str, value: Any) -> bytes:
    doc = _doc()
    *head, last = path.split(".")
    cur: Any = doc
    for k in head:
        cur = cur[int(k)] if k.isdigit() else cur[k]
    cur[last] = value
    return json.dumps(doc).encode()


NESTED = b"[" * 100_000 + b"]" * 100_000


@pytest.mark.parametrize(("content", "message"), [
    (b'{"name": "\xff\xfe"}', "not UTF-8 text"),
    (NESTED, "JSON nested too deeply"),
    (_edit("uavs.0.id", 10**30), "uavs[0].id: Input should be less than or equal to 2147483647"),
    (_edit("tasks.0.id", -1), "tasks[0].id: Input should be greater than or equal to 0"),
    (_edit("uavs.0.radius", 1e308), "uavs[0].radius: Input should be less than or equal to 50000"),
    (_edit("width", 1e300), "width: Input should be less than or equal to 50000"),
    (_edit("workers.0.uptime", 1e200), "workers[0].uptime: Input should be less than or equal"),
    (_edit("radio.latency_ms", 1e300), "radio.latency_ms: Input should be less than or equal "
                                       "to 60000 (got 1e+300)"),
    (_edit("radio.latency_ms", 1.0).replace(b'"latency_ms": 1.0', b'"latency_ms": Infinity'),
     "Infinity is not a JSON number"),
    (_edit("uavs.0.x", 1.0).replace(b'"x": 1.0', b'"x": NaN'), "NaN is not a JSON number"),
    (_edit("radio.failures", [{"agent": 10**30, "from_epoch": 0, "to_epoch": 1}]),
     "radio.failures[0].agent"),
    (b'{"name": ' + b"1" * 5000 + b"}", "unreadable JSON value"),
    (json.dumps({"name": "big", "uavs": [{}] * 100_001}).encode(),
     "the scenario has 100,001 agents; the limit is 100,000"),
])
def test_a_bad_scenario_file_is_a_scenario_error_naming_the_file(
        tmp_path: Path, content: bytes, message: str) -> None:
    f = tmp_path / "bad.json"
    f.write_bytes(content)
    with pytest.raises(ScenarioError) as err:
        load_scenario(f)
    assert str(err.value).startswith(f"{f}: ")
    assert message in str(err.value)


def test_a_bad_scenario_file_on_the_command_line_is_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "deep.json"
    f.write_bytes(NESTED)
    assert main(["run", str(f), "--transport", "memory", "--quiet", "--out",
                 str(tmp_path / "o")]) == 2
    assert _errors(capsys) == [f"swarm: error: {f}: JSON nested too deeply to read"]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("args", "message"), [
    (["--interval", "1e-9"], "180 min at an interval of 1e-09 min is 1.8e+11 epochs; the limit "
                             "is 100,000"),
    (["--limit-time", "1e12"], "limit_time 1e+12 min exceeds the limit of 1e+07 min"),
    (["--radius", "1e308"], "radius must be > 0 km and at most 50000 km, got 1e+308"),
    (["--radius", "nan"], "radius must be > 0 km"),
    (["--latency-ms", "inf"], "radio setting latency_ms: Input should be a finite number"),
    (["--phase-timeout-ms", "inf"], "--phase-timeout-ms must be finite"),
    (["--max-phases", "0"], "--max-phases 0 is outside [1, 100000]"),
    (["--transport", "zenoh", "--processes", "1000"],
     "--processes 1000 exceeds the number of agents (60)"),
    # (hosts that could hold no agent: the run would wait its --join-timeout for them)
    (["--transport", "zenoh", "--remote-hosts", "9" * 30],
     f"--remote-hosts {'9' * 30} exceeds the number of agents (60): at most one host per "
     f"agent"),
    (["--transport", "zenoh", "--processes", "30", "--remote-hosts", "31"],
     "--processes 30 with --remote-hosts 31 exceeds the number of agents (60)"),
    (["--seed", str(2**40)], "seeds must be at most 2147483647"),
])
def test_extreme_flags_are_refused_up_front(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str) -> None:
    assert main(["run", "random_10", "--transport", "memory", *args, "--quiet", "--out",
                 str(tmp_path / "o")]) == 2
    err = _errors(capsys)
    assert len(err) == 1 and err[0].startswith("swarm: error: "), err
    assert message in err[0]
    assert not (tmp_path / "o").exists()


def test_epoch_count_is_computed_without_building_the_epochs() -> None:
    assert RunConfig(5, 180).epochs == 36 == len(RunConfig(5, 180).epoch_times())
    assert RunConfig(1e-3, 100).epochs == 100_000
    with pytest.raises(ValueError, match="1e\\+05 epochs"):
        RunConfig(1e-3, 100.01)


def test_run_size_limits_name_the_figure_and_the_limit() -> None:
    with pytest.raises(ValueError, match="100,001 agents; the limit is 100,000"):
        limits.check_run_size(100_001, 1, 0)
    with pytest.raises(ValueError, match="50,000 agents x 1,000 epochs is 50,000,000"):
        limits.check_run_size(50_000, 1_000, 0)
    with pytest.raises(ValueError, match="--processes 5 exceeds the number of agents \\(4\\)"):
        limits.check_run_size(4, 10, 5)
    with pytest.raises(ValueError, match="--processes 2 with --remote-hosts 3 exceeds"):
        limits.check_run_size(4, 10, 2, 3)
    limits.check_run_size(4, 10, 2, 2)
    limits.check_run_size(100_000, 100, 4)


def test_the_agent_limit_is_checked_before_the_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(limits, "MAX_AGENTS", 59)
    assert main(["run", "random_10", "--transport", "memory", "--quiet", "--out",
                 str(tmp_path / "o")]) == 2
    assert "the scenario has 60 agents; the limit is 59" in capsys.readouterr().err


def test_more_processes_than_cores_is_a_warning(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import tools.runs.single as runner

    monkeypatch.setattr(runner.os, "cpu_count", lambda: 1)

    def stop(*_a: object, **_k: object) -> None:
        raise RuntimeError("stop before spawning")

    monkeypatch.setattr(runner, "make_runtime", stop)
    with pytest.raises(RuntimeError, match="stop before spawning"):
        runner.run_once(RunSpec(scenario="random_10", transport="zenoh", processes=2))
    assert ("warning: --processes 2 is more than the 1 cores of this machine"
            in capsys.readouterr().err)


# ------------------------------------------------------------------ sparse coupling
@pytest.mark.parametrize("seed", range(6))
def test_sparse_coupling_strength_equals_the_dense_one(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 400))
    xy = rng.uniform(0, [5, 30, 100, 300, 30, 30][seed], (n, 2))
    radius = rng.uniform(0.1, 12, n) if seed % 2 else np.full(n, 8.0)
    xy[: n // 4] = xy[0]  # coincident agents: full intersections
    assert coupling_strength_sparse(xy, radius) == pytest.approx(
        coupling_strength_dense(xy, radius), rel=1e-12, abs=1e-300)


def test_coupling_strength_of_100000_agents_fits_in_memory() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 3000, (100_000, 2))
    c = coupling_strength(xy, np.full(100_000, 8.0))  # dense: 5e9 pairs, ~40 GB per array
    assert 0 < c < 1e-3


# ------------------------------------------------------------------ strict JSON result
def test_non_finite_values_are_written_as_null_with_a_warning(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc, bad = finite_json({"a": 1.0, "b": [float("nan"), {"c": float("inf")}], "d": "x"})
    assert doc == {"a": 1.0, "b": [None, {"c": None}], "d": "x"} and bad == ["b[0]", "b[1].c"]
    res = run_once(RunSpec(scenario="random_10", limit_time=10.0))
    res["coupling_strength"] = float("nan")
    write_results(res, tmp_path)
    assert "1 non-finite value(s) written as null in result.json: coupling_strength" in (
        capsys.readouterr().err)

    def strict(name: str) -> None:
        raise AssertionError(f"{name} in result.json")

    r = json.loads((tmp_path / "result.json").read_text(), parse_constant=strict)
    assert r["coupling_strength"] is None


def test_a_run_at_the_largest_radius_writes_strict_json(tmp_path: Path) -> None:
    assert main(["run", "random_10", "--transport", "memory", "--radius", "50000",
                 "--limit-time", "30", "--quiet", "--out", str(tmp_path)]) == 0

    def strict(name: str) -> None:
        raise AssertionError(f"{name} in result.json")

    r = json.loads((tmp_path / "result.json").read_text(), parse_constant=strict)
    assert 0 < r["coupling_strength"] <= 1


# ------------------------------------------------------------------ zenoh endpoints
def test_a_malformed_listen_endpoint_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # with a key, so that the refusal to listen unauthenticated does not come first
    assert main(["run", "random_10", "--listen", "garbage", "--key-file", str(tmp_path / "k"),
                 "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert _errors(capsys) == ["swarm: error: zenoh endpoint 'garbage' is not of the form "
                               "<protocol>/<address>, e.g. tcp/127.0.0.1:7447"]


def test_a_router_that_cannot_listen_says_only_that(capsys: pytest.CaptureFixture[str]) -> None:
    # (it printed "swarm router listening on garbage" before the error)
    assert main(["router", "--listen", "garbage"]) == 2
    assert _errors(capsys) == ["swarm: error: zenoh endpoint 'garbage' is not of the form "
                               "<protocol>/<address>, e.g. tcp/127.0.0.1:7447"]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
        assert main(["router", "--listen", ep]) == 2
    assert _errors(capsys) == [f"swarm: error: cannot listen on {ep}: the address is already in use"]


def test_a_busy_port_is_one_line_naming_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
        assert main(["run", "random_10", "--listen", ep, "--quiet", "--out",
                     str(tmp_path / "o")]) == 2
    assert _errors(capsys) == [f"swarm: error: cannot listen on {ep}: the address is already in use"]


@pytest.mark.slow
def test_an_unreachable_router_is_one_line_naming_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    assert main(["run", "random_10", "--connect", ep, "--quiet", "--out",
                 str(tmp_path / "o")]) == 2
    err = _errors(capsys)
    assert len(err) == 1, err
    assert err[0].startswith(f"swarm: error: cannot connect to {ep}: no Zenoh router answered")


# ------------------------------------------------------------------ decoders
_SPEC = HostSpec.of("hoas-paln", {}, 0, cell_km=8.0).to_wire()


def test_a_host_spec_survives_its_wire_form() -> None:
    spec = HostSpec.of("hoas-paln", {"tau": 0.5}, 3, cell_km=8.0, hop_s=1e-4, standing=False)
    back, agents = host_config_from_wire(host_config_to_wire(spec, [4, 2]))
    assert back == spec and agents == (4, 2)


def test_backplane_decoders_raise_only_backplane_errors() -> None:
    bad = [
        (commits_from_wire, pack(["", float("inf"), []])),
        (commits_from_wire, pack(["h", 1, [[1, 1, 2, float("nan"), 1, 1]]])),
        (commits_from_wire, pack(["h", 1, [[2**64 - 1, 1, 2, 0.0, 1, 1]]])),
        (commits_from_wire, pack(["h", 1, [[1, 9, 2, 0.0, 1, 1]]])),
        (host_config_from_wire, pack({"spec": {**_SPEC, "seed": float("inf")}, "agents": []})),
        (host_config_from_wire, pack({"spec": _SPEC, "agents": [2**64 - 1]})),
        (host_config_from_wire, pack({"spec": {**_SPEC, "algorithm": "x"}, "agents": [1]})),
        (host_config_from_wire, pack({"spec": {**_SPEC, "max_phases": 0}, "agents": [1]})),
        (host_config_from_wire, pack({"spec": {**_SPEC, "cell_km": "1"}, "agents": [1]})),
        (host_config_from_wire, pack({"spec": {**_SPEC, "extra": 1}, "agents": [1]})),
        (host_config_from_wire, pack({"spec": {**_SPEC, "params": {"tau": -1}},
                                      "agents": [1]})),
        (host_config_from_wire, pack([1, 2])),
        (EpochStart.from_wire, pack([float("inf"), b"", b"", b"", []])),
        (EpochStart.from_wire, pack([0, b"\0" * 8, np.array([np.nan, 0.0]).tobytes(),
                                     b"\0" * 8, []])),
        (EpochStart.from_wire, pack([0, b"", b"", b"", [[0, 0.0, [1] * 12, [], []]]])),
        (HostReport.from_wire, pack({"host": "h", "epoch": 1, "phase": 1, "counters": [],
                                     "transport_dropped": float("inf"), "control_invalid": 0})),
        (HostReport.from_wire, pack({"host": "h", "epoch": 2**64 - 1, "phase": 1,
                                     "counters": [], "transport_dropped": 0,
                                     "control_invalid": 0})),
        (lambda d: small_from_wire(d, 2), pack([float("nan"), 1])),
        (lambda d: small_from_wire(d, 1), b"\xc1"),
    ]
    for decode, data in bad:
        with pytest.raises(BackplaneError):
            decode(data)


def test_the_codec_never_sends_what_it_would_refuse_to_receive() -> None:
    codec = MessageCodec([Beacon])
    good = Beacon(1, 0, 1.0, 2.0, 3.0, 4.0, 1.0, 0.0, False, 0.0, 10.0)
    assert codec.unpack(decode_frame(encode_frame(Frame(0, 0, 1, codec.pack(good)))).body) == good
    for bad in (good._replace(x=float("nan")), good._replace(id=2**64),
                good._replace(busy=1), good._replace(y="2")):
        with pytest.raises(MessageError):
            codec.pack(bad)
    for body in ({0: None}, ["Beacon", *good[:2], float("inf"), *good[3:]], ["Beacon", *good[:8], 1,
                 *good[9:]], ["Beacon", 2**64, *good[1:]], ["Nope"], []):
        with pytest.raises(MessageError):
            codec.unpack(body)


def test_frame_headers_are_bounded_ints() -> None:
    for obj in ([1, 2**31, 0, 0, []], [1, 0, 0, -1, []], [1, 0, True, 0, []], [True, 0, 0, 0, []],
                [1, 0.0, 0, 0, []], [1, 2**64 - 1, 0, 0, []]):
        with pytest.raises(FrameError):
            decode_frame(msgpack.packb(obj))
        assert decode_batch(msgpack.packb(obj)) == ([], 1)
    with pytest.raises(FrameError):
        encode_frame(Frame(0, 0, 0, {"x": object()}))


# ------------------------------------------------------------------ compare resume key
def run_key(spec: RunSpec) -> str:
    return resolve_run(spec).run_key


def test_the_run_key_covers_everything_that_determines_a_run(tmp_path: Path) -> None:
    base = RunSpec(scenario="random_10", limit_time=180.0)
    keys = {run_key(base),
            run_key(RunSpec(scenario="random_10", limit_time=180.0000004)),
            run_key(RunSpec(scenario="random_10", transport="zenoh")),
            run_key(RunSpec(scenario="random_10", radio={"loss": 0.1})),
            run_key(RunSpec(scenario="random_10", algo_params={"tau": 2.0})),
            run_key(RunSpec(scenario="random_10", scenario_seed=1)),
            run_key(RunSpec(scenario="random_10", transport="zenoh", processes=2)),
            run_key(RunSpec(scenario="random_10", radius=3.0))}
    assert len(keys) == 8
    assert run_key(RunSpec(scenario="random_10", algo_params={"tau": 1.0})) == run_key(base)
    f = tmp_path / "s.json"  # the same file name with other content is another run
    f.write_text(generate("random_10", 0).model_dump_json())
    k1 = run_key(RunSpec(scenario=str(f)))
    f.write_text(generate("random_10", 1).model_dump_json())
    assert run_key(RunSpec(scenario=str(f))) != k1


def test_the_setting_key_is_the_schedule_not_how_the_run_is_carried() -> None:
    base = resolve_run(RunSpec(scenario="random_10"))
    carried = [resolve_run(RunSpec(scenario="random_10", transport="zenoh", processes=2,
                                   phase_timeout_ms=500.0, agent_cpu_scale=0.0))]
    other = [resolve_run(RunSpec(scenario="random_10", radius=3.0)),
             resolve_run(RunSpec(scenario="random_10", max_phases=20)),
             resolve_run(RunSpec(scenario="random_10", radio={"loss": 0.1}))]
    assert {r.setting_key for r in carried} == {base.setting_key}
    assert all(r.run_key != base.run_key for r in carried)
    assert len({base.setting_key, *(r.setting_key for r in other)}) == 4


def test_a_rerun_with_other_settings_does_not_reuse_old_runs(tmp_path: Path) -> None:
    def grid(limit: float) -> list[Cell]:
        over = (("limit_time", limit),)
        return [Cell("greedy", "random_10", s, "limit_time=10", over) for s in (0, 1)]

    first = run_grid(grid(10.0), tmp_path, jobs=1, progress=False)
    assert first.resumed == 0 and len(first.rows) == 2 and not first.failures
    assert run_grid(grid(10.0), tmp_path, jobs=1, progress=False).resumed == 2
    other = run_grid(grid(10.0000004), tmp_path, jobs=1, progress=False)  # same folder name
    assert other.resumed == 0 and len(other.rows) == 2
    assert run_grid(grid(10.0000004), tmp_path, jobs=1, progress=False).resumed == 2
    assert run_grid(grid(10.0), tmp_path, jobs=1, progress=False, transport="zenoh"
                    ).resumed == 0
