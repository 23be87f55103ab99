"""`swarm compare`, `swarm experiment` and the plots, on tiny grids (plumbing, not results)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import swarm_here
from tools.commands.cli import main
from tools.runs.compare import Cell, ci95, parse_seeds, read_csv, result_index, run_grid
from tools.runs.experiment import (
    GROUP_NAMES,
    cells_of,
    groups,
    plot_experiment,
    run_experiment,
    write_group_markdown,
)


def test_seed_lists_and_ranges() -> None:
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("3,1,1") == [1, 3]
    with pytest.raises(ValueError, match=r"expected e\.g\."):
        parse_seeds("4-1")


def test_confidence_interval_uses_student_t() -> None:
    m, h = ci95([1.0, 2.0, 3.0])
    assert m == 2.0 and h == pytest.approx(4.302653 * 1.0 / 3**0.5, rel=1e-5)
    assert ci95([5.0]) == (5.0, 0.0)


@pytest.mark.slow
def test_grid_writes_one_row_per_run_a_summary_and_resumes(tmp_path: Path) -> None:
    cells = [Cell(a, "random_10", s, "limit_time=10", (("limit_time", 10.0),))
             for a in ("hoas-paln", "hoas-raln") for s in (0, 1)]
    first = run_grid(cells, tmp_path, jobs=2, progress=False)
    assert not first.failures and first.resumed == 0
    rows = read_csv(tmp_path / "runs.csv")
    assert [(r["algorithm"], r["seed"]) for r in rows] == [
        ("hoas-paln", "0"), ("hoas-paln", "1"), ("hoas-raln", "0"), ("hoas-raln", "1")]
    summary = read_csv(tmp_path / "summary.csv")
    assert [(r["algorithm"], r["runs"]) for r in summary] == [("hoas-paln", "2"),
                                                             ("hoas-raln", "2")]
    assert {"completion_rate_mean", "completion_rate_ci95", "rounds_mean_mean"} <= set(summary[0])
    again = run_grid(cells, tmp_path, progress=False)
    assert again.resumed == 4
    assert [r["schedule_digest"] for r in read_csv(tmp_path / "runs.csv")] == [
        r["schedule_digest"] for r in rows]


def test_a_grid_copies_an_identical_run_of_another_grid_instead_of_running_it(
        tmp_path: Path) -> None:
    # the same run under two settings' names (an explicit default is the default)
    a = [Cell("hoas-paln", "random_10", 0, "limit_time=10", (("limit_time", 10.0),))]
    b = [Cell("hoas-paln", "random_10", 0, "interval=5", (("limit_time", 10.0),
                                                         ("interval", 5.0))),
         Cell("hoas-paln", "random_10", 1, "interval=5", (("limit_time", 10.0),
                                                         ("interval", 5.0)))]
    first = run_grid(a, tmp_path / "g1", jobs=1, progress=False)
    index = result_index([tmp_path / "g1"])
    assert len(index) == 1
    second = run_grid(b, tmp_path / "g2", jobs=1, progress=False, reuse=index)
    assert not second.failures and second.reused == 1 and second.resumed == 1
    assert second.rows[0]["schedule_digest"] == first.rows[0]["schedule_digest"]
    copied = b[0].folder(tmp_path / "g2")
    assert sorted(f.name for f in copied.iterdir()) == sorted(
        f.name for f in a[0].folder(tmp_path / "g1").iterdir())
    # a damaged source is not copied: the run is made again
    (a[0].folder(tmp_path / "g1") / "result.json").write_text("{")
    third = run_grid(b[:1], tmp_path / "g3", jobs=1, progress=False,
                     reuse={k: v for k, v in index.items()})
    assert third.reused == 0 and third.resumed == 0 and not third.failures
    assert third.rows[0]["schedule_digest"] == first.rows[0]["schedule_digest"]


def test_a_failing_run_is_reported_and_the_others_are_kept(tmp_path: Path) -> None:
    cells = [Cell("hoas-paln", "random_10", 0, "x", (("limit_time", 10.0),)),
             Cell("hoas-paln", "no-such-scenario.json", 0)]
    out = run_grid(cells, tmp_path, jobs=1, progress=False)
    assert len(out.rows) == 1 and len(out.failures) == 1
    assert "no such scenario file" in out.failures[0][1]


def test_compare_command_and_its_markdown_report(tmp_path: Path) -> None:
    assert main(["compare", "--algos", "hoas-paln,hoas-raln", "--scenarios", "random_10",
                 "--seeds", "0-1", "--limit-time", "10", "--jobs", "1", "--quiet", "--out",
                 str(tmp_path)]) == 0
    assert len(read_csv(tmp_path / "runs.csv")) == 4
    assert main(["report", str(tmp_path), "--command", "swarm compare X",
                 "--out", str(tmp_path / "r.md")]) == 0
    md = (tmp_path / "r.md").read_text()
    assert md.startswith("Produced by `swarm compare X`")
    assert "### random_10 (limit_time=10, 2 seeds)" in md
    assert md.index("| hoas-raln |") < md.index("| hoas-paln |")
    assert main(["compare", "--algos", "nope", "--out", str(tmp_path / "x")]) == 2


def test_every_paper_group_and_analysis_is_defined() -> None:
    g = groups()
    assert list(g) == ["interval", "limit", "scale", "agents", "cost-power", "radius",
                       "coupling", "paln-vs-raln", "dim-reduction", "radios"]
    assert tuple(g) == GROUP_NAMES  # (the command line's help names them without building them)
    scen = {p.scenario for panel in g["scale"].panels for p in panel.points}
    assert scen == {f"random_{k}" for k in range(1, 10)}
    assert {p.scenario for panel in g["cost-power"].panels for p in panel.points} == (
        {"random_1"} | {f"random_{k}" for k in range(18, 28)})
    cells = cells_of(g["interval"], ["a"], [0, 1])
    assert len(cells) == 4 * 3 * 2


def test_a_tiny_experiment_writes_csvs_and_a_plot(tmp_path: Path) -> None:
    run = run_experiment("radius", tmp_path, seeds=[0], algorithms=["hoas-paln", "hoas-raln"],
                         datasets=["random_10"], limit_time=10, jobs=1, progress=False)
    assert not run.outcome.failures
    assert len(read_csv(run.out / "runs.csv")) == 6
    assert plot_experiment(run) == run.out / "radius.png"
    assert (run.out / "radius.png").stat().st_size > 10_000
    md = write_group_markdown("radius", run.out)
    assert md == run.out / "radius.md"
    text = md.read_text()
    assert "**random_10** (Radius (km)): completion" in text
    assert "| hoas-paln | " in text and "| **upper bound** | " in text
    gap = next(line for line in text.splitlines() if line.startswith("| gap, best row"))
    assert len(gap.split("|")) == 6 and "-" not in gap.split("|")[2]  # 3 radii, numbers
    bars = run_experiment("paln-vs-raln", tmp_path, seeds=[0], datasets=["random_10"],
                          limit_time=10, jobs=1, progress=False)
    assert plot_experiment(bars) == bars.out / "paln-vs-raln.png"
    table = write_group_markdown("paln-vs-raln", bars.out).read_text()  # type: ignore[union-attr]
    row = next(line for line in table.splitlines() if line.startswith("| hoas-paln |"))
    assert len(row.split("|")) == 10 and " - " not in row  # critical path, CPU, wall, km
    assert write_group_markdown("limit", tmp_path / "none") is None


def test_a_group_reuses_the_bounds_another_group_solved(tmp_path: Path) -> None:
    first = run_experiment("radius", tmp_path, seeds=[0], algorithms=["greedy"],
                           datasets=["random_10"], limit_time=10, jobs=1, progress=False)
    cache = json.loads((first.out / "bounds.json").read_text())
    assert len(cache) == 1
    (key, doc), = cache.items()
    doc["upper_bound"] = 0.5  # marked: a solve would give the real value instead
    (first.out / "bounds.json").write_text(json.dumps({key: doc}))
    second = run_experiment("interval", tmp_path, seeds=[0], algorithms=["greedy"],
                            datasets=["random_10"], limit_time=10, jobs=1, progress=False)
    rows = read_csv(second.out / "runs.csv")
    at5 = [r for r in rows if r["setting"].startswith("interval=5")]
    assert at5 and all(float(r["upper_bound"]) == 0.5 for r in at5)  # taken, not solved


def test_unknown_experiment_lists_the_groups(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="valid: all, interval, limit"):
        run_experiment("nope", tmp_path, seeds=[0])


def test_trajectory_and_completion_plots(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert main(["run", "random_10", "--limit-time", "30", "--quiet", "--out", str(run)]) == 0
    assert json.loads((run / "scenario.json").read_text())["name"] == "random_10-s0"
    assert main(["plot", "trajectory", str(run)]) == 0
    assert (run / "trajectory.png").stat().st_size > 10_000
    assert main(["plot", "completion", str(run), "--out", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").exists()


def test_quick_leaves_out_taxi_unless_asked() -> None:
    from tools.runs.experiment import DATASETS, QUICK_DATASETS

    assert "taxi" in DATASETS and "taxi" not in QUICK_DATASETS
    assert set(QUICK_DATASETS) == set(DATASETS) - {"taxi"}


def test_a_param_reaches_only_its_algorithms_rows_and_bad_ones_are_one_line(
        tmp_path: Path) -> None:
    base = ["compare", "--algos", "greedy,hoas-paln", "--scenarios", "random_10", "--seeds",
            "0", "--limit-time", "15", "--jobs", "1", "--quiet", "--bound", "off"]
    p = swarm_here(*base, "--param", "hoas-paln.tau=2.5", "--param", "hoas-paln.max_rounds=7",
                   "--out", str(tmp_path / "g"))
    assert p.returncode == 0, p.stderr
    used = {r.parent.parent.name: json.loads(r.read_text())["params"]["algorithm"]
            for r in (tmp_path / "g").rglob("result.json")}
    assert used["hoas-paln"]["tau"] == 2.5 and used["hoas-paln"]["max_rounds"] == 7
    assert "tau" not in used["greedy"]
    for extra, says in ((["--param", "llm.model=x"], "--param llm.model: llm is not one of "
                                                     "--algos (greedy, hoas-paln)"),
                        (["--param", "hoas-paln.nope=1"], "nope"),
                        (["--param", "hoas-paln.tau=-1"], "tau")):
        p = swarm_here(*base, *extra, "--out", str(tmp_path / "bad"))
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
        assert p.stderr.strip().count("\n") == 0 and says in p.stderr, p.stderr
    p = swarm_here(*base, "--param", "tau=2", "--out", str(tmp_path / "bad"))
    assert p.returncode == 2 and "expected ALGO.NAME=VALUE" in p.stderr
    # an integer longer than Python reads (4,300 digits) was argparse's "invalid name_value
    # value: '...'" echoing all of it
    p = swarm_here(*base, "--param", "hoas-paln.max_rounds=" + "9" * 5000, "--out",
                   str(tmp_path / "bad"))
    assert p.returncode == 2 and p.stderr.strip().splitlines()[-1] == (
        "swarm compare: error: argument --param: hoas-paln.max_rounds: a number of 5,000 "
        "characters, too long to be any parameter's value"), p.stderr[-500:]
    assert not (tmp_path / "bad").exists()


def test_the_radios_group_runs_every_row_under_every_radio_with_decisions_in_the_world(
        tmp_path: Path) -> None:
    from tools.runs.experiment import RADIO_ROWS, RADIOS, group_rows

    g = groups()["radios"]
    assert [p.title for p in g.panels] == list(RADIOS)
    assert group_rows(g, quick=True) == RADIO_ROWS  # every decentralized row, quick or not
    # but in the whole quick set (experiment all --quick), the core rows as the line groups
    assert group_rows(g, quick=True, whole_set=True) == ("hoas-paln", "hoas-raln", "greedy")
    assert group_rows(g, whole_set=True) == RADIO_ROWS
    llm = {"llm": {"endpoint": "http://127.0.0.1:9/v1", "model": "m"}}
    assert group_rows(g, algo_params=llm) == (*RADIO_ROWS, "llm")
    run = run_experiment("radios", tmp_path, seeds=[0], algorithms=["greedy", "hoas-paln"],
                         limit_time=40, jobs=1, progress=False, bound="off")
    assert not run.outcome.failures
    rows = read_csv(run.out / "runs.csv")
    assert {(r["algorithm"], r["setting"]) for r in rows} == {
        (a, f"radio={r}") for a in ("greedy", "hoas-paln") for r in RADIOS}
    by = {(r["algorithm"], r["setting"]): r for r in rows}
    assert float(by[("greedy", "radio=ideal")]["collision_share"]) == 0.0
    assert any(float(by[(a, f"radio={r}")]["collision_share"]) > 0.0
               for a in ("greedy", "hoas-paln") for r in RADIOS if r != "ideal")
    assert float(by[("greedy", "radio=lora-sf12")]["airtime_busiest_s"]) > 1.0
    doc = json.loads((run.out / "runs/random_1/radio-wifi-bursty/greedy/seed0/result.json")
                     .read_text())
    assert doc["params"]["decision_time"] == "world"
    assert doc["channel"]["profile"] == "wifi-bursty"
    assert plot_experiment(run) == run.out / "radios.png"
    text = write_group_markdown("radios", run.out).read_text()  # type: ignore[union-attr]
    for r in RADIOS:
        table = text.split(f"**{r}**")[1].split("**")[0]
        assert "| greedy | " in table and "| hoas-paln | " in table
