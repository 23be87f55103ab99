"""The agent record's copies agree field by field (docs/model.md, "The agent record"): the
ones kept on purpose carry the same names, and the derived ones are built by name."""

from __future__ import annotations

import dataclasses
import re

import pytest

from scenarios.convert import world_setup
from scenarios.generate import generate
from scenarios.model import Uav, Vehicle, Worker
from swarm.agent.messages import Beacon
from swarm.agent.views import EpochView, SelfState
from swarm.algorithms.common import beacon_of
from swarm.runtime.backplane import BackplaneError, view_from_wire, view_to_wire
from swarm.world import AgentSpec, World
from tests.helpers import world_of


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


def test_a_garbled_own_state_on_the_wire_is_refused_naming_what_is_wrong() -> None:
    setup = world_of("random_10", 3)
    world = World(setup, limit_time=60.0)
    world.advance(20.0)
    wire = view_to_wire(world.views(4, world.online_indices(), sense_all=False)[0])
    for me, says in ((wire[2][:-1], "expected 12 fields of the agent's own state, got 11"),
                     ([*wire[2][:11], 1], "expected a boolean, got int"),
                     ([wire[2][0], 9, *wire[2][2:]], "9 is not a valid Kind"),
                     ([-1, *wire[2][1:]], "expected an integer in [0, 2147483647], got int -1")):
        with pytest.raises(BackplaneError, match=re.escape(says)):
            view_from_wire([*wire[:2], me, *wire[3:]])
