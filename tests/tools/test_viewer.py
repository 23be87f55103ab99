"""The replay page: self-contained, and right in a real headless browser (Debian's
chromium over the DevTools protocol, tests/browser.py; skipped where chromium is absent).

With SWARM_SCREENSHOTS=1 the tests also write the screenshots of docs/viewer.md
(docs/img/viewer-*.png) from the runs they make, and docs/img/experiment-figure.png (the
experiment figures of docs/ in the browser); a normal test run writes nothing there.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import re
from pathlib import Path

import pytest

from tests.browser import Browser, Page
from tests.helpers import REPO_ROOT
from tools.commands.cli import main
from tools.viewer.negotiation import read_negotiation
from tools.viewer.replay import replay_data

DOCS_IMG = REPO_ROOT / "docs" / "img"


def screenshot(page: Page, name: str) -> None:
    """docs/img/NAME.png from this test's page, only when SWARM_SCREENSHOTS=1."""
    if os.environ.get("SWARM_SCREENSHOTS") == "1":
        page.screenshot(DOCS_IMG / f"{name}.png")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    assert main(["run", "random_10", "--transport", "memory", "--limit-time", "40", "--quiet",
                 "--out", str(out)]) == 0
    assert main(["view", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def nego_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Random_1's first two hours: neighbourhoods that talk and tasks done, recorded with
    --negotiation (for docs/viewer.md's screenshots, its example: the whole mission)."""
    out = tmp_path_factory.mktemp("nego")
    span = [] if os.environ.get("SWARM_SCREENSHOTS") == "1" else ["--limit-time", "120"]
    assert main(["run", "random_1", "--transport", "memory", *span, "--quiet",
                 "--out", str(out)]) == 0
    assert main(["view", str(out), "--negotiation"]) == 0
    return out


def _positions_at(run_dir: Path, t: float) -> dict[int, tuple[float, float, bool]]:
    with (run_dir / "trajectory.csv").open(newline="") as f:
        return {int(r["agent"]): (float(r["x"]), float(r["y"]), r["online"] == "true")
                for r in csv.DictReader(f) if float(r["t_min"]) == t}


def _same_positions(got: list[list[object]], want: dict[int, tuple[float, float, bool]]) -> None:
    have = {a: (x, y, on) for a, x, y, on in got}  # type: ignore[misc]
    assert have.keys() == want.keys()
    for a, (x, y, on) in want.items():
        assert have[a][0] == pytest.approx(x, abs=1e-4) and have[a][1] == pytest.approx(y, abs=1e-4)
        assert have[a][2] == on


def test_the_page_is_one_file_that_needs_no_network(run_dir: Path) -> None:
    page = (run_dir / "replay.html").read_text()
    assert "http:" not in page and "https:" not in page
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", page)
    data = replay_data(run_dir)
    assert len(data["frames"]) == len(data["times"]) == 9  # epochs at 0, 5, ..., 35 and the end
    assert len(data["epochs"]) == 8 and len(data["agents"]) == 60


@pytest.mark.parametrize("epoch", [0, 5])
def test_the_url_opens_the_epoch_asked_for_with_its_positions(
        run_dir: Path, browser: Browser, epoch: int) -> None:
    page = browser.new_page(f"file://{run_dir / 'replay.html'}#epoch={epoch}")
    state = page.state()
    result = json.loads((run_dir / "result.json").read_text())
    t = result["epochs"][epoch]["t_min"]
    assert state["epoch"] == epoch and state["t_min"] == t
    _same_positions(state["positions"], _positions_at(run_dir, t))
    # one numbering everywhere: the page's epoch is result.json's and the URL's, from 0
    assert page.eval("document.getElementById('f-epoch').textContent") == f"{epoch} of 0-7"
    # the decision latency is the critical path; the wall time is labelled the emulator's
    labels = page.eval("[...document.querySelectorAll('td')].map(td => td.textContent)")
    assert "decision latency (critical path)" in labels and "emulator wall time" in labels
    crit = result["epochs"][epoch]["critical_s"]
    assert f"{1000 * crit:.2f} ms" in labels
    assert page.eval("document.getElementById('errors').textContent") == ""
    assert page.errors == []


def test_stepping_shows_each_epochs_positions_and_the_controls_work(
        run_dir: Path, browser: Browser) -> None:
    page = browser.new_page(f"file://{run_dir / 'replay.html'}#epoch=0")
    result = json.loads((run_dir / "result.json").read_text())
    assert page.state()["epoch"] == 0
    page.click("#fwd")
    page.key("ArrowRight")
    page.key("ArrowRight")
    state = page.state()
    assert state["epoch"] == 3
    _same_positions(state["positions"], _positions_at(run_dir, result["epochs"][3]["t_min"]))
    page.key("ArrowLeft")
    assert page.state()["epoch"] == 2
    # speed: at 16 epochs/s the play reaches the end frame (no fixed sleep: a condition)
    page.eval("document.getElementById('speed').value = '16'")
    page.click("#play")
    page.wait_for("JSON.parse(document.getElementById('state').textContent).index === 8", 10)
    # zoom in around the map's centre: the scale grows, every position stays the same
    before = page.state()["view"]["s"]
    page.eval("document.getElementById('map').dispatchEvent(new WheelEvent('wheel', "
              "{deltaY: -400, clientX: 300, clientY: 300, bubbles: true, cancelable: true}))")
    assert page.state()["view"]["s"] > 1.5 * before
    page.click("#reset")
    assert page.state()["view"]["s"] == pytest.approx(before)
    # the legend's swatches are the markers' shapes: a disc, a square, a diamond
    shapes = page.eval("[...document.querySelectorAll('#legend svg > *')].slice(0, 3)"
                       ".map(e => e.tagName)")
    assert shapes == ["circle", "rect", "path"]
    assert page.errors == []
    # a click on an agent selects it (its radio range is drawn), a click on nothing clears
    page.click("#first")
    for _ in range(3):
        page.key("ArrowRight")
    a, x, y, _on = next(p for p in page.state()["positions"] if p[3])
    px, py = page.eval(f"(() => {{ const b = document.getElementById('map')"
                       f".getBoundingClientRect(); return [b.left + X({x}), b.top + Y({y})]; }})()")
    for kind in ("mousePressed", "mouseReleased"):
        page.call("Input.dispatchMouseEvent", type=kind, x=px, y=py, button="left",
                  clickCount=1)
    assert page.state()["selected"] == [a]
    for kind in ("mousePressed", "mouseReleased"):
        page.call("Input.dispatchMouseEvent", type=kind, x=px + 200, y=py + 200 if py < 400
                  else py - 200, button="left", clickCount=1)
    assert page.state()["selected"] == []
    page.eval("console.error('probe')")  # and the error collector does see errors
    page.wait_for("true")
    assert page.errors == ["console: probe"]


def test_the_negotiation_view_shows_the_recorded_proposals_of_a_round(
        nego_dir: Path, browser: Browser) -> None:
    rec = read_negotiation(nego_dir)
    assert rec is not None and rec["schedule_digest"] == json.loads(
        (nego_dir / "result.json").read_text())["schedule_digest"]
    # the epoch with the most links, the agent that hears the most there, a middle round
    ep = max(rec["epochs"], key=lambda e: (sum(len(ph["links"]) for ph in e["phases"]),
                                           -e["epoch"]))
    heard: dict[int, set[int]] = {}
    for ph in ep["phases"]:
        for r, s in ph["links"]:
            heard.setdefault(r, set()).add(s)
    agent = max(heard, key=lambda a: (len(heard[a]), -a))
    rnd = len(ep["phases"]) // 2
    page = browser.new_page(f"file://{nego_dir / 'replay.html'}"
                            f"#epoch={ep['epoch']}&agent={agent}&round={rnd}")
    nego = page.state()["negotiation"]
    assert nego["epoch"] == ep["epoch"] and nego["agent"] == agent and nego["round"] == rnd
    hood = {agent} | {s for ph in ep["phases"] for r, s in ph["links"] if r == agent} \
        | {r for ph in ep["phases"] for r, s in ph["links"] if s == agent}
    assert set(nego["neighbourhood"]) == hood and len(hood) > 1
    sent = {a: [t, body] for a, t, body in ep["phases"][rnd]["sent"]}
    for a, typ, body in nego["proposals"]:
        assert [typ, body] == sent.get(a, [None, None])
    # and the page shows them: one table row per neighbour, with that round's message
    rows = page.eval("[...document.querySelectorAll('#nego-body tr[data-agent]')]"
                     ".map(r => [Number(r.dataset.agent), r.children[1].textContent])")
    assert [a for a, _ in rows] == sorted(hood)
    for a, text in rows:
        if a in sent:
            assert text.startswith(sent[a][0]) and json.dumps(sent[a][1],
                                                              separators=(",", ":")) in text
    # the per-phase timeline counts every message sent in each phase of the epoch
    timeline = nego["timeline"]
    assert [sent for sent, _changed in timeline] == [len(ph["sent"]) for ph in ep["phases"]]
    # the proposals' points are marked on the map: each neighbour's latest point as of the
    # phase, the picked agent's among them, at the point's coordinates in scenario.json
    scen = json.loads((nego_dir / "scenario.json").read_text())
    where = {("task", t["id"]): (t["x"], t["y"]) for t in scen["tasks"]} | {
        ("charge", c["id"]): (c["x"], c["y"]) for c in scen["charges"]}
    latest: dict[int, dict[str, int]] = {}
    for ph in ep["phases"][:rnd + 1]:
        for a, _t, body in ph["sent"]:
            if a in hood and isinstance(body, dict) and "point" in body:
                latest[a] = body
    want = {a: where[("task" if b["side"] == 1 else "charge", b["point"])]
            for a, b in latest.items() if b["point"] >= 0}
    marked = {a: (x, y) for a, x, y, _mine in nego["marked"]}
    assert marked.keys() <= want.keys() and marked
    if agent in want:
        assert agent in marked
    for a, (x, y) in marked.items():
        assert (x, y) == pytest.approx(want[a])
    # stepping the round slider moves to the next round's proposals
    page.eval(f"const r = document.getElementById('round'); r.value = '{rnd + 1}'; "
              f"r.dispatchEvent(new Event('input'))")
    assert page.state()["negotiation"]["round"] == rnd + 1
    page.eval(f"const r2 = document.getElementById('round'); r2.value = '{rnd}'; "
              f"r2.dispatchEvent(new Event('input'))")
    assert page.errors == []
    screenshot(page, "viewer-negotiation")


def test_two_runs_play_side_by_side_at_the_same_epoch(
        run_dir: Path, nego_dir: Path, browser: Browser, tmp_path: Path) -> None:
    other = tmp_path / "lossy"
    assert main(["run", "random_10", "--transport", "memory", "--limit-time", "40", "--quiet",
                 "--loss", "0.3", "--out", str(other)]) == 0
    out = tmp_path / "two.html"
    assert main(["view", str(run_dir), str(other), "--label", "loss 0", "--label", "loss 0.3",
                 "--out", str(out)]) == 0
    page = browser.new_page(f"file://{out}#epoch=4")
    state = page.state()
    assert [r["epoch"] for r in state["runs"]] == [4, 4]
    # one completion plot, both runs on it (run 2 dashed, a key for each)
    assert page.eval("document.querySelectorAll('canvas.curve').length") == 1
    t = state["runs"][0]["t_min"]
    assert state["runs"][1]["t_min"] == t
    _same_positions(state["runs"][0]["positions"], _positions_at(run_dir, t))
    _same_positions(state["runs"][1]["positions"], _positions_at(other, t))
    page.key("ArrowRight")
    assert [r["epoch"] for r in page.state()["runs"]] == [5, 5]
    assert page.eval("document.querySelectorAll('canvas.map').length") == 2
    assert page.errors == []


def _at_1400x900(page: Page) -> None:
    page.call("Emulation.setDeviceMetricsOverride", width=1400, height=900,
              deviceScaleFactor=1, mobile=False)


def test_the_two_run_view_has_its_negotiation_above_the_fold_and_writes_beside_the_runs(
        run_dir: Path, nego_dir: Path, browser: Browser, tmp_path: Path) -> None:
    other = tmp_path / "lossy"
    assert main(["run", "random_10", "--transport", "memory", "--limit-time", "40", "--quiet",
                 "--loss", "0.3", "--out", str(other)]) == 0
    a = tmp_path / "loss0"
    a.mkdir()
    for f in run_dir.iterdir():
        if f.name != "replay.html":
            (a / f.name).write_bytes(f.read_bytes())
    assert main(["view", str(a), str(other), "--negotiation", "--label", "loss 0", "--label",
                 "loss 0.3"]) == 0
    out = tmp_path / "loss0-vs-lossy.html"  # beside the runs, in neither's folder
    assert out.is_file() and not (a / "replay.html").exists()
    assert (a / "negotiation.json").is_file() and (other / "negotiation.json").is_file()
    page = browser.new_page("about:blank")
    _at_1400x900(page)
    page.goto(f"file://{out}")
    top = page.eval("document.getElementById('nego').getBoundingClientRect().top")
    assert 0 < top < 900 - 150, top  # its head, slider and timeline show without scrolling
    title = page.eval("document.getElementById('nego-title').textContent")
    assert title == "negotiation of run 1: loss 0 (hoas-paln)"
    state = page.state()
    assert state["negotiation"]["run"] == 0 and state["runs"][0]["epoch"] == state["epoch"]
    assert page.errors == []
    screenshot(page, "viewer-two-runs")


def _opening_epoch(folder: Path) -> int:
    """The epoch the page opens at: the first with at least half as many agents online as
    the busiest frame."""
    online: dict[float, int] = {}
    with (folder / "trajectory.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            online[float(r["t_min"])] = online.get(float(r["t_min"]), 0) + (r["online"] == "true")
    result = json.loads((folder / "result.json").read_text())
    most = max(online.values())
    return next(e["epoch"] for e in result["epochs"]
                if online[e["t_min"]] > 0 and 2 * online[e["t_min"]] >= most)


def test_the_replay_opens_on_a_map_with_agents_and_shows_what_an_agent_is_doing(
        nego_dir: Path, browser: Browser) -> None:
    page = browser.new_page("about:blank")
    _at_1400x900(page)
    page.goto(f"file://{nego_dir / 'replay.html'}")
    state = page.state()
    want = _opening_epoch(nego_dir)
    assert want > 0 and state["epoch"] == want
    assert sum(on for *_, on in state["positions"]) > 0
    assert state["markers"] >= 5  # markers sized for a 640 px map, not 4 px dots
    assert page.errors == []
    screenshot(page, "viewer")
    # click an online agent: the inspector and the hover line say its energy and target,
    # as trajectory.csv has them at that time
    rows = {int(r["agent"]): r for r in csv.DictReader((nego_dir / "trajectory.csv").open())
            if float(r["t_min"]) == state["t_min"]}
    a, x, y, _on = next(p for p in state["positions"] if p[3] and rows[p[0]]["target"])
    px, py = page.eval(f"(() => {{ const b = document.getElementById('map')"
                       f".getBoundingClientRect(); return [b.left + X({x}), b.top + Y({y})]; }})()")
    page.call("Input.dispatchMouseEvent", type="mouseMoved", x=px, y=py)
    hover = page.eval("document.getElementById('hover').textContent")
    assert f" {a}: " in hover and f"target {rows[a]['target'].replace(':', ' ')}" in hover
    for kind in ("mousePressed", "mouseReleased"):
        page.call("Input.dispatchMouseEvent", type=kind, x=px, y=py, button="left", clickCount=1)
    ins = page.state()["inspector"]
    assert ins["agent"] == a and ins["target"] == rows[a]["target"]
    assert ins["status"] == rows[a]["status"]
    if rows[a]["kind"] == "uav":
        assert ins["energy"] == pytest.approx(float(rows[a]["energy"]), abs=1e-3)
    else:
        assert ins["energy"] is None and "no energy limit" in hover
    assert ins["messages"], "the negotiation is recorded: the inspector lists its messages"
    assert not page.eval("document.getElementById('inspector').hidden")
    assert page.errors == []


def test_view_of_a_folder_without_a_run_is_a_clear_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", str(tmp_path)]) == 2
    assert "no result.json" in capsys.readouterr().err
    assert main(["view", str(tmp_path), str(tmp_path), str(tmp_path)]) == 2
    assert "one run folder, or two" in capsys.readouterr().err
    assert main(["view"]) == 2
    assert "give a run folder" in capsys.readouterr().err


def test_labels_that_are_not_one_per_folder_are_a_clear_error(
        run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # (`--label a,b` for two folders was an IndexError's traceback)
    for given, folders in ((["a,b"], 2), (["a", "b"], 1)):
        assert main(["view", *[str(run_dir)] * folders, *(x for g in given for x in
                                                          ("--label", g)),
                     "--out", str(tmp_path / "v.html")]) == 2
        err = capsys.readouterr().err
        assert err.strip() == (f"swarm: error: --label: {len(given)} labels for {folders} "
                               f"folders (give one --label per folder, in the same order)"), err
    assert not (tmp_path / "v.html").exists()


def test_a_negotiation_record_that_is_not_one_is_a_clear_error(
        run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    for name in ("result.json", "scenario.json", "trajectory.csv"):
        (bad / name).write_bytes((run_dir / name).read_bytes())
    (bad / "negotiation.json").write_text('{"format": "something else"}')
    assert main(["view", str(bad)]) == 2  # not in the folder's checksummed set
    assert "negotiation.json: not written with" in capsys.readouterr().err
    doc = json.loads((bad / "result.json").read_text())  # in the set, but not a record
    doc["files"]["negotiation.json"] = hashlib.sha256(
        (bad / "negotiation.json").read_bytes()).hexdigest()
    (bad / "result.json").write_text(json.dumps(doc))
    assert main(["view", str(bad)]) == 2
    assert "not a negotiation record" in capsys.readouterr().err


@pytest.fixture(scope="module")
def wifi_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Random_1 for 40 minutes under wifi, its negotiation recorded."""
    out = tmp_path_factory.mktemp("wifi")
    assert main(["run", "random_1", "--transport", "memory", "--limit-time", "40", "--quiet",
                 "--radio", "wifi", "--out", str(out)]) == 0
    assert main(["view", str(out), "--negotiation"]) == 0
    return out


def _pixels(page: Page, x: float, y: float, half: int = 6) -> list[list[int]]:
    """The map's RGBA pixels around the km position (x, y)."""
    return page.eval(  # type: ignore[no-any-return]
        f"(() => {{ const c = document.getElementById('map'), g = c.getContext('2d');"
        f" const d = g.getImageData(Math.round(X({x})) - {half}, Math.round(Y({y})) - {half},"
        f" {2 * half + 1}, {2 * half + 1}).data; const out = [];"
        f" for (let i = 0; i < d.length; i += 4) out.push([d[i], d[i + 1], d[i + 2], d[i + 3]]);"
        f" return out; }})()")


def test_a_wifi_run_draws_its_links_by_delivery_and_its_collisions_at_the_receivers(
        wifi_dir: Path, browser: Browser) -> None:
    chan = json.loads((wifi_dir / "channel.json").read_text())
    rec = read_negotiation(wifi_dir)
    assert chan["profile"] == "wifi" and rec is not None
    # the epoch with the most collisions, and its phase with the most
    ep = max(chan["epochs"], key=lambda e: (sum(n for _r, n in e["collisions"]), -e["epoch"]))
    assert ep["collisions"] and ep["links"]
    ratios = {round(d / n, 2) for _s, _r, n, d in ep["links"]}
    assert len(ratios) > 1  # links that get through more and less often
    phases = next(e for e in rec["epochs"] if e["epoch"] == ep["epoch"])["phases"]
    hit = max(phases, key=lambda p: (len(p.get("collisions", [])), -p["phase"]))
    assert hit["collisions"]
    page = browser.new_page(f"file://{wifi_dir / 'replay.html'}#epoch={ep['epoch']}"
                            f"&round={hit['phase']}")
    state = json.loads(page.eval("document.getElementById('channel-state').textContent"))
    assert state["links"] == len(ep["links"]) and state["colours"] > 1
    assert state["phase"] == hit["phase"] and state["collisions"] == len(hit["collisions"])
    # the marks are on the map: a red cross at a receiver of the phase's collisions
    positions = {a: (x, y) for a, x, y, _on in page.state()["positions"]}
    rx, ry = positions[hit["collisions"][0][0]]
    assert any(r > 180 and g < 40 and b < 40 for r, g, b, _a in _pixels(page, rx, ry))
    # the negotiation view's time axis: each message phase's air and queueing (every
    # phase delivered: the epoch's last phase is sent but never delivered)
    air = state["air"]
    assert air["epoch"] == ep["epoch"] and air["phases"] == len(phases) - 1
    assert air["phases"] == sum("air_s" in p for p in phases)
    assert all(a > 0 for a in air["air_s"]) and page.eval(
        "!document.getElementById('nego-air').hidden")
    # links off: nothing drawn, the crosses gone with them
    page.eval("const s = document.getElementById('links'); s.value = 'off'; "
              "s.dispatchEvent(new Event('change'))")
    off = json.loads(page.eval("document.getElementById('channel-state').textContent"))
    assert off["links"] == 0 and off["collisions"] == 0
    assert page.errors == []


def test_an_ideal_run_has_a_channel_record_of_whole_links_and_no_collisions(
        run_dir: Path) -> None:
    data = replay_data(run_dir)
    assert data["channel"]["profile"] == "ideal"
    for e in data["channel"]["epochs"]:
        assert e["collisions"] == [] and all(n == d for _s, _r, n, d in e["links"])


def test_every_experiment_figure_of_the_docs_draws_in_a_browser(browser: Browser,
                                                               tmp_path: Path) -> None:
    """Every figure in docs/img/experiments opens in the real browser, decoded at its own
    size and without an error; with SWARM_SCREENSHOTS=1 the page, the first figure in
    view, is docs/img/experiment-figure.png."""
    figs = sorted((DOCS_IMG / "experiments").glob("*.png"))
    assert len(figs) >= 10, figs
    html = tmp_path / "figures.html"
    head = ("<!doctype html><meta charset=utf-8><style>body{margin:8px} figure{margin:0 0 16px}"
            " img{max-width:100%}</style><output id=state></output>")
    html.write_text(head + "".join(
        f'<figure><img src="{f.as_uri()}" alt="{f.stem}">'
        f"<figcaption>docs/img/experiments/{f.name}</figcaption></figure>" for f in figs))
    page = browser.new_page(html.as_uri())
    page.wait_for("[...document.images].every(i => i.complete)")
    sizes = page.eval("[...document.images].map(i => [i.alt, i.naturalWidth, i.naturalHeight])")
    assert [s[0] for s in sizes] == [f.stem for f in figs]
    assert all(w >= 800 and h >= 400 for _, w, h in sizes), sizes
    assert not page.errors, page.errors
    screenshot(page, "experiment-figure")
