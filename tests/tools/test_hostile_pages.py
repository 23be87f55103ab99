"""Escape by context: whatever a page is built from (a scenario's name, a run's messages, a
run id, a request) is data, and no data can end, restart or inject an element of the page.

Data embedded in the page's ``<script type="application/json">`` has ``<``, ``>`` and
``&`` written as ``\\u003c``, ``\\u003e``, ``\\u0026`` (no ``</script>``, no ``<!--``, no
``<script`` can appear in it), everything the page's script inserts as HTML is escaped,
and every file a page is built from is in the run folder's checksummed set. Checked in a
real headless chromium (tests/browser.py)."""

from __future__ import annotations

import asyncio
import hashlib
import json
import socket
from pathlib import Path

import pytest

from scenarios.generate import generate
from scenarios.model import ScenarioError, save_scenario
from tests.browser import Browser
from tests.helpers import swarm_here
from tools.viewer.replay import render, replay_data

#: names that end a script, restart one, open a comment the parser then never closes, or
#: would be markup if inserted as HTML
HOSTILE = ["<!--<script>", "</script><script>window.pwned = 1</script>",
           "<!-- </script --><script>", "<script>", "</SCRIPT >", "]]><!--", "x\u2028y\u2029z",
           '<img src=x onerror="window.pwned = 1">', "&lt;&amp;"]


def _run(folder: Path, name: str, tmp: Path) -> Path:
    scen = generate("random_10", 0).model_copy(update={"name": name})
    path = save_scenario(scen, tmp / f"s{hashlib.sha256(name.encode()).hexdigest()[:8]}.json")
    p = swarm_here("run", str(path), "--transport", "memory", "--limit-time", "15", "--quiet",
                   "--out", str(folder))
    assert p.returncode == 0, p.stderr
    return folder


def _draws(browser: Browser, url: str) -> dict[str, object]:
    page = browser.new_page(url)
    state = page.state()  # the page's script ran to its end and drew
    assert state["epoch"] == 0 and len(state["positions"]) == 60, state
    assert page.eval("window.pwned === undefined")
    assert page.eval("document.getElementById('errors').textContent") == ""
    assert page.errors == []
    return {"title": page.eval("document.getElementById('title').textContent"),
            "scripts": page.eval("document.scripts.length"),
            "imgs": page.eval("document.images.length")}


@pytest.fixture(scope="module")
def hostile_runs(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[str, Path]]:
    tmp = tmp_path_factory.mktemp("hostile")
    return [(name, _run(tmp / f"run{k}", name, tmp)) for k, name in enumerate(HOSTILE)]


def test_no_data_can_end_or_restart_the_pages_script_element(
        hostile_runs: list[tuple[str, Path]]) -> None:
    for name, folder in hostile_runs:
        page = render([replay_data(folder)])
        data = page.split('<script id="replay-data" type="application/json">', 1)[1]
        data = data.split("</script>", 1)[0]
        assert "<" not in data and ">" not in data and "&" not in data, name
        assert json.loads(data)["runs"][0]["meta"]["scenario"] == name


def test_a_replay_page_of_a_hostile_scenario_name_draws_in_a_browser(
        hostile_runs: list[tuple[str, Path]], browser: Browser) -> None:
    for name, folder in hostile_runs:
        assert swarm_here("view", str(folder)).returncode == 0
        got = _draws(browser, f"file://{folder / 'replay.html'}#epoch=0")
        assert name in str(got["title"]), (name, got)  # shown as text, whole
        assert got["scripts"] == 2 and got["imgs"] == 0, (name, got)


def test_two_hostile_runs_side_by_side_draw_with_their_names_as_text(
        hostile_runs: list[tuple[str, Path]], browser: Browser, tmp_path: Path) -> None:
    (n0, a), (n1, b) = hostile_runs[0], hostile_runs[5]
    out = tmp_path / "two.html"
    assert swarm_here("view", str(a), str(b), "--label", HOSTILE[1], "--label", HOSTILE[7],
                      "--out", str(out)).returncode == 0
    page = browser.new_page(f"file://{out}#epoch=0")
    assert [r["epoch"] for r in page.state()["runs"]] == [0, 0]
    heads = page.eval("[...document.querySelectorAll('h2')].map(h => h.textContent)")
    assert any(n0 in h and HOSTILE[1] in h for h in heads), heads
    assert any(n1 in h and HOSTILE[7] in h for h in heads), heads
    assert page.eval("document.images.length") == 0 and page.eval("window.pwned === undefined")
    assert page.errors == []


