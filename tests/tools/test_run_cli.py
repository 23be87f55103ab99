"""`swarm run` end to end: the result document, determinism, errors, atomic output."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

import pytest

from swarm.infra.atomic_files import atomic_write_text, hold_folder
from swarm.radio.channel.profiles import shipped_document
from tests.helpers import swarm_here
from tools.commands.cli import main

REQUIRED = ("scenario", "algorithm", "seed", "params", "completion_rate", "tasks_completed",
            "tasks_total", "epochs", "decision", "mean_moving_distance_km", "stranded_uavs",
            "charging_events", "coupling_strength", "schedule_digest",
            "weighted_completion_rate")
EPOCH_KEYS = ("t_min", "wall_s", "rounds", "frames_sent", "frames_delivered", "frames_dropped",
              "bytes_sent", "tasks_done")


def _run(tmp: Path, *args: str) -> dict:
    out = tmp / "out"
    assert main(["run", *args, "--quiet", "--out", str(out)]) == 0
    return json.loads((out / "result.json").read_text())


def test_result_document_has_every_required_field(tmp_path: Path) -> None:
    r = _run(tmp_path, "random_10", "--seed", "1", "--limit-time", "30")
    for k in REQUIRED:
        assert k in r, k
    assert len(r["epochs"]) == 6
    for k in EPOCH_KEYS:
        assert all(k in e for e in r["epochs"]), k
    for k in ("epoch_wall_s_mean", "epoch_wall_s_max", "agent_wall_s_mean", "agent_wall_s_p99"):
        assert r["decision"][k] >= 0
    assert r["tasks_total"] == 80 and r["params"]["scenario_seed"] == 1
    assert r["completion_rate"] == r["tasks_completed"] / 80
    traj = (tmp_path / "out" / "trajectory.csv").read_text().splitlines()
    assert traj[0] == "t_min,agent,kind,x,y,energy,online,status,target"
    assert len(traj) == 1 + 60 * 7  # 60 agents at t = 0, 5, ..., 25 and at the end


@pytest.mark.slow
def test_the_default_run_is_reproducible_and_the_seed_matters(tmp_path: Path) -> None:
    a = _run(tmp_path / "a", "--seed", "0")
    b = _run(tmp_path / "b", "--seed", "0")
    c = _run(tmp_path / "c", "--seed", "0", "--scenario-seed", "0", "--tau", "1.0")
    d = _run(tmp_path / "d", "--seed", "1", "--scenario-seed", "0")
    assert a["schedule_digest"] == b["schedule_digest"] == c["schedule_digest"]
    assert a["tasks_completed"] == b["tasks_completed"]
    assert d["schedule_digest"] != a["schedule_digest"]
    assert a["scenario"] == "random_1-s0"


def test_run_options_reach_the_run(tmp_path: Path) -> None:
    r = _run(tmp_path, "random_10", "--limit-time", "20", "--interval", "10", "--radius", "3",
             "--max-rounds", "4", "--tau", "2", "--algo", "hoas-raln")
    assert [e["t_min"] for e in r["epochs"]] == [0, 10]
    assert r["params"]["algorithm"]["max_rounds"] == 4 and r["params"]["radius"] == 3
    assert r["algorithm"] == "hoas-raln"
    assert all(e["rounds"] <= 4 for e in r["epochs"])
    # a parameter as compare writes it (ALGO.NAME=VALUE) is the run's algorithm's
    q = _run(tmp_path, "random_10", "--limit-time", "20", "--param", "hoas-paln.tau=2")
    assert q["params"]["algorithm"]["tau"] == 2.0


@pytest.mark.parametrize(("args", "message"), [
    (["run", "--algo", "nope"], "unknown algorithm 'nope'; valid: "),
    (["run", "--param", "colour=1"], "has no parameter 'colour'; valid: assumed_charge_rate (float), "
                                   "nominal_uav_speed (float), max_rounds (int)"),
    (["run", "--max-rounds", "0"], "parameter max_rounds: Input should be greater than or equal"),
    (["run", "--param", "greedy.tau=2"], "--param greedy.tau: greedy is not this run's algorithm "
                                         "(hoas-paln)"),
    (["run", "no-such-file.json"], "no such scenario file, and not a generator name"),
    (["run", "--interval", "0"], "interval must be a positive number of minutes"),
    (["run", "--radius", "-1"], "radius must be > 0 km"),
    (["run", "--loss", "2"], "radio setting loss: Input should be less than or equal to 1 (got 2.0)"),
])
def test_bad_input_is_a_clear_error_and_writes_no_result(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str) -> None:
    assert main([*args, "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o" / "result.json").exists()


def test_radio_takes_a_profile_name_a_radio_document_or_a_profile_document(
        tmp_path: Path) -> None:
    base = ["random_10", "--seed", "1", "--limit-time", "15", "--transport", "memory"]
    r = _run(tmp_path / "a", *base, "--radio", "lora-sf7")
    assert r["params"]["radio"]["profile"] == "lora-sf7"
    doc = tmp_path / "radio.json"
    doc.write_text(json.dumps({"profile": "lora-sf7", "loss": 0.2}))
    r = _run(tmp_path / "b", *base, "--radio", str(doc), "--latency-ms", "3")
    assert r["params"]["radio"]["profile"] == "lora-sf7"
    assert (r["params"]["radio"]["loss"], r["params"]["radio"]["latency_ms"]) == (0.2, 3.0)
    prof = tmp_path / "mine.json"  # what `swarm channel profile lora-sf7` prints, edited
    prof.write_text(json.dumps(shipped_document("lora-sf7") | {"name": "mine", "sf": 8}))
    r = _run(tmp_path / "c", *base, "--radio", str(prof))
    assert r["params"]["radio"]["profile"]["sf"] == 8


@pytest.mark.parametrize(("arg", "message"), [
    # JSON text was taken as a profile's name ("unknown radio profile '{...}'") or, past
    # 255 characters, as a file's ("...: File name too long"), echoing all of it
    ('{"loss": 0.1}', "--radio '{\"loss\": 0.1}': a profile's name or a radio file, not JSON "
                      "text (write the document to a file; swarm schema radio gives its fields)"),
    (" [1]", "--radio ' [1]': a profile's name or a radio file, not JSON text"),
    ('{"loss": "' + "x" * 300 + '"}', "(314 characters): a profile's name or a radio file"),
    ("w" * 300, "--radio " + "w" * 100 + "... (300 characters): no radio profile of that "
                "name, nor a file"),
])
def test_a_radio_that_is_text_not_a_name_is_one_short_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], arg: str, message: str) -> None:
    assert main(["run", "--radio", arg, "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and len(err) < 300, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("doc", "message"), [
    ("nope", "--radio nope: unknown radio profile 'nope' (one of ideal, "),
    ({"name": "x", "kind": "ofdm", "colour": 1}, "profile: colour: Extra inputs are not permitted"),
    ({"name": "x", "kind": "ofdm", "bandwidth_hz": -1}, "profile: bandwidth_hz: Input should be "
                                                        "greater than 0"),
    ('{"profile": {"name": "x", "kind": "ofdm", "path_loss": {"exponent": NaN}}}',
     "NaN is not a JSON number (strict JSON has no NaN or Infinity)"),
])
def test_a_bad_radio_is_one_line_naming_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                  doc: object, message: str) -> None:
    arg = doc if doc == "nope" else str(tmp_path / "r.json")
    if doc != "nope":
        (tmp_path / "r.json").write_text(doc if isinstance(doc, str) else json.dumps(doc))
    assert main(["run", "--radio", str(arg), "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "result.json").exists()


def test_malformed_scenario_file_names_the_field(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.json"
    assert main(["scenario", "generate", "random_10", "--out", str(f)]) == 0
    doc = json.loads(f.read_text())
    doc["uavs"][3]["speed"] = "fast"
    f.write_text(json.dumps(doc))
    assert main(["run", str(f), "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert "uavs[3].speed: must be a number, not a str" in capsys.readouterr().err


def test_an_interrupted_write_leaves_the_old_file_and_no_partial_one(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch
                                                                     ) -> None:
    target = tmp_path / "result.json"
    atomic_write_text(target, "old")

    def boom(*_a: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_a_write_keeps_a_symlink_and_never_replaces_a_stream_or_names_its_temporary(
        tmp_path: Path) -> None:
    real = tmp_path / "real.json"
    (tmp_path / "link.json").symlink_to(real)
    atomic_write_text(tmp_path / "link.json", "one")  # a dangling link: its file is made
    atomic_write_text(tmp_path / "link.json", "two")
    assert (tmp_path / "link.json").is_symlink() and real.read_text() == "two"
    fifo = tmp_path / "pipe"  # a stream (/dev/stdout, a pipe): written straight, kept
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        atomic_write_text(fifo, "streamed")
        assert os.read(reader, 100) == b"streamed"
    finally:
        os.close(reader)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    with pytest.raises(IsADirectoryError) as err:  # named as given, not its temporary file
        atomic_write_text(tmp_path, "x")
    assert err.value.filename == str(tmp_path)
    if os.path.exists("/dev/full"):  # a device that fails every write: its error, named
        with pytest.raises(OSError, match="No space left on device") as full:
            atomic_write_text(Path("/dev/full"), "x")
        assert full.value.filename == "/dev/full"
        assert stat.S_ISCHR(os.lstat("/dev/full").st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "pipe", "real.json"]


def test_resume_names_a_complete_run_of_another_setting_and_out_must_be_a_folder(
        tmp_path: Path) -> None:
    out = tmp_path / "out"
    base = ["run", "random_10", "--limit-time", "10", "--quiet", "--out", str(out)]
    assert swarm_here(*base).returncode == 0
    kept = {p.name: p.read_bytes() for p in out.iterdir()}
    same = swarm_here(*base, "--resume")
    assert same.returncode == 0 and "the run there is complete; nothing to resume" in same.stdout
    other = swarm_here(*base, "--resume", "--seed", "3")
    assert other.returncode == 2 and other.stderr.strip() == (
        f"swarm: error: {out / 'result.json'}: the complete run there is another setting "
        f"(scenario, algorithm, seed, parameters, radio or mission differ): nothing to "
        f"resume; run with the same options, or another --out")
    into_file = swarm_here(*base[:-1], str(out / "result.json"))
    assert into_file.returncode == 2 and into_file.stderr.strip() == (
        f"swarm: error: {out / 'result.json'}: is a file, expected a folder")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == kept  # untouched, no temporary


def test_a_run_into_a_folder_another_run_writes_is_refused_and_a_failed_one_leaves_none(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    args = ["run", "random_10", "--transport", "memory", "--limit-time", "10", "--quiet",
            "--out", str(out)]
    assert main(args) == 0
    kept = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    with hold_folder(out, "held"):  # what a run writing the folder holds, to its end
        assert main([*args[:-3], "--seed", "3", "--quiet", "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"swarm: error: {out}: another swarm run is writing this folder; give another "
        f"--out, or wait for it to end")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == kept
    import swarm  # the API's save is one such writer too

    res = swarm.run("random_10", transport="memory", limit_time=10, seed=3)
    with hold_folder(out, "held"), pytest.raises(ValueError, match="another swarm run is "
                                                                   "writing this folder"):
        res.save(out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == kept
    new = tmp_path / "new"
    assert main(["run", "no-such-scenario", "--quiet", "--out", str(new)]) == 2
    assert main([*args[:-1], str(new), "--max-rounds", "0"]) == 2
    import tools.runs.single

    def fails(*_a: object, **_k: object) -> None:
        raise ValueError("the run failed")

    with pytest.MonkeyPatch.context() as mp:  # a run that fails once the folder is held
        mp.setattr(tools.runs.single, "run_once", fails)
        assert main([*args[:-1], str(new / "a" / "b")]) == 2
        assert capsys.readouterr().err.strip().endswith("the run failed")
    assert not new.exists()  # (nor the folders made for it)
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")  # was mkdir's "File exists"
    assert main([*args[:-1], str(tmp_path / "link")]) == 2
    assert capsys.readouterr().err.strip() == (
        f"swarm: error: {tmp_path / 'link'}: a symbolic link to {tmp_path / 'nowhere'}, "
        f"which is not there")
    assert main([*args[:-1], str(new)]) == 0 and (new / "result.json").is_file()


def test_scenario_commands(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "r.json"
    assert main(["scenario", "generate", "random_7", "--seed", "3", "--out", str(f)]) == 0
    assert main(["scenario", "show", str(f)]) == 0
    out = capsys.readouterr().out
    assert "charges                            25" in out
    assert main(["scenario", "schema", "--out", str(tmp_path / "schema.json")]) == 0
    assert json.loads((tmp_path / "schema.json").read_text())["title"] == "Scenario"


def test_the_summary_names_agent_hosts_lost_during_the_run() -> None:
    from tools.commands.run import _hosts_lost

    def doc(*alive: int | None) -> dict:
        return {"epochs": [{} if n is None else {"hosts_alive": n} for n in alive]}

    assert _hosts_lost(doc(None, None)) is None  # in memory: no hosts
    assert _hosts_lost(doc(None, 4, 4, 4)) is None
    assert _hosts_lost(doc(None, 4, 4, 3, 3, 2)) == (
        "agent hosts were lost during the run: 3 of its 6 epochs ran with fewer than its 4 "
        "hosts (as few as 2, from epoch 4); their agents were offline then (hosts_alive and "
        "agents_lost_with_host in result.json's epochs)")
    # every host lost, then the run resumed with new ones
    resumed = _hosts_lost(doc(None, 2, 0, 2, 2))
    assert resumed is not None and resumed.startswith(
        "agent hosts were lost during the run: 1 of its 5 epochs ran with fewer than its 2 "
        "hosts (as few as 0, from epoch 3)")


def test_a_run_that_fails_midway_says_where_its_epochs_are_and_resumes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
        ) -> None:
    # a failure once epochs are done (every host lost, say) keeps them, and its one line
    # says where and how to go on
    import tools.runs.single

    real = tools.runs.single.run_once
    lost = "every agent host was lost (h0) before epoch 3: no agent is left to decide"

    def fails_at_epoch_2(run: Any, **kw: Any) -> Any:
        def progress(epoch: int, _total: int, _entry: Any) -> None:
            if epoch == 2:
                raise RuntimeError(lost)

        return real(run, **{**kw, "progress": progress})

    out = tmp_path / "out"
    args = ["run", "random_10", "--transport", "memory", "--limit-time", "30", "--quiet",
            "--out", str(out)]
    monkeypatch.setattr(tools.runs.single, "run_once", fails_at_epoch_2)
    assert main(args) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"swarm: error: {lost}; kept the epochs done in {out / 'result.json'} "
        f"(`swarm run ... --out {out} --resume` continues)")
    doc = json.loads((out / "result.json").read_text())
    assert doc["status"] == "interrupted" and doc["epochs_done"] == 3  # (epoch 2 counts from 0)
    monkeypatch.setattr(tools.runs.single, "run_once", real)
    assert main([*args, "--resume"]) == 0
    whole = tmp_path / "whole"
    assert main([*args[:-1], str(whole)]) == 0
    digest = [json.loads((d / "result.json").read_text())["schedule_digest"] for d in (out, whole)]
    assert digest[0] == digest[1]
