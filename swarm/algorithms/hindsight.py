"""``hindsight``: the replay of a whole-run schedule planned with everything known.

A reference row with global knowledge, like ``oracle``, but *offline*: before the run,
:mod:`swarm.analysis.hindsight` plans the commits of every agent at every epoch start from the
whole scenario (every online window, also of agents not online yet, every task and
charge point; docs/bounds.md, "The hindsight optimum"). The plan reaches the agents as
their parameter ``plan``; at each epoch start an agent commits its entry (or *stay*) and
sends nothing. So the row's completion is achieved by the real world engine, a lower
bound on the best any schedule can do; ``swarm bound`` prints it beside the upper bound.

``plan`` empty (the default) means "plan it": the runner fills it in
(:func:`swarm.analysis.hindsight.planned_params`) before the run starts, from the run's scenario, LimitTime,
Interval and seed; the other parameters say how the planner searches.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, ClassVar

from pydantic import Field

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Algorithm, Knowledge, Params, Received, Step
from swarm.agent.registry import register
from swarm.agent.views import EpochView

#: the planner's version (kept in the run's parameters: another version is another run)
PLANNER_VERSION = 2


class HindsightParams(Params):
    plan: tuple[tuple[int, int, int, int], ...] = Field(
        (), description="(epoch, agent id, action kind, point id) of every commit that is not "
                        "stay; empty: planned before the run from the whole scenario")
    moves: Annotated[int, Field(ge=0, le=10_000)] = Field(
        8, description="large-neighbourhood search moves after the first schedules")
    time_limit_s: Annotated[float, Field(gt=0)] = Field(
        900.0, description="wall-clock stop of the planner (a plan it cuts short says so)")
    planner_version: int = PLANNER_VERSION


@register
class Hindsight(Algorithm):
    """Every agent commits its entry of the offline plan; no messages."""

    name: ClassVar[str] = "hindsight"
    params_type: ClassVar[type[Params]] = HindsightParams
    messages: ClassVar[tuple[type, ...]] = ()
    knowledge: ClassVar[Knowledge] = Knowledge.GLOBAL
    #: the runner plans the run before it starts (:func:`swarm.analysis.hindsight.planned_params`)
    plans_offline: ClassVar[bool] = True

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        super().__init__(agent_id, params, seed)
        assert isinstance(params, HindsightParams)
        self.rounds = 0
        self.mine = {e: Action(ActionKind(k), p) for e, a, k, p in params.plan
                     if a == agent_id}

    def on_epoch_start(self, view: EpochView) -> Step:
        return Step(commit=self.mine.get(view.epoch, Action.stay()), expect=frozenset())

    def on_phase(self, inbox: Sequence[Received]) -> Step:
        return Step(expect=frozenset())
