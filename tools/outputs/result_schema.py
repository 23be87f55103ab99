"""The run's output files, described: ``result.json`` as a versioned pydantic model (its
JSON Schema is ``swarm schema result``) and ``trajectory.csv``'s self-describing values.

``schema_version`` is raised whenever a field is removed or changes meaning; adding a
field keeps the version (readers must ignore fields they do not know). Every count's name,
meaning and unit is its entry in :mod:`swarm.measures` (the epoch rows' counts and the
``frames`` totals are built from it): ``frames_sent`` is what the radio transmits under
the protocol (the swarm's message cost), ``frames_wire`` what the emulator put on its
transport (its own cost: a standing frame counts once), ``deliveries`` what reached
inboxes, ``agent_calls`` the algorithm calls.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, create_model

from swarm.agent.views import Kind
from swarm.figures import summary
from swarm.measures import BY_NAME, names
from swarm.metrics import mean, percentile, schedule_digest
from swarm.runtime.airstats import LOST_CAUSES
from swarm.simulation import RunRecord
from swarm.world import World
from swarm.world.engine import Status

#: The version of the result document this code writes.
#: 2: status / epochs_done / epochs_total (a result may be partial) and the llm row's
#: figures (epochs[].llm, decision.llm); 3: the named counts (frames_sent, wire_frames,
#: deliveries, agent_calls) and emulator_cpu_s; 4: one name per count (swarm.measures):
#: wire_frames -> frames_wire, bytes -> bytes_sent, frames.{invalid, stale, rejected,
#: unheard, ahead} -> frames_*, epochs[].timeouts -> phase_timeouts, the networked
#: runtime's epochs[].{late,early,rejected,unheard,ahead}_frames -> frames_* (now in
#: every runtime's rows)
RESULT_SCHEMA_VERSION = 4

#: ``trajectory.csv``'s columns, in order.
TRAJECTORY_COLUMNS = ("t_min", "agent", "kind", "x", "y", "energy", "online", "status",
                      "target")

#: Agent kinds as written in ``trajectory.csv`` (``Kind`` order of the world).
KIND_NAMES = ("uav", "worker", "vehicle")

#: Status names as written in ``trajectory.csv`` (``Status`` of the world, lower case).
STATUS_NAMES: dict[int, str] = {int(s): s.name.lower() for s in Status}

#: What each status means, for the docs and the viewer.
STATUS_MEANINGS: dict[str, str] = {
    "idle": "online with no target, or target reached and served",
    "moving": "flying or driving towards its target point",
    "waiting": "at its target point, waiting for a partner or a free vehicle",
    "tasking": "executing a task (UAV and worker together)",
    "charging": "a UAV being charged, or a vehicle charging one",
}


class _Open(BaseModel):
    # readers of older/newer files: unknown fields are kept, not refused
    model_config = ConfigDict(extra="allow")


class LlmFigures(_Open):
    """The ``llm`` algorithm's model requests (docs/llm.md), for an epoch or the run."""

    requests: int = Field(description="decisions put to the model (a retry is not a new one)")
    invalid: dict[str, int] = Field(
        default_factory=dict, description="missing or illegal answers by kind (bad_json, "
        "out_of_set, empty, timeout, connection, http_error, bad_response, error); each fell "
        "back to the declared default")
    answer_s_p50: float = Field(description="model answer time, first attempt to answer "
                                            "(retries included), seconds")
    answer_s_p99: float
    tokens: int = Field(description="total tokens as the server reported them (0: not reported)")
    cache_hits: int = Field(0, description="answers replayed from the response cache")
    retries: int = Field(0, description="extra attempts after timeouts, connection or 5xx/429 "
                                        "errors")


def _counts(selected: tuple[str, ...]) -> dict[str, Any]:
    """Schema fields of the registry's counts ``selected``: integers, 0 where a runtime
    does not produce them, described by the registry."""
    return {n: (int, Field(0, description=BY_NAME[n].description)) for n in selected}


class _EpochBase(_Open):
    """One decision epoch's figures (its counts: :mod:`swarm.measures`)."""

    epoch: int = Field(description="epoch index, 0-based")
    t_min: float = Field(description="simulated time of the decision, minutes")
    wall_s: float = Field(description="wall time of the epoch's negotiation, seconds")
    rounds: int = Field(description="negotiation rounds the epoch took")
    phases: int = Field(description="message phases (beacon, proposals, checks, ...)")
    agents: int = Field(description="agents that decided in this epoch")
    emulator_cpu_s: float = Field(0.0, description="CPU time of this process for the "
                                                   "epoch's negotiation (memory: all of it)")
    tasks_done: int = Field(description="tasks completed so far (cumulative)")
    negotiation_min: float = Field(0.0, description="agent-minutes this epoch's decisions "
                                   "took to take effect in the world (--decision-time "
                                   "world; 0 when instant)")
    llm: LlmFigures | None = Field(None, description="llm row only: this epoch's requests")


