"""A PettingZoo ``ParallelEnv`` over the real world, scenarios and radio rules.

One step is one decision epoch. At each epoch start the world advances to the epoch's
minute, every online agent beacons through the run's radio (:func:`~swarm.radio.make_radio`:
the same range rule, loss draws and partitions as a run), and every agent gets the observation
of :func:`swarm.algorithms.observation.observe` from its own view, its charge memory
and the beacons delivered to it: exactly what the ``madl`` / ``qmix`` algorithms build
at execution. Actions index the observation's candidate slots; the world applies them
as commits and runs to the next epoch.

Agents are the online agents of the epoch: an agent appears at its uptime and
terminates at its downtime (or when it is stranded without energy); everyone left is
truncated at LimitTime. PettingZoo does not let an agent come back once it has left,
so an agent that is busy (executing a task or charging) stays in ``agents`` with only
"stay" allowed by its mask and ``infos[agent]["busy"]`` true: it takes no decision,
as in a run.

Rewards are the tasks completed during the interval, the same team reward for every
agent (charging is left out, as the paper's MARL does). ``infos[agent]["engaged"]``
is 1 when the agent started working on the point it chose (a task, or a charge)
during the interval: the immediate signal MADL is trained on. :meth:`state` is the
global state for centralized training only: a grid over the whole area of open tasks,
charge points, free UAVs, workers and vehicles, busy agents and UAV energy, plus the
elapsed fraction of the mission.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from swarm.agent.actions import Action, ActionKind
from swarm.agent.messages import Beacon, MessageCodec
from swarm.agent.views import EpochView, Kind
from swarm.algorithms.common import ChargeMemory, beacon_of
from swarm.algorithms.observation import OBS_SIZE, SLOTS, Observation, empty_observation, observe
from swarm.radio import RadioConfig, make_radio
from swarm.simulation import RunConfig
from swarm.world import EpochClock, World, WorldSetup
from swarm.world.engine import BUSY
from transport.frame import Frame, encode_frame

STATE_GRID = 10
STATE_CHANNELS = 7
STATE_SIZE = STATE_CHANNELS * STATE_GRID * STATE_GRID + 1
_KIND_NAME = {Kind.UAV: "uav", Kind.WORKER: "worker", Kind.VEHICLE: "vehicle"}


@dataclass(frozen=True)
class Instance:
    """One episode's world: the setup, its radio settings and a name."""

    setup: WorldSetup
    radio: RadioConfig
    name: str


InstanceFn = Callable[[int], Instance]


