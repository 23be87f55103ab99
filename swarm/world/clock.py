"""When decisions happen: the one rule of a run's time, for every loop that drives a world
epoch by epoch (the simulation, the learning environment, the exact search's replay, the
hindsight planner's rollouts and replays).

The world advances to each epoch's start, where that epoch's decisions are applied, and
after the last epoch to LimitTime, so that what was started in the last epoch finishes
(or not) by the world's own rules.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from swarm.world.engine import World


class EpochClock:
    """Drives ``world`` through the epoch start times ``times`` (``swarm.limits.
    epoch_times``). Iterating yields ``(epoch, t)`` with the world at ``t``; once the
    epochs are exhausted the world is at its LimitTime. ``start`` skips the epochs before
    it (a rollout resumed from a world already at that epoch's start)."""

    def __init__(self, world: World, times: Sequence[float], *, start: int = 0) -> None:
        self.world = world
        self.times = times
        self.epoch = start - 1  # the epoch the world is at (len(times) once done)

    def next(self) -> bool:
        """Advance to the next epoch's start; False (the world then at LimitTime) when no
        epoch is left."""
        self.epoch += 1
        if self.epoch >= len(self.times):
            self.epoch = len(self.times)
            self.world.advance(self.world.limit_time)
            return False
        self.world.advance(self.times[self.epoch])
        return True

    def __iter__(self) -> Iterator[tuple[int, float]]:
        while self.next():
            yield self.epoch, self.times[self.epoch]
