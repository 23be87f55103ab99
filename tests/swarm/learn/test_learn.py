"""MADL and QMIX: a CI-sized training run learns, QMIX's mixer is monotone and its TD
update fits, the shipped checkpoints load and run the same in memory and over Zenoh,
and nothing of torch is imported until a learned policy is used."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from swarm.algorithms.learned import CHECKPOINT_DIR
from tests.helpers import REPO_ROOT
from tools.commands.cli import main
from tools.runs.single import RunSpec, run_once

ROOT = REPO_ROOT


@pytest.mark.slow
def test_registering_the_learned_rows_imports_no_torch() -> None:
    code = ("import sys, swarm.algorithms as a; assert {'madl', 'qmix'} <= set(a.registered()); "
            "import tools.commands.cli; bad = [m for m in ('torch', 'torchrl', 'pettingzoo') "
            "if m in sys.modules]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_a_missing_checkpoint_is_a_one_line_error(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", "--algo", "qmix", "--transport", "memory", "--quiet", "--out",
               str(tmp_path / "r"), "--param", f"weights={tmp_path / 'nope.pt'}"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("swarm: error: algorithm 'qmix': parameter weights")
    assert not (tmp_path / "r" / "result.json").exists()


if TYPE_CHECKING:
    import torch

    from swarm.algorithms import policy_net
    from swarm.env import parallel_env
    from swarm.learn import madl, qmix
    from swarm.learn.common import evaluate
    from swarm.rng import generator


@pytest.fixture(scope="module")
def learning() -> None:
    """torch and the learning modules, imported (or the test skipped without them) when a
    test of this module runs, not while pytest collects it (every worker collects every
    module: torch and TorchRL take about 2 s to import)."""
    g = globals()
    g["torch"] = pytest.importorskip("torch")
    pytest.importorskip("torchrl")
    from swarm.algorithms import policy_net
    from swarm.env import parallel_env
    from swarm.learn import madl, qmix
    from swarm.learn.common import evaluate
    from swarm.rng import generator

    g.update(policy_net=policy_net, parallel_env=parallel_env, madl=madl, qmix=qmix,
             evaluate=evaluate, generator=generator)


EVAL_SEEDS = [0, 1, 2]


@pytest.mark.slow
def test_a_ci_sized_madl_run_learns(learning: None) -> None:
    """Eight short episodes: the loss on held-out decisions falls, and the greedy policy
    completes more tasks than the initial network on a fixed evaluation seed set."""
    env = parallel_env("random_1", limit_time=90.0, knowledge="global")
    policy_net.setup_inference()
    torch.manual_seed(0)
    initial = policy_net.PolicyNet()  # the same initial weights train_madl starts from
    held_out = [s for k in (0, 1) for s in madl.collect(env, initial, k, 1.0,
                                                         generator(0, "held-out", k), 0.8)]
    trained, curve = madl.train_madl(env, 8, 0)
    assert len(curve.loss) == 8 and all(np.isfinite(curve.loss))
    assert madl.loss_on(trained, held_out) < 0.8 * madl.loss_on(initial, held_out)
    before, after = evaluate(initial, env, EVAL_SEEDS), evaluate(trained, env, EVAL_SEEDS)
    assert np.mean(after) > np.mean(before) + 0.1, (before, after)


def test_qmix_mixer_is_monotone_in_every_agent_q(learning: None) -> None:
    from torchrl.modules import QMixer

    torch.manual_seed(0)
    mixer = QMixer(state_shape=(7,), mixing_embed_dim=8, n_agents=5, device="cpu")
    q = torch.randn(64, 5, 1, requires_grad=True)
    mixer(q, torch.randn(64, 7)).sum().backward()
    assert q.grad is not None and bool((q.grad >= 0).all())


@pytest.mark.slow
def test_qmix_trains_and_its_td_loss_falls_on_a_fixed_batch(learning: None) -> None:
    env = parallel_env("random_1", limit_time=60.0)
    trained, curve = qmix.train_qmix(env, 2, 0, config=qmix.QmixConfig(batch=8))
    assert len(curve.loss) == 2 and np.isfinite(curve.loss[-1])
    assert sum(p.numel() for p in trained.parameters()) > 0
    # the TD update itself: repeated updates on one batch fit it
    learner = qmix._Learner(len(env.possible_agents), qmix.QmixConfig(target_every=10_000))
    index = {a: k for k, a in enumerate(env.possible_agents)}
    obs, infos = env.reset(seed=7)
    rng = generator(0, "test")
    recs = []
    from swarm.learn.common import act, free_agents

    while env.agents:
        free = free_agents(env, infos)
        chosen = act(learner.net, obs, free, 1.0, rng)
        rec = qmix._epoch_of(env, obs, free, chosen, index)
        obs, rewards, _te, _tr, infos = env.step(chosen)
        rec.reward = next(iter(rewards.values()), 0.0)
        recs.append(rec)
    batch = [(recs[t], recs[t + 1] if t + 1 < len(recs) else None) for t in range(len(recs))]
    losses = [learner.update(batch) for _ in range(40)]
    assert losses[-1] < 0.5 * losses[0]


def test_swarm_train_writes_checkpoint_curve_and_command(tmp_path: Path, learning: None
                                                         ) -> None:
    out = tmp_path / "m.pt"
    assert main(["train", "madl", "random_1", "--episodes", "1", "--limit-time", "30",
                 "--out", str(out), "--quiet"]) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["command"] == (f"swarm train madl random_1 --episodes 1 --seed 0 --out {out} "
                               f"--limit-time 30")
    assert len(meta["curve"]["loss"]) == 1
    assert out.with_suffix(".png").stat().st_size > 1000
    res = run_once(RunSpec(algorithm="madl", limit_time=30.0, algo_params={"weights": str(out)}))
    assert res["agent_errors"] == 0


def test_a_file_that_is_not_this_rows_checkpoint_is_a_one_line_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], learning: None) -> None:
    # a web page was torch.load's UnpicklingError traceback (over Zenoh: a 60 s wait), and
    # a MADL checkpoint ran as the qmix row, its figures labelled qmix
    page = tmp_path / "page.html"
    page.write_text("<!doctype html><p>not weights</p>\n")
    cut = tmp_path / "cut.pt"
    cut.write_bytes((CHECKPOINT_DIR / "qmix.pt").read_bytes()[:1000])
    for algo, weights, says in (
            ("qmix", page, f"{page}: not a readable checkpoint (torch.load: UnpicklingError)"),
            ("qmix", cut, f"{cut}: not a readable checkpoint (torch.load: RuntimeError)"),
            ("qmix", CHECKPOINT_DIR / "madl.pt", f"{CHECKPOINT_DIR / 'madl.pt'}: a madl "
                                                 f"checkpoint, not qmix's (`swarm train "
                                                 f"qmix` makes one)"),
            ("madl", CHECKPOINT_DIR / "qmix.pt", "a qmix checkpoint, not madl's")):
        rc = main(["run", "--algo", algo, "--transport", "zenoh", "--quiet", "--out",
                   str(tmp_path / "r"), "--param", f"weights={weights}"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1, err
        assert err[0].startswith(f"swarm: error: algorithm '{algo}': parameter weights: "
                                 f"Value error, ") and says in err[0], err
    assert not (tmp_path / "r").exists()
    with pytest.raises(ValueError, match="a madl checkpoint, not qmix's"):
        policy_net.load(CHECKPOINT_DIR / "madl.pt", "qmix")


@pytest.mark.parametrize("algo", ["madl", "qmix"])
def test_shipped_checkpoints_are_small_and_documented(algo: str, learning: None) -> None:
    pt = CHECKPOINT_DIR / f"{algo}.pt"
    assert pt.stat().st_size < 1_000_000
    meta = policy_net.meta_of(pt)
    assert meta["command"].startswith(f"swarm train {algo} random_1 ")
    assert (CHECKPOINT_DIR / "README.md").read_text().count(meta["command"]) == 1


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["madl", "qmix"])
def test_same_schedule_in_memory_and_over_zenoh_with_two_processes(algo: str,
                                                                    learning: None) -> None:
    common = dict(scenario="random_1", seed=0, limit_time=40.0, algorithm=algo)
    mem = run_once(RunSpec(transport="memory", **common))  # type: ignore[arg-type]
    net = run_once(RunSpec(transport="zenoh", processes=2, **common))  # type: ignore[arg-type]
    assert mem["phase_timeouts"] == net["phase_timeouts"] == 0
    assert mem["agent_errors"] == net["agent_errors"] == 0
    assert (mem["schedule_digest"], mem["tasks_completed"]) == (
        net["schedule_digest"], net["tasks_completed"])
    assert mem["tasks_completed"] > 0
