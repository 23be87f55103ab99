"""Shared helpers of the tests of the algorithms with guarantees (CBBA, GRAPE, HoAs-MGM).

``drive`` runs hand-built views through the host loop (no transport, no world): each
phase's messages reach the agents within range that expect them. ``run_checked`` runs a whole
simulation in memory and calls ``check`` after every epoch with the epoch's
outcome and the agents' logic objects, so a test can assert a property of the
state each epoch ended in.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from swarm.agent.actions import Action
from swarm.agent.algorithm import Algorithm
from swarm.agent.registry import make_params
from swarm.agent.views import EpochView, Kind, SelfState
from swarm.algorithms import get_algorithm
from swarm.runtime.base import EpochOutcome
from swarm.runtime.host import Commit, StepHook
from swarm.runtime.memory import MemoryRuntime
from swarm.simulation import RunConfig, simulate
from swarm.testing import fakes
from swarm.testing.fakes import lockstep
from tests.helpers import host_spec, ids_of, world_of


def me(aid: int, kind: Kind, x: float, y: float, *, power: float = 30.0, busy: bool = False,
       radius: float = 8.0) -> SelfState:
    """:func:`swarm.testing.fakes.me`, online for the two hours these tests plan over."""
    return fakes.me(aid, kind, x, y, power=power, busy=busy, radius=radius, down=120.0)


point = fakes.task  # a sensed task point
view = fakes.view  # the points within the agent's radius


def drive(algorithm: str, views: Sequence[EpochView], *, params: dict[str, Any] | None = None,
          seed: int = 0, max_phases: int = 300, hook: StepHook | None = None
          ) -> tuple[dict[int, Action], Mapping[int, Algorithm], int]:
    """Run one epoch of ``algorithm`` on hand-built views, each agent hearing the senders
    within the sender's radius; returns (commits, logic, phases)."""
    cls = get_algorithm(algorithm)
    r = lockstep(cls, make_params(cls, params or {}), views, seed=seed, max_phases=max_phases,
                 hearing="radius", hook=hook)
    return r.commits, r.logic, r.phases


Check = Callable[[int, EpochOutcome, Mapping[int, Any]], None]


def run_checked(algorithm: str, check: Check, *, scenario: str = "random_1", seed: int = 0,
                limit_time: float = 60.0) -> list[dict[str, Any]]:
    """Simulate and call ``check(epoch, outcome, logic)`` after every epoch; returns the epoch log."""
    setup = world_of(scenario, seed)
    rt = MemoryRuntime(host_spec(algorithm, seed, setup=setup), ids_of(setup))
    rt.observe(lambda epoch, _views, out: check(epoch, out, rt.host.logic))
    try:
        _, rec = simulate(setup, RunConfig(limit_time=limit_time), rt)
    finally:
        rt.close()
    return rec.epochs


def deciding(out: EpochOutcome, logic: Mapping[int, Any]) -> dict[int, Commit]:
    """The commits of the agents that took a decision this epoch (busy agents excluded)."""
    return {a: c for a, c in out.commits.items() if not logic[a]._view.me.busy}
