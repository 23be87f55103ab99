"""An interrupted `swarm train` loses at most --checkpoint-every episodes, and --resume
continues it to the very weights of an uninterrupted training."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from swarm.algorithms.learned import learning_available
from tests.helpers import REPO_ROOT, SWARM

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not learning_available(), reason="needs the [learn] extra")]

ROOT = REPO_ROOT


def _train(method: str, out: Path, *more: str) -> list[str]:
    return [*SWARM, "train", method, "random_10", "--episodes", "4", "--limit-time", "30",
            "--checkpoint-every", "2", "--quiet", "--out", str(out), *more]


def _weights(path: Path) -> dict[str, object]:
    import torch

    doc = torch.load(path, map_location="cpu", weights_only=True)
    return dict(doc["state_dict"])


@pytest.mark.parametrize("method", ["madl", "qmix"])
def test_an_interrupted_training_resumes_to_the_uninterrupted_weights(tmp_path: Path,
                                                                     method: str) -> None:
    import torch

    whole = subprocess.run(_train(method, tmp_path / "whole.pt"), capture_output=True,
                           text=True, timeout=900, cwd=ROOT)
    assert whole.returncode == 0, whole.stderr[-2000:]
    assert not (tmp_path / "whole.pt.resume").exists()  # a finished training leaves none
    cut = tmp_path / "cut.pt"
    p = subprocess.Popen(_train(method, cut), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         cwd=ROOT, start_new_session=True)
    state = tmp_path / "cut.pt.resume"
    end = time.monotonic() + 600
    while not state.exists() and p.poll() is None and time.monotonic() < end:
        time.sleep(0.05)  # polling for the first checkpoint, with a deadline
    assert state.exists(), p.communicate()[1][-2000:]
    os.killpg(p.pid, signal.SIGINT)
    _out, err = p.communicate(timeout=120)
    last = err.decode().strip().splitlines()[-1]
    if p.returncode == 0 or last.endswith(f"the training had finished: {cut} holds its weights"):
        pytest.skip("the training ended before the signal landed")  # nothing was interrupted
    assert p.returncode == 130, err[-2000:]
    assert last == (
        f"swarm: interrupted (SIGINT); the training state of the last checkpoint is in "
        f"{state}; the same command with --resume continues it")
    other = subprocess.run([*_train(method, cut, "--resume"), "--seed", "1"],
                           capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert other.returncode == 2, other.stderr[-2000:]
    assert other.stderr.strip().splitlines()[-1] == (
        f"swarm: error: {state}: a training of another setting (seed 0 (now 1)): train with "
        f"the same options to resume it")
    again = subprocess.run(_train(method, cut, "--resume"), capture_output=True, text=True,
                           timeout=900, cwd=ROOT)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "resuming " + method + " after episode " in again.stderr
    a, b = _weights(tmp_path / "whole.pt"), _weights(cut)
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)  # type: ignore[arg-type]
