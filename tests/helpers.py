"""Small hand-built worlds and views for focused tests, and where the repository is."""

from __future__ import annotations

import contextlib
import io
import subprocess
from collections.abc import Sequence
from pathlib import Path

from swarm.agent.views import EpochView, Kind, SelfState
from swarm.testing import fakes
from swarm.world import AgentSpec, PointSpec, WorldSetup

#: the repository's root, for tests that read its files or run its commands
REPO_ROOT = Path(__file__).resolve().parent.parent


def swarm_here(*args: str) -> subprocess.CompletedProcess[str]:
    """``swarm ARGS`` run in this process (``tools.commands.cli.main``): its exit code and output as
    ``subprocess.run`` gives them, without the second of imports a new interpreter costs.
    What only a process of its own shows (signals, the interpreter's exit, what the imports
    do, another working folder) runs the real command instead."""
    from tools.commands.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exit_:  # argparse: usage errors (2), --help and --version (0)
            code = exit_.code if isinstance(exit_.code, int) else int(exit_.code is not None)
    return subprocess.CompletedProcess(["swarm", *args], code, out.getvalue(), err.getvalue())


def uav(i: int, x: float, y: float, *, power: float = 40.0, full: float = 40.0, speed: float = 1.0,
        up: float = 0.0, down: float = 1000.0, radius: float = 8.0) -> AgentSpec:
    return AgentSpec(i, Kind.UAV, x, y, speed, radius, up, down, full_power=full, power=power)


def worker(i: int, x: float, y: float, *, speed: float = 0.5, up: float = 0.0, down: float = 1000.0,
           radius: float = 8.0) -> AgentSpec:
    return AgentSpec(i, Kind.WORKER, x, y, speed, radius, up, down)


def vehicle(i: int, x: float, y: float, *, speed: float = 0.5, rate: float = 10.0, up: float = 0.0,
            down: float = 1000.0, radius: float = 8.0) -> AgentSpec:
    return AgentSpec(i, Kind.VEHICLE, x, y, speed, radius, up, down, charge_rate=rate)


def setup(agents: list[AgentSpec], tasks: list[tuple[float, float]] | None = None,
          charges: list[tuple[float, float]] | None = None, cost: float = 3.0) -> WorldSetup:
    return WorldSetup(
        width=100.0, height=100.0, agents=tuple(agents),
        tasks=tuple(PointSpec(k, x, y, cost) for k, (x, y) in enumerate(tasks or [])),
        charges=tuple(PointSpec(k, x, y) for k, (x, y) in enumerate(charges or [])))


def me(kind: Kind, x: float = 0.0, y: float = 0.0, *, id: int = 0, power: float = 40.0,
       full: float = 40.0, speed: float = 1.0, up: float = 0.0, down: float = 60.0,
       rate: float = 0.0, busy: bool = False, radius: float = 8.0) -> SelfState:
    """:func:`swarm.testing.fakes.me` with the kind first and one speed for every kind."""
    return fakes.me(id, kind, x, y, power=power, full=full, speed=speed, radius=radius, up=up,
                    down=down, rate=rate, busy=busy)


def view(m: SelfState, tasks: Sequence[tuple[float, float]] = (),
         charges: Sequence[tuple[float, float]] = (), *, t: float = 0.0, cost: float = 3.0,
         epoch: int = 0) -> EpochView:
    """:func:`swarm.testing.fakes.view` of points given as (x, y), numbered in order, all of
    them sensed whatever the radius."""
    return fakes.view(m, [fakes.task(k, x, y, cost) for k, (x, y) in enumerate(tasks)],
                      [fakes.charge(k, x, y) for k, (x, y) in enumerate(charges)], t=t,
                      epoch=epoch, sense_all=True)
