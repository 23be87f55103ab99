"""Build and execute one run from user-level choices; write its results atomically."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from scenarios.convert import world_setup
from scenarios.model import Scenario
from scenarios.resolve import resolve_scenario as resolve_scenario
from swarm import limits
from swarm.agent.algorithm import Knowledge, Params
from swarm.agent.registry import make_params
from swarm.algorithms import get_algorithm
from swarm.analysis.hindsight import planned_params
from swarm.infra.atomic_files import atomic_write_set, atomic_write_text
from swarm.infra.interrupts import signals_deferred
from swarm.radio import RadioConfig
from swarm.runtime.base import Runtime
from swarm.runtime.host import TraceHook
from swarm.runtime.memory import MemoryRuntime
from swarm.runtime.security import Security, key_from_file, read_secret_file
from swarm.runtime.spec import HostSpec, cell_km_of
from swarm.simulation import ProgressFn, RunConfig, RunRecord, RunState, simulate
from swarm.world import World
from tools.outputs.result_schema import (
    KIND_NAMES,
    RESULT_SCHEMA_VERSION,
    STATUS_NAMES,
    TRAJECTORY_COLUMNS,
    build_result,
)
from transport.auth import new_key

DEFAULT_SCENARIO = "random_1"


#: The one rule for the default transport, the same in the CLI and the API: a single run
#: (``swarm run``, ``swarm.run``) moves its frames over Zenoh, real messaging in one
#: process with nothing else to start; a grid of runs (``swarm compare``, ``swarm
#: experiment``, ``swarm.compare``) runs in memory, the same schedule and faster sweeps.
#: A :class:`RunSpec` is also a grid's cell, so it takes the grid's default.
RUN_TRANSPORT = "zenoh"
GRID_TRANSPORT = "memory"


@dataclass
class RunSpec:
    """Everything that defines one run (the CLI's options; :func:`run_once` executes it)."""

    scenario: str | Path | Scenario = DEFAULT_SCENARIO
    algorithm: str = "hoas-paln"
    seed: int = 0
    scenario_seed: int | None = None
    interval: float = 5.0
    limit_time: float = 180.0
    radius: float | None = None
    algo_params: dict[str, Any] = field(default_factory=dict)
    radio: dict[str, Any] = field(default_factory=dict)
    transport: str = GRID_TRANSPORT  # a single run's entry points pass RUN_TRANSPORT
    max_phases: int = limits.DEFAULT_MAX_PHASES
    processes: int = 0  # zenoh: spawned agent-host processes (0: hosts in this process)
    local_hosts: int = 1  # zenoh, processes == 0: hosts as objects in this process
    remote_hosts: int = 0  # zenoh: hosts to wait for from elsewhere (`swarm host`)
    listen: str | None = None  # zenoh: where this process's router listens
    connect: str | None = None  # zenoh: join an existing router instead
    run_id: str | None = None  # zenoh key-space name (default: random)
    phase_timeout_ms: float = limits.DEFAULT_PHASE_TIMEOUT_S * 1e3
    hop_us: float | None = None  # causal clock's per-hop cost (None: zenoh floor; memory 0)
    agent_cpu_scale: float = 1.0  # agents' CPU time on the causal clock, times this
    key_file: Path | None = None  # zenoh: the run key (read, or written there if missing)
    tls_cert: str | None = None  # zenoh: TLS certificate / key of the listener (PEM files)
    tls_key: str | None = None
    tls_ca: str | None = None  # zenoh: the CA that signed the listener's certificate
    auth_user: str | None = None  # zenoh: user/password authentication of the links
    auth_password_file: Path | None = None
    authenticate: bool = True  # sign frames (False only to measure what the MAC costs)
    standing: bool = True  # honour standing frames (False: call every agent every phase)


def resolve_params(spec: RunSpec) -> Params:
    """The algorithm's validated parameters. A reference method with global knowledge that
    takes ``limit_time`` is told the run's LimitTime (agents of local methods are not)."""
    algo = get_algorithm(spec.algorithm)
    values = dict(spec.algo_params)
    if (algo.knowledge == Knowledge.GLOBAL and "limit_time" in algo.params_type.model_fields
            and "limit_time" not in values):
        values["limit_time"] = spec.limit_time
    return make_params(algo, values)


#: RunSpec fields that are HostSpec fields by the same name and meaning: copied as they are
_SAME = frozenset(f.name for f in fields(HostSpec)) - {"algorithm", "params", "radio"}


def host_spec(spec: RunSpec, scenario: Scenario, radio: RadioConfig, params: Params) -> HostSpec:
    """The run's one host spec (validated here, once): what every host of the run runs."""
    same = {k: getattr(spec, k) for k in _SAME if hasattr(spec, k)}
    return HostSpec(get_algorithm(spec.algorithm), params, radio=radio,
                    cell_km=cell_km_of(scenario.agents),
                    phase_timeout_s=spec.phase_timeout_ms / 1000.0,
                    cpu_scale=spec.agent_cpu_scale,
                    hop_s=None if spec.hop_us is None else spec.hop_us * 1e-6, **same)


def make_runtime(spec: RunSpec, scenario: Scenario, host: HostSpec,
                 trace: TraceHook | None = None) -> Runtime:
    ids = [a.id for a in scenario.agents]
    if spec.transport == "memory":
        if spec.processes or spec.remote_hosts or spec.listen or spec.connect:
            raise ValueError("--processes, --remote-hosts, --listen and --connect need "
                             "--transport zenoh")
        if trace is not None:
            # a recorded negotiation shows the whole protocol: every agent called in every
            # phase and every link it listens on (the schedule is the same either way)
            host = replace(host, standing=False)
        return MemoryRuntime(host, ids, trace=trace)
    if trace is not None:
        raise ValueError("recording the negotiation needs --transport memory")
    if spec.transport == "zenoh":
        from swarm.runtime.worldnode import NetRuntime

        return NetRuntime(host, ids, processes=spec.processes,
                          local_hosts=spec.local_hosts, remote_hosts=spec.remote_hosts,
                          listen=spec.listen, connect=spec.connect, run_id=spec.run_id,
                          positions={a.id: (a.x, a.y) for a in scenario.agents},
                          security=run_security(spec))
    raise ValueError(f"unknown transport {spec.transport!r}; valid: memory, zenoh")


def run_security(spec: RunSpec) -> Security | None:
    """The run's key and link security from the spec; ``None``: a fresh key, no TLS."""
    links = (spec.tls_cert, spec.tls_key, spec.tls_ca, spec.auth_user, spec.auth_password_file)
    if spec.key_file is None and not any(v is not None for v in links) and spec.authenticate:
        return None
    if spec.key_file is None and any(v is not None for v in links):
        raise ValueError("TLS and --auth-user options need --key-file too")
    key = key_from_file(spec.key_file) if spec.key_file is not None else new_key()
    password = (None if spec.auth_password_file is None
                else read_secret_file(spec.auth_password_file, "--auth-password-file"))
    return Security(key, tls_cert=spec.tls_cert, tls_key=spec.tls_key, tls_ca=spec.tls_ca,
                    auth_user=spec.auth_user, auth_password=password,
                    authenticate=spec.authenticate)


def run_once(spec: RunSpec, *, progress: ProgressFn | None = None,
             trace: TraceHook | None = None, replay: RunRecord | None = None,
             on_interrupt: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Execute one run; return the result document (with the trajectory under '_trajectory').

    ``trace``: the hosts' trace hook (memory transport only). ``replay``: the record of an
    interrupted run of the same setting, continued from its last epoch
    (:func:`swarm.simulation.simulate`). ``on_interrupt`` is called with the document of
    the epochs done (``status`` "interrupted") when the run stops early: a signal, a failed
    host, any error once the world has started."""
    if spec.seed < 0:
        raise ValueError(f"seed must be >= 0, got {spec.seed}")
    config = RunConfig(interval=spec.interval, limit_time=spec.limit_time)
    check_spec(spec)
    sseed = spec.seed if spec.scenario_seed is None else spec.scenario_seed
    scenario = resolve_scenario(spec.scenario, sseed)
    if spec.radius is not None:
        scenario = scenario.with_radius(spec.radius)
    try:
        radio = RadioConfig.model_validate({**scenario.radio.model_dump(), **spec.radio})
    except ValidationError as err:
        e = err.errors()[0]
        raise ValueError(f"radio setting {'.'.join(map(str, e['loc']))}: {e['msg']} "
                         f"(got {e.get('input')!r})") from None
    limits.check_radio(radio, "radio")
    params = resolve_params(spec)
    setup = world_setup(scenario)
    # a reference row that plans the whole run offline (hindsight) is planned here
    params = planned_params(get_algorithm(spec.algorithm), params, setup,
                            limit_time=spec.limit_time, interval=spec.interval, seed=spec.seed)
    host = host_spec(spec, scenario, radio, params)
    # refused before anything is built or spawned: the figure and the limit
    limits.check_run_size(len(scenario.agents), config.epochs, spec.processes)
    cores = os.cpu_count() or 1
    if spec.processes > cores:
        print(f"warning: --processes {spec.processes} is more than the {cores} cores of this "
              f"machine; the hosts will share them", file=sys.stderr)
    state = RunState()
    runtime = make_runtime(spec, scenario, host, trace)
    t0 = time.perf_counter()

    def document(world: World, rec: RunRecord, status: str) -> dict[str, Any]:
        head: dict[str, Any] = {"schema_version": RESULT_SCHEMA_VERSION, "status": status,
                                "epochs_done": len(rec.epochs), "epochs_total": config.epochs}
        result = head | build_result(
            world, rec, scenario=scenario.name, algorithm=spec.algorithm, seed=spec.seed,
            params={"interval": spec.interval, "limit_time": spec.limit_time,
                    "radius": spec.radius, "scenario_seed": sseed, "transport": spec.transport,
                    "algorithm": params.model_dump(), "radio": radio.model_dump()},
            wall_total_s=time.perf_counter() - t0)
        result["params"].update(processes=spec.processes,
                                phase_timeout_ms=spec.phase_timeout_ms,
                                hop_s=float(getattr(runtime, "hop_s",
                                                    (spec.hop_us or 0.0) * 1e-6)),
                                agent_cpu_scale=spec.agent_cpu_scale, standing=spec.standing)
        floor = getattr(runtime, "floor_one_way_s", None)
        if floor:
            result["decision"].update(floor_stats(result["epochs"], floor,
                                                  "two processes" if spec.processes or
                                                  spec.remote_hosts else "one process"))
        result["_trajectory"] = rec.trajectory
        result["_scenario"] = scenario
        result["_record"] = rec
        return result

    try:
        try:
            world, rec = simulate(setup, config, runtime, progress=progress,
                                  state=state, replay=replay)
        finally:
            # a signal during the close is held to its end: an interrupted close would
            # leave Zenoh's callback threads running, and the exit would wait on them
            with signals_deferred():
                runtime.close()
    except BaseException:
        # (again: an interrupt can land before the close above began; closing is idempotent)
        with signals_deferred():
            runtime.close()
        # the epochs done are not lost: the caller writes them, marked interrupted
        if on_interrupt is not None and state.world is not None and state.rec is not None:
            on_interrupt(document(state.world, state.rec, "interrupted"))
        raise
    return document(world, rec, "complete")


def check_spec(spec: RunSpec) -> None:
    """The run-level numbers a scenario does not check: finite and within the limits."""
    if spec.seed > limits.MAX_ID or (spec.scenario_seed or 0) > limits.MAX_ID:
        raise ValueError(f"seeds must be at most {limits.MAX_ID}")
    if spec.scenario_seed is not None and spec.scenario_seed < 0:
        raise ValueError(f"scenario seed must be >= 0, got {spec.scenario_seed}")
    if spec.processes < 0 or spec.remote_hosts < 0:
        raise ValueError("--processes and --remote-hosts must be >= 0")



def floor_stats(epochs: list[dict[str, Any]], one_way_s: float, path: str) -> dict[str, Any]:
    """Decision wall time against the messaging floor: an epoch of ``phases`` message
    phases cannot end before ``phases`` one-way frame latencies.

    ``floor_ratio`` is the median over epochs (with at least one phase) of
    ``wall_s / (phases * one_way_s)``; ``floor_ratio_total`` the ratio of the sums.
    """
    timed = [e for e in epochs if e["phases"] > 0]
    ratios = [e["wall_s"] / (e["phases"] * one_way_s) for e in timed]
    floor_sum = sum(e["phases"] for e in timed) * one_way_s
    return {"floor_one_way_s": one_way_s, "floor_path": path,
            "floor_ratio": float(np.median(ratios)) if ratios else 0.0,
            "floor_ratio_total": (sum(e["wall_s"] for e in timed) / floor_sum
                                  if floor_sum else 0.0)}


def finite_json(doc: Any, path: str = "") -> tuple[Any, list[str]]:
    """``doc`` with every NaN or infinite float replaced by ``None`` (JSON null), and the
    paths of the replaced values: strict JSON has no NaN or Infinity."""
    bad: list[str] = []

    def walk(v: Any, where: str) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            bad.append(where or "<document>")
            return None
        if isinstance(v, dict):
            return {k: walk(x, f"{where}.{k}" if where else str(k)) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [walk(x, f"{where}[{i}]") for i, x in enumerate(v)]
        return v

    return walk(doc, path), bad


def write_results(result: dict[str, Any], out: Path) -> tuple[Path, Path]:
    """Write ``result.json``, ``trajectory.csv`` and ``scenario.json`` into ``out`` as one
    set (:func:`swarm.infra.atomic_files.atomic_write_set`): ``result.json``, written last, holds the
    SHA-256 of the other two (``files``), so a reader can tell a folder of one run from
    a mix of two (``tools.outputs.runfolder``). A failed write leaves the earlier run whole.

    ``result.json`` is strict JSON: a non-finite number (which the input limits should
    never let through) is written as null, with a warning naming where it was.
    """
    out.mkdir(parents=True, exist_ok=True)
    traj = result.get("_trajectory", [])
    scenario = result.get("_scenario")
    doc, bad = finite_json({k: v for k, v in result.items() if not k.startswith("_")})
    if bad:
        print(f"warning: {len(bad)} non-finite value(s) written as null in result.json: "
              f"{', '.join(bad[:5])}{' ...' if len(bad) > 5 else ''}", file=sys.stderr)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(TRAJECTORY_COLUMNS)
    # names, not codes: the file explains itself (tools.outputs.result_schema.trajectory_schema)
    for t, aid, kind, x, y, e, online, status in traj:
        w.writerow((f"{t:g}", aid, KIND_NAMES[kind], f"{x:.4f}", f"{y:.4f}", f"{e:.4f}",
                    "true" if online else "false", STATUS_NAMES[int(status)]))
    files = [("trajectory.csv", buf.getvalue().encode("utf-8"))]
    if scenario is not None:
        files.append(("scenario.json", (scenario.model_dump_json(indent=1) + "\n").encode()))
    doc["files"] = {name: hashlib.sha256(data).hexdigest() for name, data in files}
    files.append(("result.json", (json.dumps(doc, indent=1, allow_nan=False) + "\n").encode()))
    written = atomic_write_set(out, files)
    return written[-1], written[0]


def emit_text(text: str, out: Path | None) -> None:
    """Write ``text`` atomically to ``out``, or to standard output when there is no file."""
    if out:
        atomic_write_text(out, text)
        print(f"wrote {out}")
    else:
        sys.stdout.write(text)


def print_epoch(epoch: int, total: int, e: dict[str, Any]) -> None:
    """A run's progress line for one finished epoch, on standard error (``swarm run`` and
    ``swarm.run(progress=True)`` print it)."""
    print(f"  epoch {epoch + 1:3d}/{total} t={e['t_min']:6.1f} min  agents={e['agents']:3d} "
          f"rounds={e['rounds']:3d} frames={e['frames_sent']:6d} wall={e['wall_s'] * 1e3:7.1f} ms "
          f"critical={e['critical_s'] * 1e3:7.1f} ms "
          f"done={e['tasks_done']}", file=sys.stderr, flush=True)
