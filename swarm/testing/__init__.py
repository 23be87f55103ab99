"""Public testing tools for algorithm authors: the conformance kit, the lockstep fake,
hand-built views, and a virtual-time event loop.

* :func:`check_algorithm` runs every conformance check on an algorithm and raises one
  :class:`ConformanceError` that names each failure (see :mod:`swarm.testing.conformance`).
* :func:`lockstep` / :func:`drive` run one epoch of hand-built views through the host loop;
  :class:`Echo` is a fake agent for runtime tests (says its phase, commits at phase 3).
* :class:`VirtualClockLoop` runs asyncio code (a networked runtime over the in-memory
  transport) in virtual time: deterministic, no sleeping, no wall-clock assertions.
"""

from swarm.testing.clock import VirtualClockLoop
from swarm.testing.conformance import (
    ConformanceError,
    check_action_set,
    check_algorithm,
    check_deterministic,
    check_imports,
    check_local_only,
    check_sends_every_phase,
    check_standing,
    check_terminates,
    record,
    small_world,
)
from swarm.testing.fakes import Echo, Lockstep, Ping, charge, drive, lockstep, me, task, view

__all__ = ["ConformanceError", "Echo", "Lockstep", "Ping", "VirtualClockLoop", "charge", "check_action_set",
           "check_algorithm", "check_deterministic", "check_imports", "check_local_only",
           "check_sends_every_phase", "check_standing", "check_terminates", "drive", "lockstep",
           "me", "record", "small_world", "task", "view"]
