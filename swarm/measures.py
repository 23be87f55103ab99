"""One name per figure: the registry of every count and metric a run reports.

Each :class:`Measure` has its one name (the same in the code, in ``result.json``, in the
CSV columns of a grid and in an interrupted run's ``resume`` object), its meaning, its
unit, where ``result.json`` keeps it and which runtimes produce it (a runtime that does
not produce a count reports 0 for it, never leaves it out). The result schema's counter
fields (``tools.outputs.result_schema``), the ``runs.csv`` columns
(``tools.runs.compare``), the ``resume`` object (``tools.runs.resume``: every host
count's run total) and the counts
of ``swarm run``'s summary line come from here.

Naming: a count of frames is ``frames_<what>``, of bytes ``bytes_<what>``; a time says its
clock and unit (``wall_s``, ``critical_s``, ``cpu_s``, ``t_min``).

Adding a host count: a :class:`~swarm.runtime.base.HostCounters` field and its entry here
(a test keeps the two in step); everything that reports it follows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

#: the runtimes: the lockstep one in memory, and the networked one (over whichever
#: networked transport, :mod:`transport.networks`)
Runtime = Literal["memory", "networked"]
BOTH: frozenset[Runtime] = frozenset({"memory", "networked"})
NETWORKED: frozenset[Runtime] = frozenset({"networked"})

#: where a measure lives: a host count (summed over hosts, per epoch and over the run), a
#: world-node count of the networked runtime (per epoch), or a figure of the whole run
Source = Literal["host", "world", "run"]


@dataclass(frozen=True)
class Measure:
    """One figure a run reports."""

    name: str
    unit: str
    meaning: str
    source: Source
    runtimes: frozenset[Runtime] = BOTH
    epoch: bool = False  # in every ``epochs[]`` row
    total: bool = False  # its run total in ``result.json``'s ``frames`` section
    csv: bool = False  # a ``runs.csv`` column (a count's run total, or the run figure)
    summary: str | None = None  # its label in ``swarm run``'s health line, if it has one
    #: where ``result.json`` keeps a run figure that is not at its top level, nor in
    #: ``frames`` or ``decision`` (a dotted path, e.g. ``channel.collision_share``)
    path: str | None = None

    @property
    def description(self) -> str:
        """The meaning with its unit, as the schema describes the field."""
        return f"{self.meaning} ({self.unit})"


def _run(name: str, unit: str, meaning: str, path: str | None = None) -> Measure:
    """A figure of the whole run that is a ``runs.csv`` column."""
    return Measure(name, unit, meaning, "run", csv=True, path=path)


MEASURES: tuple[Measure, ...] = (
    # ------------------------------------------------ the run's figures (runs.csv columns)
    _run("completion_rate", "share of tasks", "completed tasks / all tasks"),
    _run("weighted_completion_rate", "share of task weight", "completed weight / all weight"),
    _run("tasks_completed", "tasks", "tasks completed"),
    _run("tasks_total", "tasks", "tasks of the scenario"),
    _run("epoch_wall_s_mean", "s, emulator wall clock", "an epoch's negotiation, mean"),
    _run("epoch_wall_s_max", "s, emulator wall clock", "an epoch's negotiation, max"),
    _run("agent_wall_s_mean", "s, emulator wall clock", "one agent's decision, mean"),
    _run("agent_wall_s_p99", "s, emulator wall clock", "one agent's decision, 99th percentile"),
    _run("critical_s_p50", "s, causal clock", "an epoch's critical-path decision latency "
         "(what a real swarm would wait), median over epochs with decisions"),
    _run("critical_s_p99", "s, causal clock", "an epoch's critical-path decision latency, "
         "99th percentile"),
    _run("agent_critical_s_p50", "s, causal clock", "one agent's commit on the causal clock, "
         "median"),
    _run("agent_critical_s_p99", "s, causal clock", "one agent's commit on the causal clock, "
         "99th percentile"),
    _run("cpu_s_total", "s of CPU", "every agent's CPU time in its calls, summed"),
    _run("rounds_mean", "rounds", "negotiation rounds per epoch, mean"),
    # ------------------------------------------------ host counts (HostCounters, in order)
    Measure("frames_sent", "frames", "frames the radio transmitted under the protocol: the "
            "swarm's message cost (a standing frame counts in every phase it is repeated)",
            "host", epoch=True, total=True, csv=True),
    Measure("bytes_sent", "bytes", "payload bytes the radio transmitted", "host", epoch=True,
            total=True, csv=True),
    Measure("frames_delivered", "frame-receiver pairs", "frames the radio let through to a "
            "receiver in range", "host", epoch=True, total=True, csv=True),
    Measure("frames_dropped", "frame-receiver pairs", "frames heard in range but dropped by "
            "the radio (loss, partition, failure)", "host", epoch=True, total=True, csv=True),
    Measure("frames_invalid", "frames", "undecodable frames or bodies", "host", total=True),
    Measure("frames_stale", "frames", "frames of an earlier phase or epoch", "host",
            total=True),
    Measure("frames_early", "frames", "frames of a later phase, buffered until their phase",
            "host", NETWORKED, epoch=True, total=True),
    Measure("frames_rejected", "frames", "frames that failed authentication or validation "
            "(forged, unsigned, no such sender, phase beyond the cap): 0 in a run nobody "
            "attacks", "host", NETWORKED, epoch=True, total=True),
    Measure("frames_late", "frames", "frames that arrived, but whose emulated delay was not "
            "over at the phase timeout", "host", NETWORKED, epoch=True, total=True),
    Measure("phase_timeouts", "phases", "phases that ended on their timeout, and agents "
            "forced to commit (by their host at the phase cap, or by the world at the "
            "epoch's safety cap)", "host", epoch=True, csv=True,
            summary="phase timeouts"),
    Measure("agent_errors", "errors", "exceptions the agents' algorithm raised (each logged "
            "in agent-errors.log; the agent stayed)", "host", csv=True,
            summary="agent errors"),
    Measure("frames_unheard", "frames", "frames from a sender in a heard cell but out of "
            "every local agent's range (benign)", "host", NETWORKED, epoch=True, total=True),
    Measure("frames_ahead", "frames", "frames of a later epoch than the receiving host's "
            "(benign: it had not begun it)", "host", NETWORKED, epoch=True, total=True),
    Measure("frames_wire", "frames", "frames the emulator put on its transport: its own cost "
            "(a standing frame counts once)", "host", epoch=True, total=True, csv=True),
    Measure("deliveries", "messages", "messages handed to the agents' inboxes", "host",
            epoch=True, total=True),
    Measure("agent_calls", "calls", "calls of the agents' algorithm", "host", epoch=True,
            csv=True),
    Measure("deadline_cuts", "agents", "agents that had not committed when the messaging "
            "part of their causal clock passed the decision deadline, and committed what "
            "their algorithm commits at its round cap", "host", epoch=True, total=True,
            csv=True, summary="deadline cuts"),
    Measure("frames_lost_snr", "frame-receiver pairs", "frames_dropped by path loss or "
            "fading: the signal fell short of the noise (a shared medium's radio)", "host",
            epoch=True, total=True, csv=True),
    Measure("frames_lost_collision", "frame-receiver pairs", "frames_dropped by a collision: "
            "overlapping frames left too little SINR (hidden terminals, simultaneous "
            "senders)", "host", epoch=True, total=True, csv=True),
    Measure("frames_lost_burst", "frame-receiver pairs", "frames_dropped by a "
            "Gilbert-Elliott burst of the link", "host", epoch=True, total=True, csv=True),
    Measure("frames_lost_half_duplex", "frame-receiver pairs", "frames_dropped because the "
            "receiver was transmitting", "host", epoch=True, total=True),
    Measure("frames_lost_queue", "frame-receiver pairs", "frames_dropped that never went on "
            "the air (the duty cycle or the sender's queue)", "host", epoch=True, total=True),
    Measure("frames_lost_cut", "frame-receiver pairs", "frames_dropped by a partition, a "
            "failed radio or the configured loss draw (the ideal radio's every loss)",
            "host", epoch=True, total=True, csv=True),
    # ------------------------------------------------ the networked world node's counts
    Measure("transport_dropped", "frames", "frames the transport itself dropped (congestion), "
            "apart from what the radio dropped", "world", NETWORKED, epoch=True),
    Measure("control_invalid", "messages", "control messages (start, go, commit, report) that "
            "failed validation", "world", NETWORKED, epoch=True),
    Measure("control_forged", "messages", "control messages that failed authentication",
            "world", NETWORKED, epoch=True),
    Measure("agents_forced", "agents", "agents that never committed and were made to stay "
            "at the epoch's safety cap (in phase_timeouts too)", "world", NETWORKED, epoch=True),
    Measure("hosts_alive", "hosts", "agent hosts alive at the epoch's end", "world", NETWORKED,
            epoch=True),
    Measure("agents_lost_with_host", "agents", "agents on the air whose host was lost",
            "world", NETWORKED, epoch=True),
    # ------------------------------------------------ more of the run's figures
    _run("mean_moving_distance_km", "km", "distance an agent moved, mean over agents"),
    _run("stranded_uavs", "UAVs", "UAVs that ran out of energy away from a vehicle"),
    _run("charging_events", "charges", "UAV charges completed"),
    _run("coupling_strength", "share", "paper Eq. 26, mean over epochs"),
    Measure("invalid_commits", "commits", "commits the world refused (an action outside the "
            "agent's set)", "run", summary="invalid commits"),
    _run("negotiation_min_per_agent", "min", "mission minutes each agent's decisions took to "
         "take effect in the world (--decision-time world; 0 when instant)"),
    _run("radio", "profile name", "the radio profile the run used", path="channel.profile"),
    _run("collision_share", "share of frame-receiver pairs", "pairs the radio lost to "
         "collisions over every pair it decided", path="channel.collision_share"),
    _run("airtime_busiest_s", "s of air per phase", "the airtime of the frames around the "
         "busiest receiver, mean over phases (0 for the ideal radio)",
         path="channel.airtime_s_per_phase.busiest_mean"),
    _run("schedule_digest", "sha256", "every committed action, in order: the same digest is "
         "the same schedule"),
    _run("wall_total_s", "s, emulator wall clock", "the whole run"),
)

BY_NAME: dict[str, Measure] = {m.name: m for m in MEASURES}

#: the counts of ``swarm run``'s health line, in its order (each with its ``summary`` label)
HEALTH = ("agent_errors", "invalid_commits", "phase_timeouts")


def names(source: Source | None = None, **flags: bool) -> tuple[str, ...]:
    """The names of the measures of ``source`` (all sources if None) with every given flag
    as given, in registry order: ``names("host", epoch=True)``."""
    return tuple(m.name for m in MEASURES if (source is None or m.source == source)
                 and all(getattr(m, k) == v for k, v in flags.items()))


def host_counts() -> tuple[str, ...]:
    """The host counts, in :class:`~swarm.runtime.base.HostCounters` order."""
    return names("host")


def run_value(doc: dict[str, object], name: str) -> object:
    """Measure ``name`` of a ``result.json`` document: a run figure or count at the top
    level, a count's total in ``frames``, or a decision figure (``decision.<name>`` or its
    ``decision.<name>_total``, or its registered ``path``); None where the document has
    none."""
    m = BY_NAME.get(name)
    if m is not None and m.path is not None:
        node: object = doc
        for part in m.path.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        return node
    for where in (doc, doc.get("frames"), doc.get("decision")):
        if isinstance(where, dict):
            if name in where:
                return where[name]
            if where is doc.get("decision") and f"{name}_total" in where:
                return where[f"{name}_total"]
    return None
