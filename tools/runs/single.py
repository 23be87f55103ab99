"""Build and execute one run from user-level choices; write its results atomically."""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from scenarios.resolve import resolve_run
from swarm.infra.atomic_files import atomic_write_set, atomic_write_text, check_folder, hold_folder
from swarm.infra.interrupts import signals_deferred
from swarm.runtime.host import TraceHook
from swarm.runtime.run import (
    DEFAULT_SCENARIO,
    GRID_TRANSPORT,
    RUN_TRANSPORT,
    ResolvedRun,
    RunSpec,
    make_runtime,
)
from swarm.simulation import ProgressFn, RunRecord, RunState, simulate
from swarm.world import World
from tools.outputs.result_schema import (
    KIND_NAMES,
    RESULT_SCHEMA_VERSION,
    STATUS_NAMES,
    TRAJECTORY_COLUMNS,
    RunResult,
    build_result,
)

__all__ = ["DEFAULT_SCENARIO", "GRID_TRANSPORT", "RUN_TRANSPORT", "RunSpec", "run_once",
           "write_results"]


def run_once(run: ResolvedRun | RunSpec, *, progress: ProgressFn | None = None,
             trace: TraceHook | None = None, replay: RunRecord | None = None,
             on_interrupt: Callable[[dict[str, Any]], None] | None = None,
             on_complete: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Execute one resolved run (a :class:`RunSpec` is resolved first, with
    :func:`scenarios.resolve.resolve_run`); return the result document (with the
    trajectory under '_trajectory', the resolved run under '_run').

    ``trace``: the hosts' trace hook (memory transport only). ``replay``: the record of an
    interrupted run of the same setting, continued from its last epoch
    (:func:`swarm.simulation.simulate`). ``on_complete`` is called with the finished run's
    document while SIGINT and SIGTERM are held back (write it there: a signal that comes
    after the last epoch never loses a finished run). ``on_interrupt`` is called with the
    document of what was done when the run stops early -- a signal, a failed host, any
    error once the world has started: status "interrupted" with the epochs done, or
    "complete" when the run had finished and ``on_complete`` had not yet taken it."""
    if isinstance(run, RunSpec):
        run = resolve_run(run)
    spec, config = run.spec, run.config
    # a reference row that plans the whole run offline (hindsight) is planned here (the
    # planner, with its solver, is imported for it only)
    params = run.host.params
    if getattr(run.host.algorithm, "plans_offline", False):
        from swarm.analysis.hindsight import planned_params

        params = planned_params(run.host.algorithm, params, run.setup,
                                limit_time=spec.limit_time, interval=spec.interval,
                                seed=spec.seed)
    host = replace(run.host, params=params)
    cores = os.cpu_count() or 1
    if spec.processes > cores:
        print(f"warning: --processes {spec.processes} is more than the {cores} cores of this "
              f"machine; the hosts will share them", file=sys.stderr)
    state = RunState()
    runtime = make_runtime(run, host, trace)
    t0 = time.perf_counter()

    def document(world: World, rec: RunRecord, status: str) -> dict[str, Any]:
        head: dict[str, Any] = {"schema_version": RESULT_SCHEMA_VERSION, "status": status,
                                "epochs_done": len(rec.epochs), "epochs_total": config.epochs,
                                "setting_key": run.setting_key}
        hop_s = float(getattr(runtime, "hop_s", (spec.hop_us or 0.0) * 1e-6))
        result = head | build_result(
            world, rec, scenario=run.scenario_name, algorithm=spec.algorithm, seed=spec.seed,
            params=run.params_record(hop_s) | {"algorithm": params.model_dump(mode="json")},
            wall_total_s=time.perf_counter() - t0)
        floor = getattr(runtime, "floor_one_way_s", None)
        if floor:
            result["decision"].update(floor_stats(result["epochs"], floor,
                                                  "two processes" if spec.processes or
                                                  spec.remote_hosts else "one process"))
        result["_trajectory"] = rec.trajectory
        result["_channel"] = channel_document(result, rec)
        result["_run"] = run
        result["_record"] = rec
        return result

    taken = False  # on_complete has the finished run's document
    try:
        try:
            world, rec = simulate(run.setup, config, runtime, progress=progress,
                                  state=state, replay=replay)
        finally:
            # a signal during the close is held to its end: an interrupted close would
            # leave Zenoh's callback threads running, and the exit would wait on them
            with signals_deferred():
                runtime.close()
        # the finished run, built and handed over with the signals held: a signal now is
        # raised at the end of the block, once the caller has it (written, if it writes)
        with signals_deferred():
            result = document(world, rec, "complete")
            if on_complete is not None:
                on_complete(result)
            taken = True
        return result
    except BaseException:
        # (again: an interrupt can land before the close above began; closing is idempotent)
        with signals_deferred():
            runtime.close()
        # what was done is not lost: the caller writes it (interrupted, or the finished
        # run when the signal came between its last epoch and on_complete)
        if (on_interrupt is not None and not taken and state.world is not None
                and state.rec is not None):
            with signals_deferred():
                on_interrupt(document(state.world, state.rec,
                                      "complete" if state.finished else "interrupted"))
        raise


#: a run folder's record of the radio per epoch, for the viewer (docs/viewer.md)
CHANNEL_FILE = "channel.json"
CHANNEL_FORMAT = "swarm-channel/1"


def channel_document(result: dict[str, Any], rec: RunRecord) -> dict[str, Any]:
    """``channel.json``: the run's radio profile and, per epoch decided, every in-range
    link's frames and deliveries (pairs within the sender's Radius) and each receiver's
    collisions."""
    return {"format": CHANNEL_FORMAT, "profile": (result.get("channel") or {}).get("profile"),
            "schedule_digest": result.get("schedule_digest"),
            "epochs": rec.channel_epochs}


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


@contextlib.contextmanager
def run_folder_held(out: Path) -> Iterator[None]:
    """The run folder ``out`` held by this process for the block (made if it is not
    there), so that one run at a time writes it: its files, its error log, what a
    ``--resume`` reads. Another run holding it: ValueError naming the folder. The folders
    made here that are still empty at the end (the run failed before writing) are removed."""
    check_folder(out)  # (a file there: named as the folder it should be)
    made = []  # the folders made here, the innermost first
    p = Path(os.path.abspath(out))
    while not p.exists() and p != p.parent:
        made.append(p)
        p = p.parent
    out.mkdir(parents=True, exist_ok=True)
    try:
        with hold_folder(out, f"{out}: another swarm run is writing this folder; give "
                              f"another --out, or wait for it to end"):
            yield
    finally:
        for d in made:
            try:
                d.rmdir()  # (only an empty one)
            except OSError:
                break


def write_results(result: dict[str, Any], out: Path) -> tuple[Path, Path]:
    """Write ``result.json``, ``trajectory.csv`` and ``scenario.json`` into ``out`` as one
    set (:func:`swarm.infra.atomic_files.atomic_write_set`): ``result.json``, written last, holds the
    SHA-256 of the other two (``files``), so a reader can tell a folder of one run from
    a mix of two (``tools.outputs.runfolder``). A failed write leaves the earlier run whole.

    ``result.json`` is strict JSON: a non-finite number (which the input limits should
    never let through) is written as null, with a warning naming where it was.
    """
    check_folder(out)  # (a file there: named as the folder it should be)
    out.mkdir(parents=True, exist_ok=True)
    traj = result.get("_trajectory", [])
    run: ResolvedRun | None = result.get("_run")
    doc = {k: v for k, v in result.items() if not k.startswith("_")}
    try:  # what is written is what the schema says (the API reads it back the same way)
        RunResult.model_validate(doc)
    except ValidationError as err:
        e = err.errors()[0]
        raise ValueError(f"result.json would not match its schema: "
                         f"{'.'.join(map(str, e['loc']))}: {e['msg']}") from None
    doc, bad = finite_json(doc)
    if bad:
        print(f"warning: {len(bad)} non-finite value(s) written as null in result.json: "
              f"{', '.join(bad[:5])}{' ...' if len(bad) > 5 else ''}", file=sys.stderr)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(TRAJECTORY_COLUMNS)
    # names, not codes: the file explains itself (tools.outputs.result_schema.trajectory_schema)
    for t, aid, kind, x, y, e, online, status, target in traj:
        w.writerow((f"{t:g}", aid, KIND_NAMES[kind], f"{x:.4f}", f"{y:.4f}", f"{e:.4f}",
                    "true" if online else "false", STATUS_NAMES[int(status)], target))
    files = [("trajectory.csv", buf.getvalue().encode("utf-8"))]
    if run is not None:
        files.append(("scenario.json", run.scenario_json.encode()))
    channel = result.get("_channel")
    if channel is not None:
        files.append((CHANNEL_FILE, json.dumps(channel, separators=(",", ":")).encode()))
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


def answers_all_failed(result: dict[str, Any]) -> str | None:
    """Why a run whose agents asked a model (the ``llm`` row) got no valid answer at all
    (every request invalid or missing: no server reachable, a wrong model name), or None.
    Such a run ran, but on the fallback action alone: a failed run, like one whose
    agents raised."""
    llm = (result.get("decision") or {}).get("llm")
    if not llm or not llm.get("requests"):
        return None
    invalid = llm.get("invalid") or {}
    if sum(invalid.values()) < llm["requests"]:
        return None
    kinds = ", ".join(f"{k} {n}" for k, n in sorted(invalid.items()))
    return (f"llm: all {llm['requests']} answers invalid or missing ({kinds}); every agent "
            f"took the fallback action (is the endpoint up and the model name right? "
            f"docs/llm.md)")

