"""What a new user meets first: 'did you mean' for a mistyped algorithm, scenario,
experiment or option (an unknown option of a subcommand shows that subcommand's usage),
a report header that names the command that made the folder, typed numbers in
``swarm.compare``'s rows and summary, and a run whose every model answer failed is a
failed run."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm.infra.names import close_names, did_you_mean
from tools.commands.cli import main
from tools.runs.api import typed_rows
from tools.runs.single import answers_all_failed


@pytest.mark.parametrize(("args", "message"), [
    (["run", "--algo", "hoas_paln"], "unknown algorithm 'hoas_paln' (did you mean 'hoas-paln'?)"),
    (["run", "random1"], "random1: no such scenario file (did you mean 'random_1'?)"),
    (["run", "Bicycel"], "(did you mean 'bicycle'?)"),
    (["experiment", "intervall"], "unknown experiment 'intervall' (did you mean 'interval'?)"),
    (["compare", "--algos", "greedy,hoas_raln", "--out", "x"], "(did you mean 'hoas-raln'?)"),
])
def test_a_mistyped_name_gets_the_nearest_valid_one(
        args: list[str], message: str, capsys: pytest.CaptureFixture[str], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


def test_an_unknown_option_of_run_shows_runs_usage_and_the_nearest_option(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as ex:
        main(["run", "--limit_time", "30"])
    assert ex.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: swarm run ") and "--limit-time LIMIT_TIME" in err
    assert ("swarm run: error: unrecognized arguments: --limit_time (did you mean "
            "'--limit-time'?)") in err
    with pytest.raises(SystemExit):
        main(["plot", "completion", "a", "--out", "b.png", "--lable", "x"])
    err = capsys.readouterr().err
    assert err.startswith("usage: swarm plot completion ") and "(did you mean '--label'?)" in err
    with pytest.raises(SystemExit):
        main(["run", "--transport", "zenho"])
    assert "invalid choice: 'zenho' (did you mean 'zenoh'?)" in capsys.readouterr().err


def test_nothing_near_suggests_nothing() -> None:
    assert did_you_mean("qwertyuiop", ["greedy", "hoas-paln"]) == ""
    assert close_names("HOAS_PALN", ["hoas-paln", "hoas-raln"]) == ["hoas-paln"]
    assert close_names("--bogus", ["--hop-us", "--out"]) == []


def test_the_report_header_names_the_command_that_made_the_folder(tmp_path: Path) -> None:
    cmp = tmp_path / "cmp"
    args = ["compare", "--algos", "greedy", "--scenarios", "random_10", "--seeds", "0-1",
            "--limit-time", "10", "--jobs", "1", "--quiet", "--out", str(cmp)]
    assert main(args) == 0
    assert main(["report", str(cmp), "--out", str(tmp_path / "r.md")]) == 0
    head = (tmp_path / "r.md").read_text().splitlines()[0]
    assert head.startswith(f"Produced by `swarm compare --algos greedy --scenarios random_10 "
                           f"--seeds 0-1 --limit-time 10 --jobs 1 --quiet --out {cmp}` (then "
                           f"`swarm report {cmp}`)"), head
    # a folder without the record (the API's, an older one): a command that makes its rows
    (cmp / "commands.txt").unlink()
    assert main(["report", str(cmp), "--out", str(tmp_path / "r2.md")]) == 0
    head = (tmp_path / "r2.md").read_text().splitlines()[0]
    assert head.startswith(f"Produced by `swarm compare --algos greedy --scenarios random_10 "
                           f"--seeds 0-1 --limit-time 10 --out {cmp}`"), head
    assert "..." not in head


def test_the_rows_of_a_comparison_hold_numbers() -> None:
    rows = typed_rows([{"algorithm": "greedy", "scenario": "random_1", "setting": "default",
                        "seed": "3", "completion_rate_mean": "0", "completion_rate_lo": "0.25",
                        "upper_bound": "", "llm_invalid_kinds": ""}])
    assert isinstance(rows[0]["completion_rate_mean"], float)
    assert rows == [{"algorithm": "greedy", "scenario": "random_1", "setting": "default",
                     "seed": 3, "completion_rate_mean": 0.0, "completion_rate_lo": 0.25,
                     "upper_bound": None, "llm_invalid_kinds": ""}]


def test_a_run_whose_every_answer_failed_is_a_failed_run() -> None:
    def res(requests: int, invalid: dict[str, int]) -> dict[str, object]:
        return {"decision": {"llm": {"requests": requests, "invalid": invalid}}}

    why = answers_all_failed(res(43, {"connection": 43}))
    assert why is not None and why.startswith("llm: all 43 answers invalid or missing "
                                              "(connection 43)")
    assert answers_all_failed(res(43, {"connection": 42})) is None
    assert answers_all_failed(res(0, {})) is None
    assert answers_all_failed({"decision": {}}) is None


def test_a_live_viewer_started_before_its_run_waits_for_the_runs_key(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import threading

    from tools.viewer.live import wait_for_key

    key = tmp_path / "run.key"
    with pytest.raises(ValueError, match=r"--key-file .*run.key: no such file after 0.3 s"):
        wait_for_key(key, timeout_s=0.3)
    assert "waiting for" in capsys.readouterr().err
    later = threading.Timer(0.3, lambda: key.write_text("ab" * 32 + "\n"))
    later.start()
    try:
        wait_for_key(key, timeout_s=30)  # returns once the run has written it
    finally:
        later.join()
    assert key.is_file()
