"""The command line as a new user meets it: help with defaults, --version, clear errors
for closed pipes and wrong paths, one scenario option, compare folders that accumulate,
group-readable files, and figures with fixed colours, CIs and seed counts."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarm.infra.atomic_files import atomic_write_text
from tools.commands.cli import _parser, main
from tools.runs.compare import read_csv

SWARM = str(Path(sys.executable).with_name("swarm"))


def _parsers(p: argparse.ArgumentParser, path: str = "swarm") -> list[tuple[str, argparse.ArgumentParser]]:
    out = [(path, p)]
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                out += _parsers(sp, f"{path} {name}")
    return out


def test_every_option_states_its_default() -> None:
    missing = []
    for path, p in _parsers(_parser()):
        fmt = p._get_formatter()
        for a in p._actions:
            if (not a.option_strings or a.nargs == 0
                    or isinstance(a, (argparse._HelpAction, argparse._VersionAction))):
                continue  # flags and positionals: nothing to default
            if a.required:
                continue
            text = fmt._get_help_string(a) or ""  # type: ignore[attr-defined]
            if "default" not in text.lower():
                missing.append(f"{path} {a.option_strings[0]}")
    assert not missing, "options whose help does not say the default: " + ", ".join(missing)


def test_top_level_help_describes_the_tool_and_version_prints(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "peer-to-peer swarm emulator" in text and "examples:" in text
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.startswith("swarm ")


@pytest.mark.slow
def test_a_closed_pipe_ends_quietly() -> None:
    p = subprocess.Popen([SWARM, "schema", "scenario"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    assert p.stdout is not None and p.stderr is not None
    p.stdout.close()  # the reader goes away before the first byte, as `| head` does later
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141
    assert "Traceback" not in err and err == ""


@pytest.mark.parametrize(("args", "says"), [
    (["scenario", "show", "no-such.json"], "no-such.json: cannot read scenario file"),
    (["run", "."], "is a folder"),
    (["plot", "completion", ".", "--out", "x.png"], "no result.json in it or below it"),
    (["view", "."], "no result.json"),
    (["scenario", "import", "no-such.csv", "--out", "x.json"], "no-such.csv: cannot read"),
])
def test_a_wrong_path_is_one_clear_line(args: list[str], says: str, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("swarm: error:")]
    assert len(errors) == 1 and says in errors[0] and "Traceback" not in err, err


def test_the_scenario_option_has_one_name_everywhere() -> None:
    p = _parser()
    assert p.parse_args(["run", "--scenario", "random_3"]).scenario_opt == "random_3"
    assert p.parse_args(["run", "random_3"]).scenario == "random_3"
    for flag in ("--scenario", "--scenarios"):
        assert p.parse_args(["compare", "--algos", "a", "--out", "o", flag, "x"]).scenarios == "x"
    for flag in ("--scenario", "--scenarios", "--datasets"):
        assert p.parse_args(["experiment", "interval", flag, "random_1"]).datasets == "random_1"


def test_compare_keeps_the_rows_of_an_earlier_grid_and_plots_ci_per_algorithm(
        tmp_path: Path) -> None:
    common = ["--scenarios", "random_10", "--limit-time", "15", "--jobs", "1", "--quiet",
              "--out", str(tmp_path)]
    assert main(["compare", "--algos", "hoas-paln", "--seeds", "0-1", *common]) == 0
    assert main(["compare", "--algos", "greedy", "--seeds", "0", *common]) == 0
    rows = read_csv(tmp_path / "runs.csv")
    assert sorted((r["algorithm"], r["seed"]) for r in rows) == [
        ("greedy", "0"), ("hoas-paln", "0"), ("hoas-paln", "1")]
    assert {r["algorithm"]: r["runs"] for r in read_csv(tmp_path / "summary.csv")} == {
        "hoas-paln": "2", "greedy": "1"}
    assert main(["plot", "completion", str(tmp_path), "--out", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").stat().st_size > 10_000
    # and a compare folder is not a run folder
    assert main(["plot", "trajectory", str(tmp_path)]) == 2


def test_completion_curves_are_means_with_a_confidence_interval() -> None:
    from tools.outputs.result_figures import completion_curves  # (matplotlib: not at collection)

    def res(seed: int, times: list[float]) -> dict[str, object]:
        return {"algorithm": "a", "seed": seed, "scenario": "s", "tasks_total": 4,
                "task_completion_times_min": times, "params": {"limit_time": 10.0}}
    c = completion_curves([res(0, [1.0, 2.0]), res(1, [1.0, 2.0, 3.0, 4.0])])["a"]
    assert c["runs"] == 2 and c["seeds"] == [0, 1]
    assert c["mean"][5] == pytest.approx(0.75) and c["ci95"][5] > 0  # 2/4 and 4/4 at t = 5
    assert c["mean"][0] == 0.0 and c["ci95"][0] == 0.0


def test_an_algorithm_has_one_colour_in_every_figure() -> None:
    from tools.outputs.result_figures import PALETTE, colour

    assert colour("hoas-paln") == PALETTE["hoas-paln"]
    assert len(set(PALETTE.values())) == len(PALETTE)  # no two built-ins share one
    assert colour("my-own") == colour("my-own")  # stable for names we do not know


def test_output_files_follow_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o002)
    try:
        path = atomic_write_text(tmp_path / "r.json", json.dumps({}))
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o664  # group-readable (and writable, as asked)
