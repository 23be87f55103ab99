"""What an agent sees of itself and its surroundings at an epoch start (the agent side).

These types are all that crosses from the world to an agent besides its inbox:
its own state and the points within its radius. They live apart from the world
module so that algorithms never import the world.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Kind(IntEnum):
    UAV = 0
    WORKER = 1
    VEHICLE = 2


@dataclass(frozen=True)
class SelfState:
    """What an agent knows of itself."""

    id: int
    kind: Kind
    x: float
    y: float
    speed: float
    radius: float
    uptime: float
    downtime: float
    full_power: float
    power: float
    charge_rate: float
    busy: bool


@dataclass(frozen=True)
class SensedPoint:
    """A task or charge point within the agent's radius (cost and weight 0/1 for charges)."""

    id: int
    x: float
    y: float
    cost: float
    weight: float


@dataclass(frozen=True)
class EpochView:
    """Everything an agent may know at an epoch start, besides its inbox (docs/spec.md §3)."""

    epoch: int
    t_min: float
    me: SelfState
    tasks: tuple[SensedPoint, ...]  # open task points within radius
    charges: tuple[SensedPoint, ...]  # charge points within radius
    #: charge points the agent knows of, sensed now or remembered (filled by the agent itself)
    known_charges: tuple[SensedPoint, ...] = ()

    def __post_init__(self) -> None:
        if not self.known_charges:
            object.__setattr__(self, "known_charges", self.charges)
