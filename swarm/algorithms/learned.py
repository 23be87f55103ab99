"""The per-agent algorithm that commits a trained network's greedy action (the base of
``madl`` and ``qmix``).

Torch is imported only when an agent of a learned row is made (:mod:`swarm.algorithms.policy_net`),
so registering ``madl`` / ``qmix`` costs nothing and every other command works without
the ``[learn]`` extra.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import Any, ClassVar

from pydantic import Field, field_validator, model_validator

from swarm.agent.algorithm import Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.views import EpochView
from swarm.algorithms.common import BeaconFirst, neighbour_table
from swarm.algorithms.observation import observe
from swarm.infra.collector import big_import
from swarm.learn import checkpoints, learning_available


def _shipped_dir() -> Path:
    """The folder of the shipped checkpoints, found through the package that holds them."""
    folder = resources.files(checkpoints)
    if not isinstance(folder, Path):  # a zipped install: torch.load needs a real file
        raise RuntimeError(f"the shipped checkpoints are not on the file system ({folder})")
    return folder


#: shipped checkpoints (package data of :mod:`swarm.learn.checkpoints`)
CHECKPOINT_DIR = _shipped_dir()


class LearnedParams(Params):
    """Where the policy's weights come from."""

    #: the method whose checkpoints these weights must be (a row's own parameters say)
    method: ClassVar[str | None] = None

    weights: str | None = Field(
        None, description="a checkpoint file (`swarm train`); default: the shipped one")

    @field_validator("weights")
    @classmethod
    def _exists(cls, v: str | None) -> str | None:
        if v is not None and not Path(v).is_file():
            raise ValueError(f"no such checkpoint file: {v}")
        if v is not None and learning_available():
            # read now, before anything runs: a file that is not a checkpoint of this
            # method is one line here, not each host failing to make its agents
            policy_net().check(Path(v), cls.method)
        return v

    @model_validator(mode="after")
    def _torch(self) -> LearnedParams:
        if not learning_available():
            raise ValueError("learned policies need torch: pip install -e '.[learn]'")
        return self


def policy_net() -> ModuleType:
    """:mod:`swarm.algorithms.policy_net`, imported at its first use, and set for
    inference, as one big import (:func:`swarm.infra.collector.big_import`: torch's, and
    the compiler packages its deterministic mode imports)."""
    if "swarm.algorithms.policy_net" not in sys.modules:
        with big_import():
            import swarm.algorithms.policy_net

            swarm.algorithms.policy_net.setup_inference()
    return sys.modules["swarm.algorithms.policy_net"]


_NETS: dict[str, Any] = {}
_NETS_LOCK = threading.Lock()


def load_policy(path: Path, method: str | None = None) -> Any:
    """The network of checkpoint ``path`` (of ``method``, when given), loaded once per
    process (eval mode, one thread)."""
    key = f"{method}:{path.resolve()}"
    with _NETS_LOCK:
        if key not in _NETS:
            _NETS[key] = policy_net().load(path, method)
        return _NETS[key]


class LearnedPolicy(BeaconFirst):
    """A beacon round, then the trained network's greedy action over the observation.

    Subclasses name the shipped checkpoint (:attr:`checkpoint`). No global information
    enters the decision unless the subclass declares ``Knowledge.GLOBAL``.
    """

    params_type: ClassVar[type[Params]] = LearnedParams
    messages: ClassVar[tuple[type, ...]] = (Beacon,)
    checkpoint: ClassVar[str]

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        super().__init__(agent_id, params, seed)
        # loaded when the agent is made, before the first epoch: importing torch takes
        # seconds, which inside a phase would run into the Zenoh phase timeout
        self.net = load_policy(self.weights_path(), self.name)

    @classmethod
    def preload(cls, params: Params) -> None:
        # torch and the checkpoint, once, in the world before it forks its hosts (2.3-3.1
        # s of CPU a process here, which four hosts on two cores each paid at start-up)
        load_policy(cls._weights(params), cls.name)

    def weights_path(self) -> Path:
        return self._weights(self.params)

    @classmethod
    def _weights(cls, params: Params) -> Path:
        w = params.weights  # type: ignore[attr-defined]
        return Path(w) if w else CHECKPOINT_DIR / cls.checkpoint

    def step(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        if self.committed is not None:
            return Step(expect=frozenset(), standing=1)
        obs = observe(view, neighbour_table(self.agent_id, inbox))
        self.committed = obs.action(policy_net().greedy(self.net, obs.vector, obs.mask))
        self.rounds = 1
        return Step(commit=self.committed, expect=frozenset(), standing=1)  # silent from here
