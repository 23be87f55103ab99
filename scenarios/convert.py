"""Scenario document -> the world's setup (the world does not import scenarios)."""

from __future__ import annotations

from scenarios.model import Scenario, Uav, Vehicle
from swarm.agent.views import Kind
from swarm.world import AgentSpec, PointSpec, WorldSetup

_KIND = {"uav": Kind.UAV, "worker": Kind.WORKER, "vehicle": Kind.VEHICLE}


def world_setup(s: Scenario) -> WorldSetup:
    agents = []
    for a in s.agents:
        agents.append(AgentSpec(
            id=a.id, kind=_KIND[a.kind], x=a.x, y=a.y, speed=a.speed, radius=a.radius,
            uptime=a.uptime, downtime=a.downtime,
            full_power=a.full_power if isinstance(a, Uav) else 0.0,
            power=a.power if isinstance(a, Uav) else 0.0,
            charge_rate=a.charge_rate if isinstance(a, Vehicle) else 0.0))
    return WorldSetup(
        width=s.width, height=s.height, agents=tuple(agents),
        tasks=tuple(PointSpec(t.id, t.x, t.y, t.cost, t.weight) for t in s.tasks),
        charges=tuple(PointSpec(c.id, c.x, c.y) for c in s.charges))
