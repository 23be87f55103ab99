"""What both trainers share: seeded acting in the environment, greedy evaluation, and the
training curve (losses and completion per episode)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from swarm.algorithms.policy_net import PolicyNet
from swarm.learn.env import SwarmParallelEnv
from swarm.rng import generator

#: instance seeds of the training episodes start here: the evaluation instances are 0-4
#: (``swarm run --seed 0..4``), so training never sees them (paper Section 5.3)
TRAIN_SEED_BASE = 1000
#: the instance of the held-out decisions (neither an evaluation nor a training instance)
HELD_OUT_SEED = 999

ProgressFn = Callable[[int, dict[str, float]], None]


@dataclass
class Curve:
    """One row per training episode."""

    episode: list[int] = field(default_factory=list)
    loss: list[float] = field(default_factory=list)
    completion: list[float] = field(default_factory=list)
    epsilon: list[float] = field(default_factory=list)
    #: loss on a fixed held-out set of decisions, where the method has one (MADL)
    held_out: list[float] = field(default_factory=list)

    def add(self, episode: int, loss: float, completion: float, epsilon: float,
            held_out: float | None = None) -> None:
        self.episode.append(episode)
        self.loss.append(loss)
        self.completion.append(completion)
        self.epsilon.append(epsilon)
        if held_out is not None:
            self.held_out.append(held_out)

    def as_dict(self) -> dict[str, list[Any]]:
        return {"episode": self.episode, "loss": self.loss, "completion": self.completion,
                "epsilon": self.epsilon, "held_out_loss": self.held_out}


def free_agents(env: SwarmParallelEnv, infos: dict[str, dict[str, Any]]) -> list[str]:
    """The agents of the current epoch that take a decision (not busy)."""
    return [a for a in env.agents if not infos[a]["busy"]]


#: temperature of the "nearest" exploration prior, in radii (1 km at the default 8 km:
#: HoAs-PALN's tau, Eq. 20-21)
PRIOR_TAU = 0.125


def prior_slot(observation: NDArray[np.float32], mask: NDArray[np.int8],
               rng: np.random.Generator) -> int:
    """An exploratory slot drawn like HoAs-PALN's tentative action: softmax over minus the
    distance to each candidate point; "stay" only when there is no candidate."""
    from swarm.algorithms.observation import N_CAND, N_OWN, STAY

    cand = np.flatnonzero(mask[:STAY])
    if not len(cand):
        return STAY
    d = np.array([observation[N_OWN + k * N_CAND + 2] for k in cand], dtype=np.float64)
    w = np.exp(-(d - d.min()) / PRIOR_TAU)
    return int(cand[rng.choice(len(cand), p=w / w.sum())])


def act(net: PolicyNet, obs: dict[str, dict[str, NDArray[Any]]], agents: list[str],
        epsilon: float, rng: np.random.Generator, explore: str = "uniform") -> dict[str, int]:
    """Epsilon-greedy slots for ``agents`` (one batched forward pass). The exploratory
    action is uniform over the allowed slots, or drawn from :func:`prior_slot`."""
    if not agents:
        return {}
    x = torch.from_numpy(np.stack([obs[a]["observation"] for a in agents]))
    m = torch.from_numpy(np.stack([obs[a]["action_mask"] for a in agents]))
    with torch.no_grad():
        best = torch.argmax(net(x, m), dim=1).numpy()
    out: dict[str, int] = {}
    for k, a in enumerate(agents):
        if epsilon > 0 and rng.random() < epsilon:
            if explore == "prior":
                out[a] = prior_slot(obs[a]["observation"], obs[a]["action_mask"], rng)
            else:
                allowed = np.flatnonzero(obs[a]["action_mask"])
                out[a] = int(allowed[rng.integers(len(allowed))])
        else:
            out[a] = int(best[k])
    return out


def completion(env: SwarmParallelEnv) -> float:
    """Completed / all tasks of the episode so far."""
    n = len(env.world.task_ids)
    return env.world.counters.tasks_done / n if n else 0.0


def evaluate(net: PolicyNet, env: SwarmParallelEnv, seeds: list[int]) -> list[float]:
    """Greedy completion on each instance of ``seeds`` (no exploration)."""
    rng = generator(0, "evaluate")
    out = []
    for s in seeds:
        obs, infos = env.reset(seed=s)
        while env.agents:
            obs, _r, _te, _tr, infos = env.step(act(net, obs, free_agents(env, infos), 0.0, rng))
        out.append(completion(env))
    return out


def epsilon_at(episode: int, episodes: int, start: float = 1.0, end: float = 0.05,
               share: float = 0.6) -> float:
    """Linear exploration decay over the first ``share`` of the episodes."""
    span = max(1.0, share * episodes)
    return max(end, start - (start - end) * episode / span)


#: ``(state) -> None``: called with the whole training state every few episodes (a
#: checkpoint to resume from: :func:`swarm.learn.madl.train_madl` ``resume=``)
CheckpointFn = Callable[[dict[str, Any]], None]