def test_the_negotiation_view_inserts_message_types_and_ids_as_text(
        hostile_runs: list[tuple[str, Path]], browser: Browser, tmp_path: Path) -> None:
    """A record's message type, fields and agent ids are data: the table shows them as
    text (the page is built from the data directly: a record from a run folder must also be
    in its checksummed set, below)."""
    data = replay_data(hostile_runs[-1][1])
    evil = '<img src=x onerror="window.pwned = 1">'
    data["negotiation"] = {
        "format": "swarm-negotiation/1", "algorithm": "greedy", "scenario": "x", "seed": 0,
        "schedule_digest": "0", "max_phases": 1000, "truncated": False,
        "epochs": [{"epoch": 0, "t_min": 0.0, "phases": [
            {"phase": 0, "sent": [[0, evil, {"k": evil}], [1, "Beacon", {evil: 1}]],
             "links": [[0, 1], [1, 0]]}]}]}
    out = tmp_path / "nego.html"
    out.write_text(render([data]))
    page = browser.new_page(f"file://{out}#epoch=0&agent=0&round=0")
    nego = page.state()["negotiation"]
    assert nego["agent"] == 0 and nego["neighbourhood"] == [0, 1]
    cells = page.eval("[...document.querySelectorAll('#nego-body tr[data-agent] td')]"
                      ".map(td => td.textContent)")
    assert any(c.startswith(evil) for c in cells), cells
    assert page.eval("document.images.length") == 0 and page.eval("window.pwned === undefined")
    assert page.errors == []


