"""The algorithm interface: per-agent logic that only reacts to its view and inbox.

An algorithm is a class registered by name with typed parameters (a pydantic
model). One instance lives inside one agent. Each epoch the runtime calls
``on_epoch_start(view)`` once, then ``on_phase(inbox)`` once per message phase
with the messages the radio delivered in the previous phase, sorted by sender
id. Each call returns a :class:`Step`: at most one message to broadcast, and,
once per epoch, the action to commit. After committing, an agent keeps being
called (and may keep answering) until the epoch ends, which happens when every
online agent has committed, unless its step declares that its message *stands*
(``Step.standing``): then it is not called again this epoch, and the radio repeats
its message (or its cycle of two messages) in every later phase. A committed agent
whose step sends nothing and waits for nobody (``expect`` empty) is taken as done
talking too: its silence stands (what it says could depend on nothing it hears), and
it is not called again this epoch (with ``--standing off``, every agent is called
every phase; the conformance kit checks that the schedule is the same).

A run may set a decision deadline (``--decision-deadline-s``): an agent that has not
committed when the messaging part of its causal clock passes it is asked
:meth:`Algorithm.on_deadline` for its commit, and is called as a committed agent from
then on.

The algorithm never sees the transport, the world or another agent's object.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, ClassVar, NamedTuple

from pydantic import BaseModel, ConfigDict

from swarm.agent.actions import Action
from swarm.agent.views import EpochView


class Step(NamedTuple):
    """The outcome of one call: a message to broadcast and/or a commit.

    ``expect`` names the senders this agent waits for in the next phase (its
    neighbour table); ``None`` means "whoever is in range" (the beacon phase).
    Runtimes that run phases as barriers ignore it; asynchronous runtimes wait
    for these senders up to the phase timeout. ``wait_s`` is time the call spent waiting
    on an external service (a model's answer, seconds): the host adds it to the agent's
    critical path beside the CPU time it measures.

    ``standing`` declares that the agent is done talking for this epoch: what it sends
    from this phase on no longer depends on anything it receives, and it ignores its
    inbox. ``1``: this step's message (or silence) stands for every later phase;
    ``2``: this step's message and the previous phase's one alternate. The host then
    stops calling the agent, sends the standing frame once, and every receiver's host
    delivers it in each later phase through the same radio plan (range, partitions,
    failures, loss), so every agent sees what it would have seen had the agent been
    called. ``0`` (default): an ordinary step. A declaration that is not true changes
    the schedule: the conformance kit checks it (same digest with ``--standing off``).
    """

    send: Any | None = None
    commit: Action | None = None
    expect: frozenset[int] | None = None
    wait_s: float = 0.0
    standing: int = 0


@dataclass(frozen=True, slots=True)
class Received:
    sender: int
    msg: Any


class Knowledge(Enum):
    """What an algorithm may know (docs/spec.md §3): local by default."""

    LOCAL = "local"  # radio range rule applies, sensing within Radius
    GLOBAL = "global"  # reference methods only: every online agent hears every frame


class Params(BaseModel):
    """Base of every algorithm's parameters: typed, validated, unknown keys rejected, and
    every number finite (``tau=Infinity`` is refused here, for every algorithm, rather
    than written as null into the result and its keys)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Algorithm(ABC):
    """Per-agent logic of one scheduling method."""

    name: ClassVar[str]
    params_type: ClassVar[type[Params]] = Params
    messages: ClassVar[tuple[type[Any], ...]] = ()
    knowledge: ClassVar[Knowledge] = Knowledge.LOCAL

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        self.agent_id = agent_id
        self.params = params
        self.seed = seed

    @classmethod
    def preload(cls, params: Params) -> None:
        """Load what every process that makes agents of this algorithm with ``params``
        would load anyway and is slow to load (a library, a model), once, into this
        process. The process that starts agent-host processes calls it just before it
        forks them, so each host starts with it loaded instead of loading it again. It
        must start no thread (a process that runs threads spawns its hosts instead), and
        what it loads must be what a host would load (the schedule must not change). A
        failure here is not an error: each host meets it when it makes its agents.
        Nothing by default."""
        return None

    @abstractmethod
    def on_epoch_start(self, view: EpochView) -> Step:
        """Called once per epoch for an online agent; usually returns a beacon."""

    @abstractmethod
    def on_phase(self, inbox: Sequence[Received]) -> Step:
        """Called once per phase with the messages delivered in the previous phase."""

    def on_deadline(self) -> Action | None:
        """The run's decision deadline passed before this agent committed: the action it
        commits now, on what it has heard so far; what it would commit at its round cap.
        From here on it must behave as committed (it keeps answering as a committed agent
        does). ``None`` (the default, for an algorithm that has no such rule): the host
        commits stay for it, and it keeps being called as before."""
        return None

    def figures(self) -> dict[str, Any]:
        """Optional measurements of this agent since its last ``on_epoch_start`` (nested
        maps of numbers, which are summed over agents and hosts, and lists of samples,
        which are joined); they reach ``result.json`` (:mod:`swarm.figures`)."""
        return {}