_EpochRowModel = create_model("EpochRow", __base__=_EpochBase,
                              **_counts(names("host", epoch=True) + names("world")))
_FramesModel = create_model("Frames", __base__=_Open, **_counts(names("host", total=True)))
if TYPE_CHECKING:  # (the models are built from the registry; to the type checker, open)
    EpochRow = _EpochBase
    Frames = _Open
else:
    EpochRow, Frames = _EpochRowModel, _FramesModel
EpochRow.__doc__ = "One decision epoch's figures (its counts: swarm.measures)."
Frames.__doc__ = "The run's totals of the host counts (swarm.measures)."


class Decision(_Open):
    """Decision wall-time statistics over the run (seconds)."""

    epoch_wall_s_mean: float
    epoch_wall_s_max: float
    epoch_wall_s_p50: float
    epoch_wall_s_p99: float
    agent_wall_s_mean: float
    agent_wall_s_p50: float
    agent_wall_s_p99: float
    rounds_mean: float
    rounds_max: int
    negotiation_min_total: float = Field(0.0, description="minutes between the epoch starts "
                                         "and the moments the decisions took effect in the "
                                         "world, summed over every commit (--decision-time "
                                         "world: each decision's messaging time; 0 when "
                                         "instant)")
    negotiation_min_per_agent: float = Field(0.0, description="negotiation_min_total over "
                                             "the agents that decided at least once: the "
                                             "mission minutes each lost to negotiation")
    frames_sent_total: int = Field(0, description="the radio's frames: the swarm's message cost")
    frames_wire_total: int = Field(0, description="frames on the emulator's transport")
    deliveries_total: int = Field(0, description="messages handed to inboxes")
    agent_calls_total: int = Field(0, description="algorithm calls")
    llm: LlmFigures | None = Field(None, description="llm row only: the run's model requests")


class DistanceBin(_Open):
    """The pairs within one tenth of the senders' Radius, and their fate."""

    radius_from: float = Field(description="the bin's near edge, in the sender's Radius")
    radius_to: float = Field(description="its far edge, in the sender's Radius")
    pairs: int = Field(description="(frame, receiver) pairs at that distance, of senders "
                                   "that spoke")
    delivered: int = Field(description="those the radio delivered")
    fraction: float | None = Field(description="delivered / pairs (null: no pair)")


class Airtime(_Open):
    """Air around a receiver per phase: the airtime of every frame sent within the radio's
    interference range of it (seconds; 0 for the ideal radio, which has no airtime)."""

    busiest_mean: float = Field(description="the busiest receiver's, mean over phases")
    busiest_max: float = Field(description="the busiest receiver's, in the busiest phase")
    mean: float = Field(description="mean over every (receiver, phase)")
    phases: int = Field(description="phases with frames on the air")


class Queueing(_Open):
    """How long each delivered frame waited for the medium (seconds): from ready (the phase
    start plus its broadcast jitter) to on the air; to within 3 % (a histogram)."""

    p50: float
    p99: float
    deliveries: int = Field(description="deliveries counted")


class BurstLengths(_Open):
    """Frames a link lost in a row to a Gilbert-Elliott burst."""

    runs: int = Field(description="runs of burst losses")
    mean: float
    p50: float
    p99: float
    max: int


class Channel(_Open):
    """What the radio did (docs/channel-runs.md): the profile, the fate of every (frame,
    receiver) pair by cause, delivery against distance, the air, the queueing and the
    bursts. A clean ideal run reports zeros."""

    profile: str = Field(description="the radio profile's name")
    frames_delivered: int = Field(description=BY_NAME["frames_delivered"].description)
    frames_lost_snr: int = Field(description=BY_NAME["frames_lost_snr"].description)
    frames_lost_collision: int = Field(description=BY_NAME["frames_lost_collision"].description)
    frames_lost_burst: int = Field(description=BY_NAME["frames_lost_burst"].description)
    frames_lost_half_duplex: int = Field(
        description=BY_NAME["frames_lost_half_duplex"].description)
    frames_lost_queue: int = Field(description=BY_NAME["frames_lost_queue"].description)
    frames_lost_cut: int = Field(description=BY_NAME["frames_lost_cut"].description)
    collision_share: float = Field(description="frames_lost_collision over every pair the "
                                               "radio decided (delivered or lost)")
    delivered_by_distance: list[DistanceBin] = Field(
        description="ten bins, by tenth of the sender's Radius")
    delivered_beyond_radius: int = Field(description="deliveries beyond the sender's Radius "
                                                     "(a real radio's tail)")
    airtime_s_per_phase: Airtime
    queueing_s: Queueing
    burst_lengths: BurstLengths


