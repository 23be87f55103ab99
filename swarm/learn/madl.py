"""MADL training: one shared network, optimized end-to-end for immediate task completion.

Every free agent of every epoch is one sample: its observation (global distribution
map + local state and candidates), the slot it took (epsilon-greedy) and whether that
choice led it to work: ``y = 1`` if it started the task (or charge) it chose during the
interval, else ``y = gamma * y'`` of its next decision if it chose the same point again
(it was still on its way), else 0. The network's score of the chosen slot is trained
as the logit of ``y`` (binary cross-entropy), so the greedy action is the point most
likely to be worked on soon: the paper's "instantaneous action value".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from swarm.agent.actions import Action
from swarm.algorithms.policy_net import PolicyNet, setup_inference
from swarm.infra import interrupts
from swarm.learn.common import (
    HELD_OUT_SEED,
    TRAIN_SEED_BASE,
    CheckpointFn,
    Curve,
    ProgressFn,
    act,
    completion,
    epsilon_at,
    free_agents,
)
from swarm.learn.env import SwarmParallelEnv
from swarm.rng import generator


@dataclass(frozen=True)
class MadlConfig:
    hidden: int = 64
    lr: float = 1e-3
    gamma: float = 0.8  # credit to earlier decisions for the same point
    batch: int = 256
    updates_per_episode: int = 30
    buffer: int = 60_000


def _targets(steps: list[tuple[int, Action, float]], gamma: float) -> list[float]:
    """Targets of one agent's decisions ``(epoch, action, engaged)``, in order."""
    y = [0.0] * len(steps)
    nxt = 0.0
    for k in range(len(steps) - 1, -1, -1):
        epoch, a, engaged = steps[k]
        later = steps[k + 1] if k + 1 < len(steps) else None
        carry = (gamma * nxt if later is not None and later[0] == epoch + 1 and later[1] == a
                 and a.point >= 0 else 0.0)
        y[k] = max(engaged, carry)
        nxt = y[k]
    return y


Sample = tuple[NDArray[np.float32], NDArray[np.int8], int, float]  # obs, mask, slot, target


def collect(env: SwarmParallelEnv, net: PolicyNet, instance: int, epsilon: float,
            rng: np.random.Generator, gamma: float) -> list[Sample]:
    """One episode on instance ``instance`` with epsilon-greedy ``net``: every free agent's
    decision with its target (module docstring)."""
    obs, infos = env.reset(seed=instance)
    hist: dict[str, list[tuple[int, Action, float]]] = {}
    seen: dict[str, list[tuple[NDArray[np.float32], NDArray[np.int8], int]]] = {}
    while env.agents:
        chosen = act(net, obs, free_agents(env, infos), epsilon, rng)
        epoch = env.epoch
        actions = {a: env.action_of(a, s) for a, s in chosen.items()}
        for a, s in chosen.items():
            seen.setdefault(a, []).append((obs[a]["observation"], obs[a]["action_mask"], s))
        obs, _r, _te, _tr, infos = env.step(chosen)
        for a in chosen:
            hist.setdefault(a, []).append((epoch, actions[a], infos[a]["engaged"]))
    out: list[Sample] = []
    for a in sorted(hist):
        for (x, m, s), y in zip(seen[a], _targets(hist[a], gamma), strict=True):
            out.append((x, m, s, y))
    return out


def _batch_loss(net: PolicyNet, batch: list[Sample]) -> torch.Tensor:
    x = torch.from_numpy(np.stack([b[0] for b in batch]))
    m = torch.from_numpy(np.stack([b[1] for b in batch]))
    a = torch.tensor([b[2] for b in batch], dtype=torch.long)
    y = torch.tensor([b[3] for b in batch], dtype=torch.float32)
    q = net(x, m).gather(1, a[:, None]).squeeze(1)
    return nn.functional.binary_cross_entropy_with_logits(q, y)


def loss_on(net: PolicyNet, samples: list[Sample]) -> float:
    """The training loss of ``net`` on ``samples`` (for held-out evaluation)."""
    with torch.no_grad():
        return float(_batch_loss(net, samples).item())


def train_madl(env: SwarmParallelEnv, episodes: int, seed: int, *,
               config: MadlConfig = MadlConfig(), progress: ProgressFn | None = None,
               checkpoint: CheckpointFn | None = None, checkpoint_every: int = 0,
               resume: dict[str, Any] | None = None) -> tuple[PolicyNet, Curve]:
    """Train a MADL network for ``episodes`` episodes of ``env`` (global knowledge).

    ``checkpoint`` is given the whole training state after every ``checkpoint_every``
    episodes; ``resume`` (such a state) continues from it, to the weights an
    uninterrupted training ends with (every draw is keyed by the episode)."""
    setup_inference()  # one thread: reproducible, and kind to a shared machine
    torch.manual_seed(seed)
    net = PolicyNet(config.hidden)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    buffer: list[Sample] = []
    curve = Curve()
    # decisions of a random policy on an instance training never sees: the loss on them
    # shows the fit improving while the training loss rises with the share of positives
    held = collect(env, net, HELD_OUT_SEED, 1.0, generator(seed, "madl-held-out"), config.gamma)
    start = 0
    if resume is not None:
        net.load_state_dict(resume["net"])
        opt.load_state_dict(resume["opt"])
        buffer, curve, start = resume["buffer"], resume["curve"], int(resume["episode"])
        torch.set_rng_state(resume["torch_rng"])
    for ep in range(start, episodes):
        interrupts.raise_pending()  # a Ctrl-C some C code swallowed ends it here
        eps = epsilon_at(ep, episodes)
        buffer.extend(collect(env, net, TRAIN_SEED_BASE + seed * 100_000 + ep, eps,
                              generator(seed, "madl-explore", ep), config.gamma))
        del buffer[:-config.buffer]
        done = completion(env)
        losses = []
        brng = generator(seed, "madl-batch", ep)
        for _ in range(config.updates_per_episode if buffer else 0):
            idx = brng.integers(0, len(buffer), min(config.batch, len(buffer)))
            loss = _batch_loss(net, [buffer[i] for i in idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.item()))
        row = {"loss": float(np.mean(losses)) if losses else float("nan"),
               "completion": done, "epsilon": eps}
        row["held_out"] = loss_on(net, held)
        curve.add(ep, row["loss"], row["completion"], eps, row["held_out"])
        if progress is not None:
            progress(ep, row)
        if checkpoint is not None and checkpoint_every > 0 and (ep + 1) % checkpoint_every == 0:
            checkpoint({"episode": ep + 1, "net": net.state_dict(), "opt": opt.state_dict(),
                        "buffer": buffer, "curve": curve, "torch_rng": torch.get_rng_state()})
    net.eval()
    return net, curve


def describe() -> dict[str, Any]:
    """The hyper-parameters, for the checkpoint's metadata."""
    return {"method": "madl", **MadlConfig().__dict__}
