"""The world: the only ground truth (movement, energy, tasks, charging, online windows),
and the epoch clock every loop that drives it epoch by epoch follows."""

from swarm.world.clock import EpochClock
from swarm.world.engine import (
    BUSY,
    EPS,
    AgentSpec,
    PointSpec,
    Status,
    World,
    WorldCounters,
    WorldSetup,
)

__all__ = ["BUSY", "EPS", "AgentSpec", "EpochClock", "PointSpec", "Status", "World",
           "WorldCounters", "WorldSetup"]
