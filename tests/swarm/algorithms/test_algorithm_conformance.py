"""Every registered algorithm passes the public conformance kit (:mod:`swarm.testing`), and
the kit catches what it is for: an agent that hears beyond its radius fails it."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import pytest

from swarm import testing as kit
from swarm.agent.actions import Action
from swarm.agent.algorithm import Knowledge, Params, Received, Step
from swarm.agent.registry import make_params
from swarm.agent.views import EpochView
from swarm.algorithms import get_algorithm, registered
from swarm.algorithms.greedy import Greedy
from swarm.world import WorldSetup
from tests.helpers import world_of
from tests.llm_server import Scripted

ALGORITHMS = sorted(registered())
#: algorithms that need a service, and the fixture giving their parameters (``llm``: the
#: scripted chat-completions server, tests/llm_server.py)
SERVICES = {"llm": "llm_params"}


@pytest.fixture(scope="module")
def llm_params(scripted_llm: Scripted) -> dict[str, Any]:
    return {"endpoint": scripted_llm.url, "model": "scripted"}


def _params(name: str, request: pytest.FixtureRequest) -> Params | None:
    """The defaults, but a row that needs a service (llm) gets its fixture's parameters, and
    a row that plans offline (hindsight) its plan of the small world at the kit's settings
    (LimitTime 40, Interval 5), as the runner gives it before a run."""
    algo = get_algorithm(name)
    if name in SERVICES:
        return make_params(algo, request.getfixturevalue(SERVICES[name]))
    if not getattr(algo, "plans_offline", False):
        return None
    from swarm.analysis.hindsight import planned_params  # (SciPy's solver: not at collection)

    return planned_params(algo, make_params(algo, {"moves": 1}), request.getfixturevalue("small_world"),
                          limit_time=40.0, interval=5.0, seed=0)


#: the kit's checks every algorithm passes on the small world
CHECKS = {
    "terminates": kit.check_terminates,  # every epoch, without errors
    "action-set": kit.check_action_set,  # commits stay in the agent's action set
    "deterministic": kit.check_deterministic,  # under a seed
    "sends-every-phase": kit.check_sends_every_phase,  # every awaited neighbour sends
    "standing": kit.check_standing,  # standing declarations are true
}


@pytest.mark.parametrize("check", CHECKS)
@pytest.mark.parametrize("name", ALGORITHMS)
def test_the_kit_passes(name: str, check: str, small_world: WorldSetup,
                        request: pytest.FixtureRequest) -> None:
    CHECKS[check](get_algorithm(name), small_world, params=_params(name, request))


class _Impatient(Greedy):
    """Greedy, but every agent declares after its first claim that the claim stands: it
    would have moved on, so the declaration is false."""

    name = "impatient-test"

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        step = super().on_phase(inbox)
        return step._replace(standing=1) if self._phase == 2 else step


def test_the_kit_catches_a_false_standing_declaration() -> None:
    with pytest.raises(kit.ConformanceError, match="declares standing truly"):
        kit.check_standing(_Impatient, world_of("random_10", 2))


@pytest.mark.parametrize("name", [n for n in ALGORITHMS
                                  if get_algorithm(n).knowledge == Knowledge.LOCAL])
def test_decisions_use_local_information_only(name: str, request: pytest.FixtureRequest) -> None:
    kit.check_local_only(get_algorithm(name), params=_params(name, request))


@pytest.mark.parametrize("name", ALGORITHMS)
def test_algorithm_modules_import_no_runtime_transport_or_world_internals(name: str) -> None:
    kit.check_imports(get_algorithm(name))


@pytest.mark.slow  # every check again, end to end (each has its own test above)
def test_the_whole_kit_passes_on_its_own_small_world() -> None:
    kit.check_algorithm("hoas-paln")


class _Eavesdropper(Greedy):
    """Greedy, but every agent peeks at a table shared by all agents' objects (global
    knowledge by the back door) and stays once it sees more agents than its cluster has."""

    name = "eavesdropper-test"
    everyone: ClassVar[set[int]] = set()

    def on_epoch_start(self, view: EpochView) -> Step:
        _Eavesdropper.everyone.add(self.agent_id)
        return super().on_epoch_start(view)

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        step = super().on_phase(inbox)
        if len(_Eavesdropper.everyone) > 9:
            return step._replace(commit=Action.stay())
        return step


def test_the_kit_catches_an_agent_that_knows_beyond_its_radius() -> None:
    _Eavesdropper.everyone.clear()
    with pytest.raises(kit.ConformanceError, match="local information only"):
        kit.check_local_only(_Eavesdropper)


@pytest.mark.parametrize("bad", ["../../evil", "two words", "a/b", "", ".hidden", "-x",
                                 "tab\there", "e\x1b[2J", "x" * 65, 3])
def test_register_refuses_a_name_that_cannot_name_a_folder(bad: object) -> None:
    # the name is a grid's folder (runs/SCENARIO/SETTING/ALGO) and a CSV column: a plugin
    # named "../../evil" wrote its runs two folders above the grid's
    from swarm.agent.registry import AlgorithmError, register, registered_so_far

    before = registered_so_far()
    cls = type("Bad", (Greedy,), {"name": bad})
    with pytest.raises(AlgorithmError, match=r"algorithm name .* \(Bad\): 1 to 64 letters"):
        register(cls)
    assert registered_so_far() == before


def test_register_takes_a_plain_name() -> None:
    from swarm.agent import registry

    for good in ("name-test", "my_algo.v2", "A1", "x" * 64):  # (registered, then taken back)
        assert good not in registry._REGISTRY
        try:
            assert registry.register(type("Good", (Greedy,), {"name": good})).name == good
        finally:
            registry._REGISTRY.pop(good, None)
