"""`swarm train madl|qmix`: train a learned row in the emulator's PettingZoo environment.

Writes the checkpoint (``--out FILE.pt``), its metadata with the exact command and the
training curve (``FILE.json``) and the curve as a picture (``FILE.png``) beside it.
While it trains, the whole training state (weights, optimizer, replay, curve) is kept in
``FILE.pt.resume`` every ``--checkpoint-every`` episodes (default 10): an interrupted
training loses at most that many, and ``--resume`` continues it to the weights of an
uninterrupted one.
``--episodes 0`` writes the untrained network of the same shape (the comparison's
floor). Needs the ``[learn]`` extra.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Literal

from swarm.infra.atomic_files import atomic_write_text, check_folder
from swarm.infra.interrupts import signals_deferred
from swarm.learn import learning_available
from tools.commands import options

METHODS = ("madl", "qmix")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    t = sub.add_parser("train", help="train MADL or QMIX in the PettingZoo environment")
    t.add_argument("method", choices=METHODS)
    t.add_argument("scenario", nargs="?", default="random_1",
                   help="generator (random_1..27), builder or scenario file (default random_1); "
                        "episode k uses instance 1000 + 100000 * seed + k, never 0-4")
    t.add_argument("--episodes", type=int, default=100, help="training episodes (default 100)")
    t.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    t.add_argument("--out", type=Path, required=True, metavar="FILE.pt",
                   help="checkpoint to write; FILE.json and FILE.png go beside it")
    options.mission_time(t)
    t.add_argument("--checkpoint-every", type=int, default=CHECKPOINT_EVERY, metavar="N",
                   help=f"write the whole training state to FILE.pt.resume every N episodes "
                        f"(an interrupted training loses at most N; 0: never; default "
                        f"{CHECKPOINT_EVERY})")
    t.add_argument("--resume", action="store_true",
                   help="continue from FILE.pt.resume (same method, scenario, seed, episodes "
                        "and mission), to the weights an uninterrupted training ends with")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_train)


#: the default of --checkpoint-every, episodes
CHECKPOINT_EVERY = 10


def resume_path(out: Path) -> Path:
    """Where the training state of ``--out FILE.pt`` is kept while it trains."""
    return out.with_name(out.name + ".resume")


def _identity(a: argparse.Namespace) -> dict[str, Any]:
    return {"method": a.method, "scenario": a.scenario, "seed": a.seed,
            "episodes": a.episodes, "limit_time": a.limit_time, "interval": a.interval}


def _save_state(path: Path, identity: dict[str, Any], state: dict[str, Any]) -> None:
    import torch

    tmp = path.with_name(path.name + ".tmp")
    torch.save({"identity": identity, "state": state}, tmp)
    tmp.replace(path)  # whole or not at all


def _load_state(path: Path, identity: dict[str, Any]) -> dict[str, Any]:
    import torch

    try:
        # our own file, written by _save_state: the replay holds numpy arrays (pickled)
        doc = torch.load(path, map_location="cpu", weights_only=False)
    except (OSError, RuntimeError, EOFError, ValueError) as err:
        raise ValueError(f"{path}: not a readable training state ({err})") from None
    if not isinstance(doc, dict) or "identity" not in doc:
        raise ValueError(f"{path}: not a training state of `swarm train`")
    if doc["identity"] != identity:
        diff = ", ".join(f"{k} {doc['identity'].get(k)!r} (now {v!r})"
                         for k, v in identity.items() if doc["identity"].get(k) != v)
        raise ValueError(f"{path}: a training of another setting ({diff}): train with the "
                         f"same options to resume it")
    state: dict[str, Any] = doc["state"]
    return state


def _cmd_train(a: argparse.Namespace) -> int:
    from swarm.limits import MAX_EPISODES, MAX_ID

    if not 0 <= a.episodes <= MAX_EPISODES:
        raise ValueError(f"--episodes must be 0 to {MAX_EPISODES:,}, got {a.episodes}")
    if not 0 <= a.seed <= MAX_ID:
        raise ValueError(f"--seed must be 0 to {MAX_ID}, got {a.seed}")
    if a.out.is_dir():  # (the checkpoint is a file: said before any episode, not after)
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(a.out))
    check_folder(a.out.parent)
    if not 0 <= a.checkpoint_every <= MAX_EPISODES:
        raise ValueError(f"--checkpoint-every must be 0 to {MAX_EPISODES:,}, got "
                         f"{a.checkpoint_every}")
    if not learning_available():
        raise ValueError("swarm train needs the learning extra: pip install -e '.[learn]'")
    from tqdm import tqdm

    from scenarios.learning_env import parallel_env
    from swarm.algorithms.learned import policy_net
    from swarm.infra.collector import big_import

    with big_import():  # (torch's: the network's module first, set for inference)
        policy_net()
        from swarm.learn import madl, qmix

    knowledge: Literal["local", "global"] = "global" if a.method == "madl" else "local"
    env = parallel_env(a.scenario, seed=0, interval=a.interval, limit_time=a.limit_time,
                       knowledge=knowledge)
    bar = tqdm(total=a.episodes, desc=f"train {a.method}", unit="episode", disable=a.quiet,
               file=sys.stderr)

    def progress(ep: int, row: dict[str, float]) -> None:
        bar.update(1)
        bar.set_postfix(loss=f"{row['loss']:.4f}", completion=f"{row['completion']:.1%}",
                        eps=f"{row['epsilon']:.2f}")


    identity = _identity(a)
    state_file = resume_path(a.out)
    resume = None
    if a.resume:
        if state_file.is_file():
            resume = _load_state(state_file, identity)
            bar.update(int(resume["episode"]))
            print(f"resuming {a.method} after episode {resume['episode']} from {state_file}",
                  file=sys.stderr)
        else:
            print(f"note: no {state_file}: nothing to resume, training from the start",
                  file=sys.stderr)
    a.out.parent.mkdir(parents=True, exist_ok=True)

    def checkpoint(state: dict[str, Any]) -> None:
        _save_state(state_file, identity, state)

    keep = {"checkpoint": checkpoint, "checkpoint_every": a.checkpoint_every, "resume": resume}
    t0 = time.perf_counter()
    finished = False
    try:
        if a.method == "madl":
            net, curve = madl.train_madl(env, a.episodes, a.seed, progress=progress, **keep)
            hyper = madl.describe()
        else:
            net, curve = qmix.train_qmix(env, a.episodes, a.seed, progress=progress, **keep)
            hyper = qmix.describe()
        bar.close()
        wall = time.perf_counter() - t0
        side, png = _write_outputs(a, net, curve, hyper, knowledge, wall)
        with signals_deferred():  # the finished weights replace the checkpoint, at once
            state_file.unlink(missing_ok=True)
            finished = True
    except KeyboardInterrupt as err:  # (and SIGTERM): say what is kept
        bar.close()
        if finished:
            err.args = (f"the training had finished: {a.out} holds its weights",)
        elif state_file.is_file():
            err.args = (f"the training state of the last checkpoint is in {state_file}; "
                        f"the same command with --resume continues it",)
        raise
    print(f"trained {a.method} for {a.episodes} episodes in {wall:.0f} s -> {a.out}, {side}"
          + (f", {png}" if a.episodes else ""))
    return 0


def _write_outputs(a: argparse.Namespace, net: Any, curve: Any, hyper: dict[str, Any],
                   knowledge: str, wall: float) -> tuple[Path, Path]:
    """The trained weights (``--out``), their side file (meta and learning curve) and the
    curve's figure; each written whole (:mod:`swarm.infra.atomic_files`)."""
    import torch

    from swarm.algorithms import policy_net

    command = "swarm train " + shlex.join([a.method, a.scenario, "--episodes", str(a.episodes),
                                           "--seed", str(a.seed), "--out", str(a.out)]
                                          + (["--limit-time", f"{a.limit_time:g}"]
                                             if a.limit_time != options.LIMIT_TIME_MIN else [])
                                          + (["--interval", f"{a.interval:g}"]
                                             if a.interval != options.INTERVAL_MIN else []))
    meta: dict[str, Any] = {"command": command, "method": a.method, "scenario": a.scenario,
                            "episodes": a.episodes, "seed": a.seed, "knowledge": knowledge,
                            "train_wall_s": round(wall, 1), "torch": torch.__version__,
                            "hyper": hyper, "parameters": sum(p.numel() for p in net.parameters())}
    policy_net.save(net, a.out, meta)
    side = a.out.with_suffix(".json")
    atomic_write_text(side, json.dumps(meta | {"curve": curve.as_dict()}, indent=1) + "\n")
    png = a.out.with_suffix(".png")
    if a.episodes:
        _plot(curve.as_dict(), png, f"{a.method} on {a.scenario}, seed {a.seed}")
    return side, png


def _plot(curve: dict[str, list[Any]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ep = np.asarray(curve["episode"])
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    panels = [(ax[0], "loss", "training loss"), (ax[1], "completion", "completion (exploring)")]
    if curve.get("held_out_loss"):
        panels.insert(1, (ax[0], "held_out_loss", "held-out loss"))
    for axis, key, label in panels:
        y = np.asarray(curve[key], dtype=float)
        k = max(1, len(y) // 10)
        raw = axis.plot(ep, y, lw=0.8, alpha=0.4)[0]
        axis.plot(ep[k - 1:], np.convolve(y, np.ones(k) / k, mode="valid"), lw=2,
                  color=raw.get_color(), label=label)
        axis.set_xlabel("episode")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)
