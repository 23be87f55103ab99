"""The replay page: self-contained, and right in a real headless browser (Debian's
chromium, installed here where missing and possible; skipped only if it cannot be)."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from tools.cli import main
from tools.viewer import replay_data


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    assert main(["run", "random_10", "--transport", "memory", "--limit-time", "40", "--quiet",
                 "--out", str(out)]) == 0
    assert main(["view", str(out)]) == 0
    return out


def _chromium() -> str | None:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found or os.geteuid() != 0 or not shutil.which("apt-get"):
        return found
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    try:
        subprocess.run(["apt-get", "update", "-q"], capture_output=True, timeout=600, env=env)
        subprocess.run(["apt-get", "install", "-y", "-q", "chromium"], capture_output=True,
                       timeout=900, env=env)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return shutil.which("chromium")


@pytest.fixture(scope="module")
def chromium() -> str:
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium is not installed and could not be installed (apt-get)")
    return exe


def _dump(chromium: str, url: str, tmp: Path) -> tuple[str, str]:
    args = [chromium, "--headless", "--no-sandbox", "--disable-gpu",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--no-first-run", f"--user-data-dir={tmp}", "--enable-logging=stderr", "--v=0",
            "--dump-dom", url]
    p = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout, p.stderr


def _state(dom: str) -> dict[str, object]:
    m = re.search(r'<output id="state"[^>]*>(.*?)</output>', dom, re.S)
    assert m, "the page wrote no state"
    return json.loads(m.group(1).replace("&quot;", '"'))  # type: ignore[no-any-return]


def test_the_page_is_one_file_that_needs_no_network(run_dir: Path) -> None:
    page = (run_dir / "replay.html").read_text()
    assert "http:" not in page and "https:" not in page
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", page)
    data = replay_data(run_dir)
    assert len(data["frames"]) == len(data["times"]) == 9  # epochs at 0, 5, ..., 35 and the end
    assert len(data["epochs"]) == 8 and len(data["agents"]) == 60


@pytest.mark.parametrize("epoch", [0, 5])
def test_headless_chromium_shows_the_positions_of_the_epoch_asked_for(
        run_dir: Path, chromium: str, tmp_path: Path, epoch: int) -> None:
    dom, log = _dump(chromium, f"file://{run_dir / 'replay.html'}#epoch={epoch}", tmp_path)
    assert ":CONSOLE" not in log, [ln for ln in log.splitlines() if ":CONSOLE" in ln]
    assert re.search(r'<div id="errors">\s*</div>', dom), "the page reported an error"
    state = _state(dom)
    t = json.loads((run_dir / "result.json").read_text())["epochs"][epoch]["t_min"]
    assert state["epoch"] == epoch and state["t_min"] == t
    with (run_dir / "trajectory.csv").open(newline="") as f:
        want = {int(r["agent"]): (float(r["x"]), float(r["y"]), r["online"] == "true")
                for r in csv.DictReader(f) if float(r["t_min"]) == t}
    got = {a: (x, y, on) for a, x, y, on in state["positions"]}  # type: ignore[attr-defined]
    assert got.keys() == want.keys()
    for a, (x, y, on) in want.items():
        assert got[a][0] == pytest.approx(x, abs=1e-4) and got[a][1] == pytest.approx(y, abs=1e-4)
        assert got[a][2] == on
    assert f">{epoch + 1} of 8<" in dom  # the epoch panel follows


def test_view_of_a_folder_without_a_run_is_a_clear_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", str(tmp_path)]) == 2
    assert "no result.json" in capsys.readouterr().err