# ------------------------------------------------- the files a page is built from
def _copy_run(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        if f.is_file():
            (dst / f.name).write_bytes(f.read_bytes())
    return dst


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two runs of one scenario (seeds 0 and 1), each with its negotiation recorded."""
    tmp = tmp_path_factory.mktemp("rec")
    folders = []
    for seed in (0, 1):
        out = tmp / f"seed{seed}"
        assert swarm_here("run", "random_10", "--seed", str(seed), "--scenario-seed", "0",
                          "--transport", "memory", "--limit-time", "15", "--quiet", "--out",
                          str(out)).returncode == 0
        assert swarm_here("view", str(out), "--negotiation").returncode == 0
        folders.append(out)
    return folders[0], folders[1]


def test_a_recorded_negotiation_is_in_the_run_folders_checksummed_set(
        recorded: tuple[Path, Path]) -> None:
    folder = recorded[0]
    doc = json.loads((folder / "result.json").read_text())
    want = hashlib.sha256((folder / "negotiation.json").read_bytes()).hexdigest()
    assert doc["files"]["negotiation.json"] == want
    assert replay_data(folder)["negotiation"]["schedule_digest"] == doc["schedule_digest"]


def test_another_runs_negotiation_record_is_refused(recorded: tuple[Path, Path],
                                                   tmp_path: Path) -> None:
    a, b = recorded
    mixed = _copy_run(a, tmp_path / "mixed")
    (mixed / "negotiation.json").write_bytes((b / "negotiation.json").read_bytes())
    with pytest.raises(ScenarioError, match=r"negotiation.json: not the file written with"):
        replay_data(mixed)
    p = swarm_here("view", str(mixed))
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    # a record dropped into a folder whose result.json never named one is refused too
    bare = tmp_path / "bare"
    assert swarm_here("run", "random_10", "--transport", "memory", "--limit-time", "15",
                      "--quiet", "--out", str(bare)).returncode == 0
    (bare / "negotiation.json").write_bytes((a / "negotiation.json").read_bytes())
    with pytest.raises(ScenarioError, match=r"negotiation.json: not written with"):
        replay_data(bare)


@pytest.mark.parametrize("sent", [[["0", "Beacon", {}]], [[0, 7, {}]], [[0, "Beacon"]],
                                  "sent", [[0, "B" * 300, {}]]])
def test_a_negotiation_record_of_the_wrong_shape_is_one_line(
        recorded: tuple[Path, Path], tmp_path: Path, sent: object) -> None:
    """A record is validated like every input (agent ids are integers, message types short
    names): the page never gets a shape it does not expect."""
    from tools.viewer.negotiation import check_negotiation

    doc = json.loads((recorded[0] / "negotiation.json").read_text())
    doc["epochs"][0]["phases"][0]["sent"] = sent
    with pytest.raises(ScenarioError, match=r"x.json: not a negotiation record: epochs\[0\]"):
        check_negotiation(doc, "x.json")


# ------------------------------------------------- the live view's own pages
def _http(port: int, raw: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", port), 5) as s:
        s.sendall(raw)
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
    return b"".join(chunks)


def test_the_live_views_pages_escape_the_run_id_and_malformed_requests_are_quiet(
        capfd: pytest.CaptureFixture[str]) -> None:
    from aiohttp import web

    from tools.viewer.live import LiveState, make_runner

    async def go() -> list[bytes]:
        state = LiveState("<script>window.pwned=1</script>", verified=False)
        runner = make_runner(state, asyncio.Event())
        await runner.setup()
        site = web.TCPSite(runner, "127.0.0.1", 0)
        await site.start()
        port = runner.addresses[0][1]
        try:
            answers = []
            for raw in (b"GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
                        b"GARBAGE\x00\xff\r\n\r\n", b"GET /" + b"a" * 20000 + b" HTTP/1.1\r\n\r\n",
                        b"GET / HTTP/1.1\r\nHost: x\r\nContent-Length: -5\r\n\r\n",
                        b"GET / HTTP/1.1\r\n" + b"X: y\r\n" * 200 + b"\r\n",
                        b"GET / HTTP/9.9\r\n\r\n"):
                answers.append(await asyncio.to_thread(_http, port, raw))
            return answers
        finally:
            await runner.cleanup()

    answers = asyncio.run(go())
    page = answers[0].decode()
    assert "&lt;script&gt;window.pwned=1&lt;/script&gt;" in page and "<script>" not in page
    for raw in answers[1:]:
        assert raw.startswith(b"HTTP/1.") and b" 4" in raw.split(b"\r\n", 1)[0], raw[:80]
    err = capfd.readouterr().err
    assert "Traceback" not in err, err
    lines = [x for x in err.splitlines() if x]
    assert len(lines) >= 3 and all(x.startswith("live view: ") for x in lines), err


def test_a_live_page_of_a_hostile_meta_draws_and_a_misshapen_one_is_dropped(
        browser: Browser, tmp_path: Path) -> None:
    """Without --key-file the run's static part is unverified: a name holding script
    sequences is shown as text, and a part of the wrong shape (an unknown agent kind, a
    string id) is dropped and counted, never handed to the page."""
    from tools.viewer.live import LiveState

    agents = [{"id": k, "kind": "uav", "radius": 5.0} for k in range(3)]
    epoch = {"epoch": 0, "t_min": 0.0, "agents": [[k, 1.0 + k, 1.0, 10.0, True, 0]
                                                  for k in range(3)],
             "completed": [], "row": {"epoch": 0, "t_min": 0.0}}
    for bad in ({"agents": [{"id": "x", "kind": "uav", "radius": 1.0}]},
                {"agents": [{"id": 1, "kind": "<img>", "radius": 1.0}]},
                {"area": {"w": "wide", "h": 1}}):
        state = LiveState("r", verified=False)
        state.merge({"meta": bad, "epochs": [epoch]})
        assert state.meta is None and state.invalid == 1
    state = LiveState("r", verified=False)
    state.merge({"meta": {"area": {"w": 10, "h": 10}, "agents": agents, "tasks": [],
                          "charges": [], "limit_time": 30, "tasks_total": 0,
                          "algorithm": HOSTILE[0], "seed": 0, "run": "r"},
                 "epochs": [epoch]})
    out = tmp_path / "live.html"
    out.write_text(render([state.page_data()], live={"events": "/none", "run": HOSTILE[1],
                                                     "verified": False}))
    page = browser.new_page(f"file://{out}")
    page.wait_for("document.getElementById('live').textContent.includes('live: run')")
    assert HOSTILE[0] in page.eval("document.getElementById('title').textContent")
    assert HOSTILE[1] in page.eval("document.getElementById('live').textContent")
    assert page.eval("window.pwned === undefined") and page.eval("document.images.length") == 0
    assert page.state()["epoch"] == 0
