"""Hand-built views and a lockstep driver for algorithm unit tests (no world, no radio).

The driver plays the runtime's part with no world and no radio: every agent hears
every other agent's frame of the previous phase, filtered by the ``expect`` set it
declared (None: everyone), inboxes sorted by sender id, until all have committed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from swarm.agent.actions import Action
from swarm.agent.algorithm import Algorithm, Params, Received
from swarm.agent.views import EpochView, Kind, SelfState, SensedPoint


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


def drive(algo: type[Algorithm], params: Params, views: Sequence[EpochView], *, seed: int = 0,
          max_phases: int = 500) -> tuple[dict[int, Action], int, list[dict[int, Any]]]:
    """Run one epoch of ``algo`` for the agents of ``views``; (commits, phases, sent per phase)."""
    agents = {v.me.id: algo(v.me.id, params, seed) for v in views}
    commits: dict[int, Action] = {}
    sent: dict[int, Any] = {}
    expect: dict[int, frozenset[int] | None] = {}
    for v in sorted(views, key=lambda v: v.me.id):
        st = agents[v.me.id].on_epoch_start(v)
        expect[v.me.id] = st.expect
        if st.send is not None:
            sent[v.me.id] = st.send
        if st.commit is not None:
            commits[v.me.id] = st.commit
    history = [dict(sent)]
    phases = 0
    while len(commits) < len(agents) and phases < max_phases:
        nxt: dict[int, Any] = {}
        for a in sorted(agents):
            want = expect[a]
            box = [Received(s, m) for s, m in sorted(sent.items())
                   if s != a and (want is None or s in want)]
            st = agents[a].on_phase(box)
            expect[a] = st.expect
            if st.send is not None:
                nxt[a] = st.send
            if st.commit is not None and a not in commits:
                commits[a] = st.commit
        sent = nxt
        history.append(dict(sent))
        phases += 1
    return commits, phases, history
