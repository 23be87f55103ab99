"""One run: the world advances interval by interval; at each epoch start the runtime
lets the online agents negotiate, and the world applies their commits.

Simulated minutes live in the world; wall seconds are measured only around the
decisions (every metric name says which: ``t_min`` or ``wall_s``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm.agent.actions import Action
from swarm.figures import merge, summary
from swarm.infra import interrupts
from swarm.infra.collector import few_collections
from swarm.limits import MAX_MINUTES, epoch_count, epoch_times
from swarm.measures import names
from swarm.metrics import coupling_strength
from swarm.runtime.airstats import ChannelTally
from swarm.runtime.base import EpochObserver, EpochOutcome, HostCounters, OnAir, Runtime
from swarm.world import EpochClock, World, WorldSetup

if TYPE_CHECKING:
    from swarm.runtime.host import PhaseObserver
    from swarm.runtime.spec import HostSpec


#: when a commit takes effect in the world: at the epoch start (the paper's model), or
#: at the epoch start plus its agent's decision time (the messaging part of its clock)
DECISION_TIMES = ("instant", "world")


@dataclass(frozen=True)
class RunConfig:
    interval: float = 5.0
    limit_time: float = 180.0
    decision_time: str = "instant"

    def __post_init__(self) -> None:
        if self.decision_time not in DECISION_TIMES:
            raise ValueError(f"--decision-time must be one of {', '.join(DECISION_TIMES)}, "
                             f"got {self.decision_time!r:.40}")
        if not (self.interval > 0 and math.isfinite(self.interval)):
            raise ValueError(f"interval must be a positive number of minutes, got {self.interval}")
        if not (self.limit_time > 0 and math.isfinite(self.limit_time)):
            raise ValueError(f"limit_time must be a positive number of minutes, got "
                             f"{self.limit_time}")
        if self.limit_time > MAX_MINUTES:
            raise ValueError(f"limit_time {self.limit_time:g} min exceeds the limit of "
                             f"{MAX_MINUTES:g} min")
        epoch_count(self.interval, self.limit_time)  # refuses runs of too many epochs

    @property
    def epochs(self) -> int:
        """How many decision epochs the run has (without building their times)."""
        return epoch_count(self.interval, self.limit_time)

    def epoch_times(self) -> list[float]:
        return epoch_times(self.interval, self.limit_time)


@dataclass
class RunRecord:
    epochs: list[dict[str, Any]] = field(default_factory=list)
    commits: list[tuple[int, int, Action]] = field(default_factory=list)
    #: minutes after its epoch's start at which each commit (aligned with ``commits``) took
    #: effect in the world: 0 under ``decision_time`` instant
    commit_delay_min: list[float] = field(default_factory=list)
    agent_wall_s: list[float] = field(default_factory=list)
    agent_critical_s: list[float] = field(default_factory=list)
    #: (t_min, id, kind, x, y, energy, online, status, target) of every agent per epoch
    trajectory: list[tuple[float, int, int, float, float, float, bool, int, str]] = field(
        default_factory=list)
    coupling: list[float] = field(default_factory=list)
    #: every host count summed over the hosts and the epochs (swarm.measures names them)
    totals: HostCounters = field(default_factory=HostCounters)
    figures: dict[str, Any] = field(default_factory=dict)  # the agents' own, every epoch merged
    #: what the radio did beyond the counts, every epoch merged (swarm.runtime.airstats)
    channel: ChannelTally = field(default_factory=ChannelTally)
    #: per epoch decided, its links and collisions (``{"epoch", "links", "collisions"}``:
    #: ChannelTally.epoch_links), what a run folder's channel.json keeps for the viewer
    channel_epochs: list[dict[str, Any]] = field(default_factory=list)

    @property
    def phase_timeouts(self) -> int:
        return self.totals.phase_timeouts

    @property
    def agent_errors(self) -> int:
        return self.totals.agent_errors


ProgressFn = Callable[[int, int, dict[str, Any]], None]

#: the host counts every epoch's row carries (swarm.measures)
_EPOCH_COUNTS = names("host", epoch=True)


@dataclass
class RunState:
    """What :func:`simulate` has done so far, readable when it is interrupted: the world
    and the record of every epoch decided (``rec.epochs``); ``finished`` once the world
    has run to the end of the mission."""

    world: World | None = None
    rec: RunRecord | None = None
    finished: bool = False


def simulate(setup: WorldSetup, config: RunConfig, runtime: Runtime, *,
             progress: ProgressFn | None = None, state: RunState | None = None,
             replay: RunRecord | None = None) -> tuple[World, RunRecord]:
    """Run every epoch of ``config`` on a fresh world; return the final world and the record.

    ``state`` (optional) is kept up to date, so that a caller interrupted mid-run can
    still report the epochs done. ``replay`` is the record of an interrupted run of the
    same setting: its epochs are not negotiated again, the world applies their recorded
    commits (deterministic, so the world is where it was), and the runtime takes over
    from the first epoch it lacks.

    The cyclic garbage collector is set for a long run meanwhile
    (:func:`swarm.infra.collector.few_collections`), and put back after."""
    with few_collections():
        return _simulate(setup, config, runtime, progress=progress, state=state,
                         replay=replay)


def _simulate(setup: WorldSetup, config: RunConfig, runtime: Runtime, *,
              progress: ProgressFn | None, state: RunState | None,
              replay: RunRecord | None) -> tuple[World, RunRecord]:
    world = World(setup, limit_time=config.limit_time)
    rec = RunRecord()
    if state is not None:
        state.world, state.rec, state.finished = world, rec, False
    times = config.epoch_times()
    done = 0
    if replay is not None:
        done = len(replay.epochs)
        if done > len(times):
            raise ValueError(f"the run to resume has {done} epochs, this setting only "
                             f"{len(times)}")
        by_epoch: dict[int, dict[int, Action]] = {}
        delay_of: dict[int, dict[int, float]] = {}
        done_delays = replay.commit_delay_min or [0.0] * len(replay.commits)
        for (e, a, act), d in zip(replay.commits, done_delays, strict=True):
            by_epoch.setdefault(e, {})[a] = act
            delay_of.setdefault(e, {})[a] = d
        for f in ("agent_wall_s", "agent_critical_s"):
            getattr(rec, f).extend(getattr(replay, f))
        rec.totals += replay.totals
        rec.channel.merge(replay.channel)
        rec.channel_epochs.extend(replay.channel_epochs)
    for epoch, t in EpochClock(world, times):
        interrupts.raise_pending()  # a Ctrl-C some C code swallowed ends the run here
        _log_positions(world, rec, t)
        if epoch < done:
            assert replay is not None
            online = world.online_indices()
            idx = np.asarray(online, dtype=np.int64)
            if len(idx) >= 2:
                rec.coupling.append(coupling_strength(world.positions()[idx],
                                                      world.radius[idx]))
            commits = by_epoch.get(epoch, {})
            world.apply(commits, delay_of.get(epoch))
            rec.epochs.append(replay.epochs[epoch])
            rec.commits.extend((epoch, a, act) for a, act in commits.items())
            rec.commit_delay_min.extend(delay_of.get(epoch, {}).get(a, 0.0) for a in commits)
            continue
        online = world.online_indices()
        views = world.views(epoch, online, sense_all=runtime.global_knowledge)
        idx = np.asarray(online, dtype=np.int64)
        on_air = OnAir(world.ids[idx], world.positions()[idx], world.radius[idx])
        if len(idx) >= 2:
            rec.coupling.append(coupling_strength(on_air.xy, on_air.radius))
        cpu0 = time.process_time()
        outcome = runtime.run_epoch(epoch, views, on_air) if views else _empty()
        cpu = time.process_time() - cpu0
        if views:
            runtime.notify(epoch, views, outcome)
        delays = (decision_delays_min(outcome, t, times[epoch + 1] if epoch + 1 < len(times)
                                      else config.limit_time)
                  if config.decision_time == "world" else {})
        world.apply({a: c.action for a, c in outcome.commits.items()}, delays)
        entry = _epoch_entry(epoch, t, outcome, world)
        # agent-minutes the epoch's decisions took to reach the world (0 when instant)
        entry["negotiation_min"] = float(sum(delays.values()))
        # this process's CPU time for the epoch's negotiation (all of it in memory; the
        # world's side only over Zenoh): the emulator's cost, whatever the machine's load
        entry["emulator_cpu_s"] = cpu
        rec.epochs.append(entry)
        runtime.epoch_finished(entry, world)
        rec.commits.extend((epoch, a, c.action) for a, c in outcome.commits.items())
        rec.commit_delay_min.extend(delays.get(a, 0.0) for a in outcome.commits)
        rec.agent_wall_s.extend(c.wall_s for c in outcome.commits.values())
        rec.agent_critical_s.extend(c.critical_s for c in outcome.commits.values())
        rec.totals += outcome.counters
        merge(rec.figures, outcome.figures)
        if outcome.channel is not None:
            rec.channel_epochs.append({"epoch": epoch, **outcome.channel.epoch_links()})
            rec.channel.merge(outcome.channel).fold()
        if progress is not None:
            progress(epoch, len(times), entry)
    _log_positions(world, rec, config.limit_time)
    if state is not None:
        state.finished = True
    return world, rec


def decision_delays_min(outcome: EpochOutcome, t: float, next_t: float) -> dict[int, float]:
    """When each commit of an epoch starting at minute ``t`` takes effect in the world,
    minutes after ``t``: its agent's decision time (the messaging part of its causal
    clock, seconds), but no later than the next epoch's start ``next_t`` (where the agent
    decides again)."""
    cap = max(next_t - t, 0.0)
    return {a: min(c.message_s / 60.0, cap) for a, c in outcome.commits.items()}


def _empty() -> EpochOutcome:
    return EpochOutcome({}, HostCounters(), 0, 0.0)


def _epoch_entry(epoch: int, t: float, o: EpochOutcome, world: World) -> dict[str, Any]:
    rounds = max((c.rounds for c in o.commits.values()), default=0)
    c = o.counters
    return {
        "epoch": epoch, "t_min": t, "wall_s": o.wall_s, "critical_s": o.critical_s,
        "cpu_s": o.cpu_s, "rounds": rounds, "phases": o.phases,
        "agents": len(o.commits), **{k: getattr(c, k) for k in _EPOCH_COUNTS},
        "tasks_done": world.counters.tasks_done, **o.extra, **summary(o.figures),
    }


def _log_positions(world: World, rec: RunRecord, t: float) -> None:
    for i, (aid, kind, x, y, e, online, status) in enumerate(world.snapshot()):
        rec.trajectory.append((t, aid, kind, x, y, e, online, status, world.target(i)))


def simulate_in_memory(setup: WorldSetup, spec: HostSpec, config: RunConfig, *,
                       observe: EpochObserver | None = None,
                       on_phase: PhaseObserver | None = None) -> tuple[World, RunRecord]:
    """:func:`simulate` in the lockstep memory runtime, every agent of ``setup`` in one host
    running ``spec``, closed whatever happens: what the bound, the conformance kit and the
    tests run. ``observe`` is called after every epoch (:meth:`Runtime.observe`),
    ``on_phase`` after every phase."""
    from swarm.runtime.memory import MemoryRuntime

    runtime = MemoryRuntime(spec, [a.id for a in setup.agents], on_phase=on_phase)
    if observe is not None:
        runtime.observe(observe)
    try:
        return simulate(setup, config, runtime)
    finally:
        runtime.close()
