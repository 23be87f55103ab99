"""What an agent commits to for one epoch: a task point, a charge point, or stay."""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple


class ActionKind(IntEnum):
    STAY = 0
    TASK = 1
    CHARGE = 2


class Action(NamedTuple):
    """A committed action. ``point`` is a task or charge point id (-1 for stay)."""

    kind: ActionKind
    point: int

    @staticmethod
    def stay() -> Action:
        return Action(ActionKind.STAY, -1)

    @staticmethod
    def task(point: int) -> Action:
        return Action(ActionKind.TASK, point)

    @staticmethod
    def charge(point: int) -> Action:
        return Action(ActionKind.CHARGE, point)

    def label(self) -> str:
        return "stay" if self.kind == ActionKind.STAY else f"{self.kind.name.lower()}:{self.point}"