class RunResult(_Open):
    """The ``result.json`` document of one run."""

    schema_version: int = Field(RESULT_SCHEMA_VERSION, description="version of this document")
    status: Literal["complete", "interrupted"] = Field(
        "complete", description="complete: every epoch of the mission ran; interrupted: the "
                                "run stopped early (a signal, a failed host) and every figure "
                                "is over the epochs done (`swarm run --resume` continues it)")
    epochs_done: int = Field(0, description="epochs decided (all of them when complete)")
    epochs_total: int = Field(0, description="epochs of the whole mission")
    scenario: str = Field(description="scenario name")
    algorithm: str
    seed: int
    params: dict[str, Any] = Field(description="every setting of the run (interval, limit_time, "
                                               "radius, scenario_seed, transport, algorithm, "
                                               "radio, ...)")
    completion_rate: float = Field(description="completed / all tasks")
    weighted_completion_rate: float
    tasks_completed: int
    tasks_total: int
    task_completion_times_min: list[float]
    tasks_done_ids: list[int]
    task_completions: list[tuple[float, int]] = Field(
        default_factory=list, description="[time in minutes, task id] of every completion")
    epochs: list[EpochRow]
    decision: Decision
    frames: Frames
    mean_moving_distance_km: float
    stranded_uavs: int
    charging_events: int
    energy_charged_km: float
    aborted_tasks: int
    aborted_charges: int
    invalid_commits: int
    phase_timeouts: int
    agent_errors: int
    coupling_strength: float = Field(description="paper Eq. 26, mean over epochs")
    schedule_digest: str = Field(description="sha256 of every committed action, in order")
    channel: Channel | None = Field(None, description="what the radio did (written by every "
                                                      "run; absent from older results)")
    wall_total_s: float
    host_load_per_core: float | None = Field(
        None, description="the machine's 1-minute load average over its cores when the run "
                          "ended: above 1 the machine was busy and its wall times are noise, "
                          "not signal (the figures mark them); null where unknown")
    finished_utc: str
    setting_key: str | None = Field(
        None, description="a hash of what decides the schedule (the scenario document, the "
                          "algorithm and its parameters, the seed, the radio, the mission): "
                          "`swarm run --resume` continues, and calls complete, only a run of "
                          "the key it would run; absent from older results")
    run_key: str | None = Field(
        None, description="the setting key and how the run was carried (transport, hosts): "
                          "a grid's runs, which a later grid reads back instead of running "
                          "them again")
    files: dict[str, str] = Field(default_factory=dict,
                                  description="SHA-256 of the run folder's other files "
                                              "(trajectory.csv, scenario.json) as written "
                                              "with this document: a folder whose files "
                                              "differ is not one run")


def profile_name(radio: Any) -> str:
    """The radio profile's name in a run's ``params.radio`` (``ideal`` when it has none)."""
    prof = radio.get("profile", "ideal") if isinstance(radio, dict) else "ideal"
    if isinstance(prof, dict):
        return str(prof.get("name", "custom"))
    return str(prof)


def result_schema() -> dict[str, Any]:
    """The JSON Schema of ``result.json`` (``$id`` carries the version)."""
    schema = RunResult.model_json_schema()
    schema["$id"] = f"swarm-result-v{RESULT_SCHEMA_VERSION}"
    schema["title"] = "swarm run result"
    return schema


def trajectory_schema() -> dict[str, Any]:
    """A description of ``trajectory.csv`` (columns, units and values), as JSON."""
    return {
        "$id": f"swarm-trajectory-v{RESULT_SCHEMA_VERSION}",
        "title": "swarm trajectory.csv",
        "columns": {
            "t_min": "simulated time, minutes (every epoch start, and the end)",
            "agent": "agent id",
            "kind": {"enum": list(KIND_NAMES)},
            "x": "km east of the area's west edge", "y": "km north of its south edge",
            "energy": "UAVs: km of flight left; others: 0",
            "online": {"enum": ["true", "false"], "meaning": "inside its online window"},
            "status": {"enum": list(STATUS_NAMES.values()), "meanings": STATUS_MEANINGS},
            "target": "the point the agent is headed for or at, as the world holds it after "
                      "its last commit: task:ID or charge:ID; empty for none (it stays, or its "
                      "target was served); files written before it existed lack the column",
        },
    }


