"""The agent record's copies agree field by field (docs/model.md, "The agent record"): the
ones kept on purpose carry the same names, and the derived ones are built by name."""

from __future__ import annotations

import dataclasses

from scenarios.convert import world_setup
from scenarios.generate import generate
from scenarios.model import Uav, Vehicle, Worker
from swarm.agent.messages import Beacon
from swarm.agent.views import EpochView, SelfState
from swarm.algorithms.common import beacon_of
from swarm.runtime.backplane import view_from_wire, view_to_wire
from swarm.world import AgentSpec, World


def _names(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def test_the_copies_kept_on_purpose_share_their_names() -> None:
    # the world's record, and the agent's knowledge of itself now (it may be busy)
    assert _names(SelfState) == _names(AgentSpec) | {"busy"}
    # the beacon is what an agent tells its neighbours of that knowledge
    assert set(Beacon._fields) <= _names(SelfState)
    # the scenario's three kinds hold the world's fields between them
    scenario = set(Uav.model_fields) | set(Worker.model_fields) | set(Vehicle.model_fields)
    assert scenario == _names(AgentSpec)


def test_the_derived_copies_carry_every_value() -> None:
    sc = generate("random_10", 3)
    setup = world_setup(sc)
    for a, spec in zip(sc.agents, setup.agents, strict=True):
        for name in _names(AgentSpec) - {"kind"}:
            assert getattr(spec, name) == getattr(a, name, 0.0), (a.id, name)
    world = World(setup, limit_time=60.0)
    world.advance(20.0)
    views = world.views(4, world.online_indices(), sense_all=False)
    assert views
    for v in views:
        b = beacon_of(v.me)
        assert all(getattr(b, f) == (int(v.me.kind) if f == "kind" else getattr(v.me, f))
                   for f in Beacon._fields)
        back: EpochView = view_from_wire(view_to_wire(v))
        assert back == v