class SwarmParallelEnv(ParallelEnv[str, dict[str, NDArray[Any]], int]):
    """Decision epochs of one scenario family as a PettingZoo parallel environment.

    ``instances(seed)`` gives the world of an episode (for a generator: instance
    ``seed``); ``reset(seed=s)`` switches to instance ``s`` and radio seed ``s``.
    ``knowledge="global"`` gives every agent every point and every beacon (MADL's
    distribution map); ``"local"`` is the radio's range rule (QMIX, and every local method).
    """

    metadata: dict[str, Any] = {"name": "swarm_v0", "render_modes": [], "is_parallelizable": True}  # noqa: RUF012

    def __init__(self, instances: InstanceFn, *, seed: int = 0, interval: float = 5.0,
                 limit_time: float = 180.0, knowledge: Literal["local", "global"] = "local",
                 render_mode: str | None = None) -> None:
        if knowledge not in ("local", "global"):
            raise ValueError(f"knowledge must be 'local' or 'global', got {knowledge!r}")
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported (none are)")
        self.render_mode = render_mode
        self._instances = instances
        self._seed = seed
        self.config = RunConfig(interval=interval, limit_time=limit_time)
        self.knowledge = knowledge
        first = instances(seed)
        self._setup_ids = tuple(sorted(a.id for a in first.setup.agents))
        self._names = {a.id: f"{_KIND_NAME[a.kind]}_{a.id}"
                       for a in sorted(first.setup.agents, key=lambda a: a.id)}
        self._ids = {n: i for i, n in self._names.items()}
        self.possible_agents: list[str] = [self._names[i] for i in self._setup_ids]
        self.agents: list[str] = []
        self._obs_space = spaces.Dict({
            "observation": spaces.Box(-np.inf, np.inf, (OBS_SIZE,), np.float32),
            "action_mask": spaces.MultiBinary(SLOTS)})
        self._act_space = spaces.Discrete(SLOTS)
        self.state_space = spaces.Box(-np.inf, np.inf, (STATE_SIZE,), np.float32)
        self.instance = first
        self._world: World | None = None
        self._obs: dict[str, Observation] = {}

    # ------------------------------------------------------------- spaces
    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self._act_space

    @property
    def world(self) -> World:
        if self._world is None:
            raise RuntimeError("call reset() first")
        return self._world

    def action_of(self, agent: str, slot: int) -> Action:
        """The action that ``slot`` stands for in ``agent``'s current observation."""
        o = self._obs.get(agent)
        return o.action(slot) if o is not None else Action.stay()

    def agent_id(self, agent: str) -> int:
        """The world's agent id of the PettingZoo agent name ``agent``."""
        return self._ids[agent]

    # ------------------------------------------------------------- episode
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, dict[str, NDArray[Any]]], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._seed = int(seed)
        inst = self._instances(self._seed)
        if tuple(sorted(a.id for a in inst.setup.agents)) != self._setup_ids:
            raise ValueError(f"instance {self._seed} of this scenario has other agents than "
                             f"the one the environment was made with")
        self.instance = inst
        self._world = World(inst.setup, limit_time=self.config.limit_time)
        self._radio = make_radio(inst.radio, self._seed,
                                 global_range=self.knowledge == "global")
        self._memory = {i: ChargeMemory() for i in self._setup_ids}
        self._clock = EpochClock(self._world, self.config.epoch_times())
        self._next_epoch()
        self._skip_empty()
        self._begin_epoch()
        self.agents = self._live()
        return ({a: self._obs_dict(a) for a in self.agents},
                {a: self._info(a, 0.0) for a in self.agents})

    def step(self, actions: dict[str, int]) -> tuple[
            dict[str, dict[str, NDArray[Any]]], dict[str, float], dict[str, bool],
            dict[str, bool], dict[str, dict[str, Any]]]:
        w = self.world
        before = list(self.agents)
        commits: dict[int, Action] = {}
        for name in before:
            if name in actions:
                commits[self._ids[name]] = self._obs[name].action(int(actions[name]))
        work0 = list(w.work_start)
        busy0 = [w.busy(i) for i in range(len(w.specs))]
        done0 = w.counters.tasks_done
        w.apply(commits)
        last = not self._next_epoch() or not self._skip_empty()
        reward = float(w.counters.tasks_done - done0)
        engaged: dict[str, float] = {}
        for name in before:
            i = w.index_of[self._ids[name]]
            act = commits.get(self._ids[name], Action.stay())
            started = w.work_start[i] != work0[i] or (w.busy(i) and not busy0[i])
            engaged[name] = 1.0 if act.kind != ActionKind.STAY and started else 0.0
        if not last:
            self._begin_epoch()
        live = [] if last else self._live()
        gone = set(before) - set(live)
        keys = [a for a in self.possible_agents if a in set(before) | set(live)]
        obs = {a: self._obs_dict(a) for a in keys}
        rewards = dict.fromkeys(keys, reward)
        terminated = {a: a in gone and not last for a in keys}
        truncated = {a: last for a in keys}
        infos = {a: self._info(a, engaged.get(a, 0.0)) for a in keys}
        self.agents = live
        return obs, rewards, terminated, truncated, infos

    def state(self) -> NDArray[np.float32]:
        """The global state (centralized training only): see the module docstring."""
        w = self.world
        s = np.zeros((STATE_CHANNELS, STATE_GRID, STATE_GRID), dtype=np.float64)
        width, height = w.setup.width, w.setup.height

        def cell(x: float, y: float) -> tuple[int, int]:
            i = min(max(math.floor(x / width * STATE_GRID), 0), STATE_GRID - 1)
            j = min(max(math.floor(y / height * STATE_GRID), 0), STATE_GRID - 1)
            return i, j

        open_ = w.open_tasks()
        for t in np.flatnonzero(open_).tolist():
            s[(0, *cell(float(w.tx[t]), float(w.ty[t])))] += 1.0 / 3.0
        for c in range(len(w.cx)):
            s[(1, *cell(float(w.cx[c]), float(w.cy[c])))] += 1.0 / 3.0
        for i in w.online_indices():
            ci, cj = cell(w.x[i], w.y[i])
            if w.status[i] in BUSY:
                s[5, ci, cj] += 1.0 / 3.0
            else:
                s[2 + int(w.kind[i]), ci, cj] += 1.0 / 3.0
            if w.kind[i] == int(Kind.UAV) and w.full[i] > 0:
                s[6, ci, cj] += w.energy[i] / float(w.full[i]) / 3.0
        frac = w.now / self.config.limit_time
        return np.concatenate([s.ravel(), [frac]]).astype(np.float32)

    def close(self) -> None:
        self._world = None

    def render(self) -> None:
        return None

    # ------------------------------------------------------------ internals
    def _live(self) -> list[str]:
        w = self.world
        return [self._names[int(w.ids[i])] for i in w.online_indices() if not w.stranded[i]]

    def _skip_empty(self) -> bool:
        """Advance over epochs in which nobody is online (PettingZoo ends an episode whose
        agent list is empty); False if the mission ended on the way."""
        while not self._live():
            if not self._next_epoch():
                return False
        return True

    def _next_epoch(self) -> bool:
        """To the next epoch's start (:class:`swarm.world.EpochClock`); False at the end."""
        return self._clock.next()

    @property
    def epoch(self) -> int:
        """The epoch the world is at (the number of epochs once the mission has ended)."""
        return self._clock.epoch

    def _begin_epoch(self) -> None:
        """Views, memories, the beacon round through the radio, and every observation."""
        w = self.world
        online = w.online_indices()
        views = w.views(self.epoch, online, sense_all=self.knowledge == "global")
        views = [self._memory[v.me.id].extend(v) for v in views]
        ids = np.array([v.me.id for v in views], dtype=np.int64)
        self._radio.begin_epoch(self.epoch, ids, w.positions()[np.asarray(online, dtype=np.int64)]
                                if online else np.zeros((0, 2)),
                                w.radius[np.asarray(online, dtype=np.int64)])
        self._obs = {}
        if not views:
            return
        # the beacon phase (phase 0) through the radio: the same keyed fates as a run
        beacons: dict[int, Beacon] = {v.me.id: beacon_of(v.me) for v in views}
        nbytes = None
        if self._radio.needs_frames:  # a shared medium: every beacon's bytes, as sent
            codec = MessageCodec((Beacon,))
            nbytes = np.array([len(encode_frame(Frame(self.epoch, 0, a, codec.pack(beacons[a]),
                                                      0.0))) for a in ids.tolist()],
                              dtype=np.int64)
        heard = self._radio.hear(ids, ids, 0, nbytes)
        tables: dict[int, dict[int, Beacon]] = {v.me.id: {} for v in views}
        for s_id, r_id, lost in zip(heard.sender.tolist(), heard.receiver.tolist(),
                                    heard.lost.tolist(), strict=True):
            if not lost and s_id != r_id and not beacons[s_id].busy:
                tables[r_id][s_id] = beacons[s_id]
        for v in views:
            name = self._names[v.me.id]
            if v.me.busy:
                self._obs[name] = empty_observation()
                continue
            self._obs[name] = observe(v, dict(sorted(tables[v.me.id].items())))

    def views_now(self) -> list[EpochView]:
        """The world's views of the online agents at the current epoch (for tests)."""
        w = self.world
        return w.views(self.epoch, w.online_indices(), sense_all=self.knowledge == "global")

    def _obs_dict(self, agent: str) -> dict[str, NDArray[Any]]:
        o = self._obs.get(agent) or empty_observation()
        return {"observation": o.vector, "action_mask": o.mask}

    def _info(self, agent: str, engaged: float) -> dict[str, Any]:
        w = self.world
        i = w.index_of[self._ids[agent]]
        return {"busy": bool(w.busy(i)) or agent not in self._obs, "engaged": engaged,
                "kind": _KIND_NAME[Kind(int(w.kind[i]))], "tasks_done": w.counters.tasks_done}