# ------------------------------------------------------------------ the builder
def host_load_per_core() -> float | None:
    """This machine's 1-minute load average over its cores (None where the OS has none)."""
    import os

    try:
        return round(os.getloadavg()[0] / (os.cpu_count() or 1), 3)
    except (AttributeError, OSError):
        return None



def build_result(world: World, rec: RunRecord, *, scenario: str, algorithm: str, seed: int,
                 params: dict[str, Any], wall_total_s: float) -> dict[str, Any]:
    """The ``result.json`` document of a run (:class:`RunResult` describes it), from the
    world at its end and what the run recorded (:class:`swarm.simulation.RunRecord`)."""
    n_tasks = len(world.task_ids)
    total_weight = float(world.tweight.sum()) if n_tasks else 0.0
    uav = world.kind == Kind.UAV
    stranded = sum(1 for i in np.flatnonzero(uav)
                   if world.stranded[i] or world.energy[i] <= 1e-9)
    epoch_walls = [e["wall_s"] for e in rec.epochs]
    # epochs in which somebody decided (the others have no decision to time)
    critical = [e["critical_s"] for e in rec.epochs if e["agents"]]
    totals = rec.totals
    done = world.counters.tasks_done
    return {
        "scenario": scenario, "algorithm": algorithm, "seed": seed, "params": params,
        "completion_rate": done / n_tasks if n_tasks else 0.0,
        "weighted_completion_rate": (world.counters.weight_done / total_weight
                                     if total_weight else 0.0),
        "tasks_completed": done, "tasks_total": n_tasks,
        "task_completion_times_min": sorted(world.counters.completion_times),
        "tasks_done_ids": [int(world.task_ids[k]) for k in np.flatnonzero(world.task_done)],
        "task_completions": [[t, tid] for t, tid in sorted(world.counters.completions)],
        "epochs": rec.epochs,
        "decision": {
            "epoch_wall_s_mean": mean(epoch_walls), "epoch_wall_s_max": max(epoch_walls,
                                                                             default=0.0),
            "epoch_wall_s_p50": percentile(epoch_walls, 50),
            "epoch_wall_s_p99": percentile(epoch_walls, 99),
            "agent_wall_s_mean": mean(rec.agent_wall_s),
            "agent_wall_s_p50": percentile(rec.agent_wall_s, 50),
            "agent_wall_s_p99": percentile(rec.agent_wall_s, 99),
            "critical_s_p50": percentile(critical, 50),
            "critical_s_p99": percentile(critical, 99),
            "critical_s_max": max(critical, default=0.0),
            "agent_critical_s_p50": percentile(rec.agent_critical_s, 50),
            "agent_critical_s_p99": percentile(rec.agent_critical_s, 99),
            "cpu_s_total": float(sum(e["cpu_s"] for e in rec.epochs)),
            "rounds_mean": mean([e["rounds"] for e in rec.epochs]),
            "rounds_max": max((e["rounds"] for e in rec.epochs), default=0),
            "negotiation_min_total": float(sum(rec.commit_delay_min)),
            "negotiation_min_per_agent": (float(sum(rec.commit_delay_min))
                                          / max(len({a for _e, a, _c in rec.commits}), 1)),
            # the swarm's message cost (the radio's frames) beside the emulator's (what
            # crossed its transport) and the work: inbox deliveries and algorithm calls
            **{f"{k}_total": getattr(totals, k) for k in ("frames_sent", "frames_wire",
                                                          "deliveries", "agent_calls")},
            **summary(rec.figures),
        },
        "frames": {k: getattr(totals, k) for k in names("host", total=True)},
        "mean_moving_distance_km": mean(world.moved),
        "stranded_uavs": int(stranded),
        "charging_events": world.counters.charging_events,
        "energy_charged_km": world.counters.energy_charged,
        "aborted_tasks": world.counters.aborted_tasks,
        "aborted_charges": world.counters.aborted_charges,
        "invalid_commits": world.counters.invalid_commits,
        "phase_timeouts": rec.phase_timeouts,
        "agent_errors": rec.agent_errors,
        "coupling_strength": mean(rec.coupling),
        "schedule_digest": schedule_digest(rec.commits),
        "channel": rec.channel.summary(profile_name(params.get("radio")),
                                       {k: getattr(totals, k) for k in
                                        ("frames_delivered", *LOST_CAUSES)}),
        "wall_total_s": wall_total_s,
        "host_load_per_core": host_load_per_core(),
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
