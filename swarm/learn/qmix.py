"""QMIX training: per-agent Q networks (one shared :class:`PolicyNet` over local
observations), TorchRL's monotone mixer (``torchrl.modules.QMixer``: hypernetworks over
the global state give non-negative mixing weights), a target network, epsilon-greedy
exploration, reward = tasks completed in the interval (charging left out).

The transition of one epoch holds the free agents of that epoch only: the set changes
from epoch to epoch (online windows, busy spells), so the replay keeps whole episodes
and a transition's next observations are the next epoch's. TorchRL's replay buffers
store fixed-shape tensors; padding every epoch to all agents of the scenario would
multiply the memory by four, so the replay here is a plain list of episodes. In the
mixer every agent of the scenario has a slot; an agent that takes no decision in an
epoch contributes a Q value of 0.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torchrl.modules import QMixer

from swarm.algorithms.policy_net import PolicyNet, setup_inference
from swarm.infra import interrupts
from swarm.learn import common
from swarm.learn.env import STATE_SIZE, SwarmParallelEnv
from swarm.rng import generator


@dataclass(frozen=True)
class QmixConfig:
    hidden: int = 64
    mixing_embed: int = 16
    lr: float = 1e-3
    gamma: float = 0.7  # per 5-minute epoch: a task pays off within a few epochs
    batch: int = 32  # transitions (epochs) per update
    updates_per_step: int = 1
    target_every: int = 50  # updates between target-network copies
    episodes_kept: int = 60
    grad_clip: float = 10.0
    #: exploratory actions: "prior" (HoAs-PALN's softmax over distance) or "uniform"
    explore: str = "prior"


@dataclass
class _Epoch:
    obs: NDArray[np.float16]  # [n, OBS_SIZE]
    mask: NDArray[np.int8]  # [n, SLOTS]
    action: NDArray[np.int64]  # [n]
    slot: NDArray[np.int64]  # [n] index of the agent in possible_agents
    state: NDArray[np.float32]
    reward: float


def _epoch_of(env: SwarmParallelEnv, obs: dict[str, dict[str, NDArray[Any]]],
              agents: list[str], chosen: dict[str, int], index: dict[str, int]) -> _Epoch:
    from swarm.algorithms.observation import OBS_SIZE, SLOTS

    if agents:
        x = np.stack([obs[a]["observation"] for a in agents]).astype(np.float16)
        m = np.stack([obs[a]["action_mask"] for a in agents])
    else:
        x, m = np.zeros((0, OBS_SIZE), np.float16), np.zeros((0, SLOTS), np.int8)
    return _Epoch(x, m, np.array([chosen[a] for a in agents], dtype=np.int64),
                  np.array([index[a] for a in agents], dtype=np.int64), env.state(), 0.0)


class _Learner:
    def __init__(self, n_agents: int, config: QmixConfig) -> None:
        self.config = config
        self.n = n_agents
        self.net = PolicyNet(config.hidden)
        self.mixer = QMixer(state_shape=(STATE_SIZE,), mixing_embed_dim=config.mixing_embed,
                            n_agents=n_agents, device="cpu")
        self.target_net = copy.deepcopy(self.net)
        self.target_mixer = copy.deepcopy(self.mixer)
        self.params = [*self.net.parameters(), *self.mixer.parameters()]
        self.opt = torch.optim.Adam(self.params, lr=config.lr)
        self.updates = 0

    def _q_tot(self, epochs: list[_Epoch], net: PolicyNet, mixer: QMixer,
               actions: list[torch.Tensor] | None) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """Q_tot of each epoch for ``actions`` (None: the greedy actions of ``self.net``),
        and the per-epoch greedy actions used."""
        b = len(epochs)
        counts = [len(e.action) for e in epochs]
        x = torch.from_numpy(np.concatenate([e.obs for e in epochs]).astype(np.float32))
        m = torch.from_numpy(np.concatenate([e.mask for e in epochs]))
        q = net(x, m) if len(x) else torch.zeros((0, m.shape[1]))
        if actions is None:  # double Q: the online network picks, the target evaluates
            with torch.no_grad():
                best = torch.argmax(self.net(x, m), dim=1) if len(x) else torch.zeros(0, dtype=torch.long)
            acts = list(torch.split(best, counts))
        else:
            acts = actions
        a = torch.cat(acts) if acts else torch.zeros(0, dtype=torch.long)
        chosen = q.gather(1, a[:, None]).squeeze(1) if len(a) else torch.zeros(0)
        rows = torch.repeat_interleave(torch.arange(b), torch.tensor(counts, dtype=torch.long))
        slots = torch.from_numpy(np.concatenate([e.slot for e in epochs]))
        per_agent = torch.zeros((b, self.n)).index_put((rows, slots), chosen)
        state = torch.from_numpy(np.stack([e.state for e in epochs]))
        return mixer(per_agent[:, :, None], state).reshape(b), acts

    def update(self, batch: list[tuple[_Epoch, _Epoch | None]]) -> float:
        cur = [c for c, _ in batch]
        q_tot, _ = self._q_tot(cur, self.net, self.mixer,
                               [torch.from_numpy(c.action) for c in cur])
        reward = torch.tensor([c.reward for c in cur], dtype=torch.float32)
        target = reward.clone()
        live = [k for k, (_, n) in enumerate(batch) if n is not None]
        if live:
            nxt = [batch[k][1] for k in live]
            with torch.no_grad():
                q_next, _ = self._q_tot(nxt, self.target_net, self.target_mixer, None)  # type: ignore[arg-type]
            target[live] += self.config.gamma * q_next
        loss = torch.nn.functional.smooth_l1_loss(q_tot, target)
        self.opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, self.config.grad_clip)
        self.opt.step()
        self.updates += 1
        if self.updates % self.config.target_every == 0:
            self.target_net.load_state_dict(self.net.state_dict())
            self.target_mixer.load_state_dict(self.mixer.state_dict())
        return float(loss.item())


def train_qmix(env: SwarmParallelEnv, episodes: int, seed: int, *,
               config: QmixConfig = QmixConfig(), progress: common.ProgressFn | None = None,
               checkpoint: common.CheckpointFn | None = None, checkpoint_every: int = 0,
               resume: dict[str, Any] | None = None) -> tuple[PolicyNet, common.Curve]:
    """Train QMIX for ``episodes`` episodes of ``env`` (local knowledge); returns the
    per-agent Q network (the mixer is for training only) and the curve. ``checkpoint``,
    ``checkpoint_every`` and ``resume`` as in :func:`swarm.learn.madl.train_madl`."""
    setup_inference()  # one thread: reproducible, and kind to a shared machine
    torch.manual_seed(seed)
    index = {a: k for k, a in enumerate(env.possible_agents)}
    learner = _Learner(len(index), config)
    replay: list[list[_Epoch]] = []
    curve = common.Curve()
    nets = ("net", "mixer", "target_net", "target_mixer", "opt")
    start = 0
    if resume is not None:
        for name in nets:
            getattr(learner, name).load_state_dict(resume[name])
        learner.updates = int(resume["updates"])
        replay, curve, start = resume["replay"], resume["curve"], int(resume["episode"])
        torch.set_rng_state(resume["torch_rng"])
    for ep in range(start, episodes):
        interrupts.raise_pending()  # a Ctrl-C some C code swallowed ends it here
        rng = generator(seed, "qmix-explore", ep)
        brng = generator(seed, "qmix-batch", ep)
        eps = common.epsilon_at(ep, episodes)
        obs, infos = env.reset(seed=common.TRAIN_SEED_BASE + seed * 100_000 + ep)
        episode: list[_Epoch] = []
        replay.append(episode)
        del replay[:-config.episodes_kept]
        losses: list[float] = []
        while env.agents:
            free = common.free_agents(env, infos)
            chosen = common.act(learner.net, obs, free, eps, rng, explore=config.explore)
            rec = _epoch_of(env, obs, free, chosen, index)
            obs, rewards, _te, _tr, infos = env.step(chosen)
            rec.reward = next(iter(rewards.values()), 0.0)
            episode.append(rec)
            pool = [(e, t) for e, epi in enumerate(replay) for t in range(len(epi))
                    if not (epi is episode and t == len(epi) - 1)]
            for _ in range(config.updates_per_step if len(pool) >= config.batch else 0):
                pick = brng.choice(len(pool), config.batch, replace=False)
                batch = []
                for p in pick:
                    e, t = pool[int(p)]
                    epi = replay[e]
                    batch.append((epi[t], epi[t + 1] if t + 1 < len(epi) else None))
                losses.append(learner.update(batch))
        row = {"loss": float(np.mean(losses)) if losses else float("nan"),
               "completion": common.completion(env), "epsilon": eps}
        curve.add(ep, row["loss"], row["completion"], eps)
        if progress is not None:
            progress(ep, row)
        if checkpoint is not None and checkpoint_every > 0 and (ep + 1) % checkpoint_every == 0:
            checkpoint({"episode": ep + 1, "updates": learner.updates, "replay": replay,
                        "curve": curve, "torch_rng": torch.get_rng_state(),
                        **{name: getattr(learner, name).state_dict() for name in nets}})
    learner.net.eval()
    return learner.net, curve


def describe() -> dict[str, Any]:
    """The hyper-parameters, for the checkpoint's metadata."""
    return {"method": "qmix", **QmixConfig().__dict__}
