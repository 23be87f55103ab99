"""The comparison figures tell the truth: their titles count scenarios and seeds, bands are
drawn only where n >= 3 (thin single runs below), no interval of a rate leaves [0, 1], one
seed says "n = 1", and two labelled folders of the same algorithm stay two lines."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from matplotlib.collections import PolyCollection

from tools.commands.cli import main
from tools.outputs.result_figures import collect_results, completion_figure, count_note, interval
from tools.runs.compare import rate_interval, read_csv, summarize

COMMON = ["--scenarios", "random_10", "--limit-time", "20", "--jobs", "1", "--quiet",
          "--transport", "memory"]


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cmp")
    assert main(["compare", "--algos", "hoas-paln", "--seeds", "0-1", *COMMON,
                 "--out", str(out)]) == 0
    return out


def test_a_rate_interval_stays_inside_0_1_and_one_run_has_none() -> None:
    m, lo, hi = rate_interval([0.9, 1.0, 1.0])
    assert 0.9 <= lo <= m <= hi <= 1.0
    assert rate_interval([0.0, 0.0, 0.1])[1] == 0.0
    assert rate_interval([0.7]) == (0.7, 0.7, 0.7)
    assert rate_interval([0.2, 0.5, 0.9]) == rate_interval([0.2, 0.5, 0.9])  # seeded
    assert interval([0.5, 0.6], rate=True) is None  # n = 2: no interval, runs drawn instead


def test_summary_gives_rates_an_interval_inside_0_1() -> None:
    rows = [{"algorithm": "a", "scenario": "s", "setting": "", "seed": k, "completion_rate": c,
             "weighted_completion_rate": c, "epoch_wall_s_mean": 0.01}
            for k, c in enumerate([0.95, 1.0, 1.0, 0.9])]
    (row,) = summarize(rows)
    assert row["completion_rate_ci95"] is None  # no symmetric ± for a rate
    assert 0.0 <= row["completion_rate_lo"] <= row["completion_rate_mean"] \
        <= row["completion_rate_hi"] <= 1.0
    assert row["epoch_wall_s_mean_ci95"] == 0.0  # times keep their Student-t half-width


def test_one_scenario_at_two_seeds_is_titled_so_and_has_no_band(two_seeds: Path) -> None:
    results = collect_results([two_seeds])
    assert count_note(results) == "1 scenario, 2 seeds"
    fig = completion_figure(results)
    ax = fig.axes[0]
    assert "1 scenario, 2 seeds" in ax.get_title()
    assert "2 scenarios" not in ax.get_title()
    assert not [c for c in ax.collections if isinstance(c, PolyCollection)]  # no band
    assert len(ax.lines) == 3  # the mean and each seed, thin
    assert [ln.get_linewidth() for ln in ax.lines[1:]] == [0.6, 0.6]
    summary = read_csv(two_seeds / "summary.csv")
    for r in summary:
        assert 0.0 <= float(r["completion_rate_lo"]) <= float(r["completion_rate_hi"]) <= 1.0


def test_two_labelled_folders_of_one_algorithm_are_two_lines(
        two_seeds: Path, tmp_path: Path) -> None:
    lossy = tmp_path / "short-range"
    assert main(["compare", "--algos", "hoas-paln", "--seeds", "0-2", *COMMON,
                 "--radius", "0.5", "--out", str(lossy)]) == 0
    results = collect_results([two_seeds, lossy], ["default", "radius 0.5"])
    fig = completion_figure(results, labelled=True)
    ax = fig.axes[0]
    names = [t.get_text() for t in ax.get_legend().get_texts()]
    assert names == ["default (n = 2)", "radius 0.5 (n = 3)"]
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 1  # only the line with 3 seeds has a band
    for path in bands[0].get_paths():
        ys = path.vertices[:, 1]
        assert ys.min() >= 0.0 and ys.max() <= 1.0
    out = tmp_path / "c.png"
    assert main(["plot", "completion", str(two_seeds), str(lossy), "--label", "default",
                 "--label", "radius 0.5", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert main(["plot", "completion", str(two_seeds), str(lossy), "--label", "x",
                 "--out", str(out)]) == 2  # one label for two folders: a clear error


def test_one_seed_reads_n_1_not_plus_minus_zero(tmp_path: Path) -> None:
    assert main(["compare", "--algos", "greedy", "--seeds", "0", *COMMON,
                 "--out", str(tmp_path)]) == 0
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r.md")]) == 0
    text = (tmp_path / "r.md").read_text()
    assert "(n = 1)" in text and "± 0.0" not in text
    doc = json.loads(next(tmp_path.rglob("result.json")).read_text())
    fig = completion_figure([doc])
    assert fig.axes[0].get_legend().get_texts()[0].get_text() == "greedy (n = 1)"


def test_the_experiment_figures_plot_the_critical_path_and_the_wall_time_apart(
        tmp_path: Path) -> None:
    from tools.outputs.result_figures import group_figure
    from tools.runs.experiment import run_experiment

    run = run_experiment("radius", tmp_path, seeds=[0, 1], algorithms=["hoas-paln"],
                         datasets=["random_10"], limit_time=10, jobs=1, progress=False)
    rows = run.outcome.rows
    fig = group_figure(run.group, rows)
    assert "1 scenario, 2 seeds" in fig.texts[0].get_text()  # the suptitle
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "decision latency (critical path, epoch median)" in labels
    assert "emulator wall time (epoch mean)" in labels
    lower = fig.axes[1]
    means = [ln for ln in lower.lines
             if ln.get_linestyle() in ("-", "--") and len(ln.get_xdata()) == 3]
    crit = [float(r["critical_s_p50"]) * 1e3 for r in rows]
    wall = [float(r["epoch_wall_s_mean"]) * 1e3 for r in rows]
    solid = next(ln for ln in means if ln.get_linestyle() == "-")
    dashed = next(ln for ln in means if ln.get_linestyle() == "--")
    assert min(crit) - 1e-9 <= min(solid.get_ydata()) <= max(solid.get_ydata()) <= max(crit) + 1e-9
    assert max(dashed.get_ydata()) <= max(wall) + 1e-9
    assert not lower.containers  # n = 2: no error bars, each run drawn


def test_runs_of_different_settings_are_not_pooled_unless_asked(
        two_seeds: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tools.outputs.result_figures import PoolingError

    lossy = tmp_path / "lossy"
    assert main(["compare", "--algos", "hoas-paln", "--seeds", "0-1", *COMMON,
                 "--out", str(lossy)]) == 0
    # the same algorithm, a loss of 0.3: one line of both would mix two settings
    for f in lossy.rglob("result.json"):
        doc = json.loads(f.read_text())
        doc["params"]["radio"]["loss"] = 0.3
        f.write_text(json.dumps(doc))
    results = collect_results([two_seeds, lossy])
    with pytest.raises(PoolingError, match=r"line 'hoas-paln' differ in radio.loss \(0.0 vs "
                                           r"0.3\).*--label.*--pool"):
        completion_figure(results)
    out = tmp_path / "c.png"
    assert main(["plot", "completion", str(two_seeds), str(lossy), "--out", str(out)]) == 2
    assert "differ in radio.loss" in capsys.readouterr().err
    fig = completion_figure(results, pool=True)  # asked for: said in the title
    title = fig.axes[0].get_title()
    assert "pooled on purpose over radio.loss" in title
    assert "95 % percentile bootstrap over runs" in title  # the interval method, named
    assert main(["plot", "completion", str(two_seeds), str(lossy), "--pool", "--out",
                 str(out)]) == 0


def test_a_comparison_of_two_scenarios_is_a_panel_per_scenario(tmp_path: Path) -> None:
    assert main(["compare", "--algos", "greedy,hoas-paln", "--scenarios", "random_10,random_12",
                 "--seeds", "0", "--limit-time", "10", "--jobs", "1", "--quiet", "--out",
                 str(tmp_path)]) == 0
    fig = completion_figure(collect_results([tmp_path]))
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title().split(":")[0] for ax in panels] == ["random_10", "random_12"]
    for ax in panels:
        assert sorted(t.get_text() for t in ax.get_legend().get_texts()) == [
            "greedy (n = 1)", "hoas-paln (n = 1)"]
        assert ax.get_xlabel() == "simulated time (min)"


def test_the_latency_axis_is_logarithmic_and_no_algorithm_is_grey(tmp_path: Path) -> None:
    from matplotlib.colors import to_rgb

    from tools.outputs.result_figures import PALETTE, group_figure
    from tools.runs.experiment import run_experiment

    run = run_experiment("radius", tmp_path, seeds=[0], algorithms=["greedy", "hoas-paln"],
                         datasets=["random_10"], limit_time=10, jobs=1, progress=False)
    fig = group_figure(run.group, run.outcome.rows)
    lower = fig.axes[len(fig.axes) // 2]
    assert lower.get_yscale() == "log" and "log scale" in lower.get_ylabel()
    assert "(share of tasks)" in fig.axes[0].get_ylabel()
    for name, c in PALETTE.items():  # the keys of the line styles are grey: no row is
        r, g, b = to_rgb(c)
        assert max(r, g, b) - min(r, g, b) > 0.08 or name == "oracle", name
    # n = 1 per point: its wall time is drawn hollow and the legend says why
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(lb.startswith("hollow: wall time of n = 1") for lb in labels)
    assert "95 % intervals: percentile bootstrap" in fig.texts[0].get_text() or \
        "no interval below n = 3" in fig.texts[0].get_text()
