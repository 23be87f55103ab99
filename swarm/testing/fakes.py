"""Hand-built views and a lockstep driver for algorithm tests: no world, no transport.

:func:`lockstep` runs one epoch of an algorithm for hand-built views through the same
host loop and the same lockstep driver the memory runtime uses
(:func:`~swarm.runtime.host.lockstep_epoch`): it feeds the host's own batches back to it,
phase by phase. Who hears whom: ``"everyone"`` (every
agent hears every other) or ``"radius"`` (the sender's radius on the views' positions);
either way an agent's inbox holds only the senders its ``expect`` set names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Literal, NamedTuple

import numpy as np

from swarm.agent.actions import Action
from swarm.agent.algorithm import Algorithm, Params, Received, Step
from swarm.agent.messages import MessageCodec
from swarm.agent.views import EpochView, Kind, SelfState, SensedPoint
from swarm.runtime.base import OnAir
from swarm.runtime.host import StepHook, lockstep_epoch, make_host
from swarm.runtime.spec import HostSpec
from transport.frame import decode_batch, encode_batch


def me(id: int, kind: Kind, x: float, y: float, *, power: float = 30.0, full: float = 30.0,
       speed: float | None = None, radius: float = 8.0, up: float = 0.0, down: float = 60.0,
       rate: float = 10.0, busy: bool = False) -> SelfState:
    spd = speed if speed is not None else {Kind.UAV: 1.0, Kind.WORKER: 0.2, Kind.VEHICLE: 0.5}[kind]
    is_uav = kind == Kind.UAV
    return SelfState(id=id, kind=kind, x=x, y=y, speed=spd, radius=radius, uptime=up,
                     downtime=down, full_power=full if is_uav else 0.0,
                     power=power if is_uav else 0.0,
                     charge_rate=rate if kind == Kind.VEHICLE else 0.0, busy=busy)


def task(id: int, x: float, y: float, cost: float = 3.0) -> SensedPoint:
    return SensedPoint(id, x, y, cost, 1.0)


def charge(id: int, x: float, y: float) -> SensedPoint:
    return SensedPoint(id, x, y, 0.0, 1.0)


def view(s: SelfState, tasks: Sequence[SensedPoint], charges: Sequence[SensedPoint], *,
         t: float = 0.0, epoch: int = 0, sense_all: bool = False) -> EpochView:
    """The view of ``s``: points within its radius (every point if ``sense_all``)."""
    def near(p: SensedPoint) -> bool:
        return sense_all or ((p.x - s.x) ** 2 + (p.y - s.y) ** 2) ** 0.5 <= s.radius
    return EpochView(epoch=epoch, t_min=t, me=s, tasks=tuple(p for p in tasks if near(p)),
                     charges=tuple(p for p in charges if near(p)))


class Ping(NamedTuple):
    """:class:`Echo`'s message: the phase it is said in."""

    phase: int


class Echo(Algorithm):
    """A fake agent for runtime tests: says its phase every phase, waits for whoever it
    heard first (its neighbour table), commits ``stay`` at phase 3; ``heard`` keeps the
    senders of every phase's inbox."""

    name: ClassVar[str] = "echo-test"
    messages: ClassVar[tuple[type, ...]] = (Ping,)

    def on_epoch_start(self, view: EpochView) -> Step:
        self.heard: list[list[int]] = []
        self.table: frozenset[int] | None = None
        return Step(send=Ping(0))

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        self.heard.append([r.sender for r in inbox])
        if self.table is None:
            self.table = frozenset(r.sender for r in inbox)
        n = len(self.heard)
        return Step(send=Ping(n), expect=self.table, commit=Action.stay() if n == 3 else None)


class Lockstep(NamedTuple):
    """What one driven epoch gave: commits, the agents' logic, phases, and the messages
    sent in each phase (``sent[0]`` at the epoch start), by sender."""

    commits: dict[int, Action]
    logic: Mapping[int, Algorithm]
    phases: int
    sent: list[dict[int, Any]]


def lockstep(algo: type[Algorithm], params: Params, views: Sequence[EpochView], *,
             seed: int = 0, max_phases: int = 500,
             hearing: Literal["everyone", "radius"] = "everyone",
             hook: StepHook | None = None) -> Lockstep:
    """Run one epoch of ``algo`` for the agents of ``views`` until all have committed
    (agents still undecided at ``max_phases`` stay, as in every runtime)."""
    ids = np.array([v.me.id for v in views], dtype=np.int64)
    host, _ = make_host(HostSpec(algo, params, seed, max_phases=max_phases), ids.tolist(),
                        step_hook=hook, hear_everyone=hearing == "everyone")
    codec = MessageCodec(algo.messages)
    sent: list[dict[int, Any]] = []

    def feed(out: Mapping[str, list[bytes]]) -> None:  # the host hears its own frames
        for data in (encode_batch(v) for _, v in sorted(out.items())):
            host.receive(data)

    on_air = OnAir(ids, np.array([[v.me.x, v.me.y] for v in views]).reshape(-1, 2),
                   np.array([v.me.radius for v in views], dtype=np.float64))
    o = lockstep_epoch(host, views[0].epoch if views else 0, on_air, views, feed,
                       on_phase=lambda _h, out: sent.append(_messages(out, codec)))
    return Lockstep({a: c.action for a, c in o.commits.items()}, host.logic, o.phases, sent)


def _messages(out: Mapping[str, list[bytes]], codec: MessageCodec) -> dict[int, Any]:
    frames = [f for v in out.values() for f in decode_batch(encode_batch(v))[0]]
    return {f.sender: codec.unpack(f.body) for f in sorted(frames, key=lambda f: f.sender)}


def drive(algo: type[Algorithm], params: Params, views: Sequence[EpochView], *, seed: int = 0,
          max_phases: int = 500) -> tuple[dict[int, Action], int, list[dict[int, Any]]]:
    """One epoch where everyone hears everyone: (commits, phases, sent per phase)."""
    r = lockstep(algo, params, views, seed=seed, max_phases=max_phases)
    return r.commits, r.phases, r.sent
