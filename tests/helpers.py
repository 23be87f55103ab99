"""The builders the tests share (their fixtures are in ``tests/conftest.py``): where the
repository is and the command line as a process; the worlds of named scenarios, made
once; host specs of registered algorithms; agent hosts with their first epoch begun; the
networked runtime in virtual time; small hand-built worlds and views; free ports; the
processes a test started, stopped."""

from __future__ import annotations

import contextlib
import functools
import io
import socket
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm.agent.views import EpochView, Kind, SelfState
from swarm.testing import fakes
from swarm.world import AgentSpec, PointSpec, WorldSetup

if TYPE_CHECKING:
    from swarm.agent.algorithm import Algorithm
    from swarm.radio import RadioConfig
    from swarm.runtime.host import AgentHost
    from swarm.runtime.spec import HostSpec
    from swarm.runtime.worldnode import NetRuntime
    from transport.memory import MemoryTransport

#: the repository's root, for tests that read its files or run its commands
REPO_ROOT = Path(__file__).resolve().parent.parent
#: the command line as a process of its own: for what only a process shows (its signals,
#: its exit, its imports, another working folder); the rest runs :func:`swarm_here`
SWARM = [sys.executable, "-m", "tools.commands.cli"]


def free_port() -> int:
    """A TCP port on the loopback that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@functools.cache
def world_of(scenario: str = "random_1", seed: int = 0) -> WorldSetup:
    """The world of a scenario by name (a generator or builder) at instance ``seed``, made
    once per process (a :class:`WorldSetup` is frozen: tests share it)."""
    from scenarios.convert import world_setup
    from scenarios.resolve import resolve_scenario

    return world_setup(resolve_scenario(scenario, seed))


def ids_of(setup: WorldSetup) -> list[int]:
    """Every agent's id, in the setup's order."""
    return [a.id for a in setup.agents]


def positions_of(setup: WorldSetup) -> dict[int, tuple[float, float]]:
    """Every agent's starting position (what shards the agents over hosts by region)."""
    return {a.id: (a.x, a.y) for a in setup.agents}


def host_spec(algorithm: str | type[Algorithm] = "hoas-paln", seed: int = 0, *,
              params: dict[str, Any] | None = None, setup: WorldSetup | None = None,
              limit_time: float | None = None, **settings: Any) -> HostSpec:
    """The host spec of an algorithm (a registered name or a class) with ``params`` over
    its defaults; ``limit_time``: resolved as a run resolves them (a global method is told
    the LimitTime); ``setup``: the cell size its agents' radii give (else ``cell_km``, a
    setting, or the spec's default)."""
    from swarm.runtime.run import resolve_params
    from swarm.runtime.spec import HostSpec, cell_km_of

    if setup is not None:
        settings.setdefault("cell_km", cell_km_of(setup.agents))
    if limit_time is not None and isinstance(algorithm, str):
        return HostSpec.of(algorithm, resolve_params(algorithm, params or {}, limit_time), seed,
                           **settings)
    return HostSpec.of(algorithm, params, seed, **settings)


def begun_host(spec: HostSpec, local: Sequence[int], positions: Sequence[tuple[float, float]],
               radio: RadioConfig | None = None, *, radio_seed: int = 3, radius: float = 8.0,
               **host: Any) -> AgentHost:
    """An agent host of ``spec`` holding the agents ``local``, with its first epoch begun:
    agent k (a worker of ``radius`` km) at ``positions[k]``, every one on the air, none of
    them seeing a point. ``host``: the host's other arguments (its clock, its CPU meter)."""
    from swarm.radio import RadioConfig, make_radio
    from swarm.runtime.base import OnAir
    from swarm.runtime.host import AgentHost

    h = AgentHost(spec, list(local), make_radio(radio or RadioConfig(), radio_seed), **host)
    ids = np.arange(len(positions), dtype=np.int64)
    views = [fakes.view(fakes.me(int(a), Kind.WORKER, x, y, radius=radius), [], [])
             for a, (x, y) in zip(ids, positions, strict=True)]
    h.begin_epoch(0, OnAir(ids, np.array(positions, dtype=float), np.full(len(ids), radius)),
                  views)
    return h


def virtual_bus(drop: Callable[[str, bytes], bool] | None = None) -> MemoryTransport:
    """The in-memory transport delivering through a virtual-time loop (its ``loop``): a
    networked run on it is deterministic, with no network and no wall clock."""
    from swarm.testing import VirtualClockLoop
    from transport.memory import MemoryTransport

    return MemoryTransport(loop=VirtualClockLoop(), drop=drop)


def net_in_virtual_time(spec: HostSpec, setup: WorldSetup, bus: MemoryTransport, *,
                        hosts: int = 3, **world: Any) -> NetRuntime:
    """The networked runtime of every agent of ``setup``, its ``hosts`` hosts in this
    process over ``bus`` (:func:`virtual_bus`), on the bus's loop. ``world``: the world
    node's other arguments (``run_id``, ``security``, ``positions``, ...)."""
    from swarm.runtime.worldnode import NetRuntime

    assert bus.loop is not None
    return NetRuntime(spec, ids_of(setup), local_hosts=hosts, transport=bus,
                      loop=bus.loop, **world)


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


def stop_processes(procs: Iterable[subprocess.Popen[Any] | None], timeout_s: float = 30.0
                   ) -> None:
    """SIGTERM to each of ``procs`` still running (``None``: one never started), then wait
    for every one; one that has not ended within ``timeout_s`` is killed. All are reaped
    (their pipes, if any, are left for the caller to read)."""
    started = [p for p in procs if p is not None]
    for p in started:
        if p.poll() is None:
            p.terminate()
    for p in started:
        try:
            p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=timeout_s)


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
