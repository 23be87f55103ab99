"""Scenario document -> the world's setup (the world does not import scenarios)."""

from __future__ import annotations

import dataclasses
from typing import Any

from scenarios.model import Scenario
from swarm.agent.views import Kind
from swarm.world import AgentSpec, PointSpec, WorldSetup

_KIND = {"uav": Kind.UAV, "worker": Kind.WORKER, "vehicle": Kind.VEHICLE}
#: the world's agent record, field by field as the scenario names it (kind aside)
_AGENT_FIELDS = tuple(f.name for f in dataclasses.fields(AgentSpec) if f.name != "kind")


def world_setup(s: Scenario) -> WorldSetup:
    agents = []
    for a in s.agents:
        # each field by its name; a kind's own fields (a UAV's power, a vehicle's
        # charge rate) are 0 for the other kinds
        named: dict[str, Any] = {f: getattr(a, f, 0.0) for f in _AGENT_FIELDS}
        agents.append(AgentSpec(kind=_KIND[a.kind], **named))
    return WorldSetup(
        width=s.width, height=s.height, agents=tuple(agents),
        tasks=tuple(PointSpec(t.id, t.x, t.y, t.cost, t.weight) for t in s.tasks),
        charges=tuple(PointSpec(c.id, c.x, c.y) for c in s.charges))
