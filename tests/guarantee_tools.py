"""Shared helpers of the tests of the algorithms with guarantees (CBBA, GRAPE, HoAs-MGM).

``drive`` is a minimal lockstep network for hand-built views (no transport, no
world): it delivers each phase's messages to the agents within range that
expect them, exactly as the host does. ``run_checked`` runs a whole
simulation in memory and calls ``check`` after every epoch with the epoch's
outcome and the agents' logic objects, so a test can assert a property of the
state each epoch ended in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from scenarios.convert import world_setup
from swarm.agent.actions import Action
from swarm.agent.algorithm import Algorithm, Received, Step
from swarm.agent.registry import make_params
from swarm.agent.views import EpochView, Kind, SelfState, SensedPoint
from swarm.algorithms import get_algorithm
from swarm.radio import RadioConfig
from swarm.runtime.base import EpochOutcome, OnAir
from swarm.runtime.host import Commit
from swarm.runtime.memory import MemoryRuntime
from swarm.simulation import RunConfig, simulate
from tools.runner import resolve_scenario

Hook = Callable[[int, Mapping[int, Algorithm], dict[int, Step]], dict[int, Step]]


def me(aid: int, kind: Kind, x: float, y: float, *, power: float = 30.0, busy: bool = False,
       radius: float = 8.0) -> SelfState:
    speed = {Kind.UAV: 1.0, Kind.WORKER: 0.2, Kind.VEHICLE: 0.5}[kind]
    full = 30.0 if kind == Kind.UAV else 0.0
    return SelfState(id=aid, kind=kind, x=x, y=y, speed=speed, radius=radius, uptime=0.0,
                     downtime=120.0, full_power=full, power=power if kind == Kind.UAV else 0.0,
                     charge_rate=10.0 if kind == Kind.VEHICLE else 0.0, busy=busy)


def point(pid: int, x: float, y: float, cost: float = 3.0) -> SensedPoint:
    return SensedPoint(id=pid, x=x, y=y, cost=cost, weight=1.0)


def view(state: SelfState, tasks: Sequence[SensedPoint], charges: Sequence[SensedPoint],
         epoch: int = 0) -> EpochView:
    near = [p for p in tasks if math.hypot(p.x - state.x, p.y - state.y) <= state.radius]
    nc = [c for c in charges if math.hypot(c.x - state.x, c.y - state.y) <= state.radius]
    return EpochView(epoch=epoch, t_min=0.0, me=state, tasks=tuple(near), charges=tuple(nc))


def drive(algorithm: str, views: Sequence[EpochView], *, params: dict[str, Any] | None = None,
          seed: int = 0, max_phases: int = 300, hook: Hook | None = None
          ) -> tuple[dict[int, Action], dict[int, Algorithm], int]:
    """Run one epoch of ``algorithm`` on hand-built views; returns (commits, logic, phases)."""
    cls = get_algorithm(algorithm)
    p = make_params(cls, params or {})
    logic = {v.me.id: cls(v.me.id, p, seed) for v in views}
    pos = {v.me.id: (v.me.x, v.me.y, v.me.radius) for v in views}
    steps = {v.me.id: logic[v.me.id].on_epoch_start(v) for v in views}
    commits: dict[int, Action] = {}
    phase = 0
    while True:
        for a, s in steps.items():
            if s.commit is not None and a not in commits:
                commits[a] = s.commit
        if len(commits) == len(logic) or phase >= max_phases:
            return commits, logic, phase
        phase += 1
        sends = sorted((a, s.send) for a, s in steps.items() if s.send is not None)
        nxt: dict[int, Step] = {}
        for a, lg in logic.items():
            want = steps[a].expect
            box = [Received(s, m) for s, m in sends
                   if s != a and math.hypot(pos[s][0] - pos[a][0], pos[s][1] - pos[a][1]) <= pos[s][2]
                   and (want is None or s in want)]
            nxt[a] = lg.on_phase(box)
        steps = hook(phase, logic, nxt) if hook is not None else nxt


Check = Callable[[int, EpochOutcome, Mapping[int, Any]], None]


def run_checked(algorithm: str, check: Check, *, scenario: str = "random_1", seed: int = 0,
                limit_time: float = 60.0) -> list[dict[str, Any]]:
    """Simulate and call ``check(epoch, outcome, logic)`` after every epoch; returns the epoch log."""
    scen = resolve_scenario(scenario, seed)
    cls = get_algorithm(algorithm)
    rt = MemoryRuntime(cls, make_params(cls, {}), seed, [a.id for a in scen.agents], RadioConfig(),
                       cell_km=max(a.radius for a in scen.agents))
    inner = rt.run_epoch

    def run_epoch(epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome:
        out = inner(epoch, views, on_air)
        check(epoch, out, rt.host.logic)
        return out

    rt.run_epoch = run_epoch  # type: ignore[method-assign]
    try:
        _, rec = simulate(world_setup(scen), RunConfig(limit_time=limit_time), rt)
    finally:
        rt.close()
    return rec.epochs


def deciding(out: EpochOutcome, logic: Mapping[int, Any]) -> dict[int, Commit]:
    """The commits of the agents that took a decision this epoch (busy agents excluded)."""
    return {a: c for a, c in out.commits.items() if not logic[a]._view.me.busy}
