"""The negotiation of a run, recorded for the viewer: per epoch and message phase, what
each agent sent (its proposal of that round) and the radio plan's links (who hears whom).

A run is reproducible (docs/spec.md): the same scenario, seed and parameters give the
same schedule under every runtime. So the record is made by running the run of a folder
again, in memory, with the agent host's trace hook on
(:data:`swarm.runtime.host.TraceHook`), and it is kept only if the re-run's schedule digest
equals the one in the folder's ``result.json``: the record is then that run's
negotiation, whichever runtime (memory, Zenoh, several processes) ran it first. The run
itself pays nothing for it.

``negotiation.json`` (written atomically into the run folder; docs/viewer.md):

```
{"format": "swarm-negotiation/1", "algorithm": ..., "scenario": ..., "seed": ...,
 "schedule_digest": ..., "max_phases": 1000, "truncated": false,
 "epochs": [{"epoch": 0, "t_min": 0.0,
             "phases": [{"phase": 0,
                         "sent": [[agent, "Beacon", {"id": ..., ...}], ...],
                         "links": [[receiver, sender], ...]}, ...]}, ...]}
```

``sent``: every message sent in that phase, as the agent, the message type and its
fields. ``links``: the deliveries of that phase's radio plan: the receiver hears the
sender's frame of the phase (in range, not lost, and the receiver listens to it). At most
:data:`MAX_EVENTS` messages and links are kept; past that ``truncated`` is true.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from scenarios.model import ScenarioError
from scenarios.resolve import resolve_run
from swarm.infra.atomic_files import atomic_write_text
from swarm.runtime.run import ResolvedRun, RunSpec
from tools.runs.single import run_once

FORMAT = "swarm-negotiation/1"
FILE = "negotiation.json"
#: messages + links kept in one record (a bound on its memory and on the file)
MAX_EVENTS = 3_000_000


def _jsonable(v: Any) -> Any:
    if isinstance(v, tuple | list):
        return [_jsonable(x) for x in v]
    if isinstance(v, float):
        return round(v, 6)
    return v


class Recorder:
    """A :data:`~swarm.runtime.host.TraceHook` that keeps the negotiation, bounded."""

    def __init__(self, max_events: int = MAX_EVENTS) -> None:
        self.epochs: dict[int, dict[int, dict[str, Any]]] = {}
        self.events = 0
        self.max_events = max_events
        self.truncated = False

    def __call__(self, epoch: int, phase: int, agent: int | None, message: object) -> None:
        if self.truncated:
            return
        ph = self.epochs.setdefault(epoch, {}).setdefault(phase, {"sent": [], "links": []})
        if agent is None:
            links = [[int(r), int(s)] for r, s in message]  # type: ignore[attr-defined]
            ph["links"] += links
            self.events += len(links)
        else:
            fields = getattr(message, "_asdict", None)
            body = {k: _jsonable(v) for k, v in fields().items()} if fields else repr(message)
            ph["sent"].append([int(agent), type(message).__name__, body])
            self.events += 1
        if self.events > self.max_events:
            self.truncated = True

    def channel(self, epoch: int, phase: int, seen: dict[str, Any]) -> None:
        """The host's channel observer: a delivered phase's collisions by receiver and (a
        shared medium) its air and queueing, seconds."""
        ph = self.epochs.setdefault(epoch, {}).setdefault(phase, {"sent": [], "links": []})
        ph["collisions"] = [[int(r), int(n)] for r, n in seen.get("collisions", [])]
        self.events += len(ph["collisions"])
        for k in ("air_s", "queue_s"):
            if k in seen:
                ph[k] = round(float(seen[k]), 9)

    def document(self, result: dict[str, Any], max_phases: int) -> dict[str, Any]:
        times = {e["epoch"]: e["t_min"] for e in result["epochs"]}
        return {"format": FORMAT, "algorithm": result["algorithm"],
                "scenario": result["scenario"], "seed": result["seed"],
                "schedule_digest": result["schedule_digest"], "max_phases": max_phases,
                "truncated": self.truncated,
                "epochs": [{"epoch": e, "t_min": times.get(e),
                            "phases": [{"phase": p, **self.epochs[e][p]}
                                       for p in sorted(self.epochs[e])]}
                           for e in sorted(self.epochs)]}


def run_of(folder: Path, result: dict[str, Any], max_phases: int = 1000) -> ResolvedRun:
    """The in-memory run that repeats the run of ``folder`` (its scenario file, seed and
    parameters as ``result.json`` records them)."""
    p = result["params"]
    hop_s = float(p.get("hop_s") or 0.0)
    return resolve_run(RunSpec(scenario=folder / "scenario.json", algorithm=result["algorithm"],
                   seed=int(result["seed"]), interval=float(p["interval"]),
                   limit_time=float(p["limit_time"]), algo_params=dict(p.get("algorithm") or {}),
                   radio=dict(p.get("radio") or {}), transport="memory", max_phases=max_phases,
                   hop_us=hop_s * 1e6, agent_cpu_scale=float(p.get("agent_cpu_scale", 1.0)),
                   decision_deadline_s=p.get("decision_deadline_s", "interval"),
                   decision_time=str(p.get("decision_time", "instant"))))


def record_negotiation(folder: Path, *, max_phases: int = 1000) -> Path:
    """Run the run of ``folder`` again in memory with the trace on and write its
    ``negotiation.json``; a clear error if the re-run's schedule is not the folder's."""
    folder = Path(folder)
    try:
        result = json.loads((folder / "result.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise ScenarioError(f"{folder}: no readable result.json ({err})") from None
    if not (folder / "scenario.json").is_file():
        raise ScenarioError(f"{folder}: no scenario.json (not the folder of a `swarm run`)")
    rec = Recorder()
    again = run_once(run_of(folder, result, max_phases), trace=rec)
    if again["schedule_digest"] != result["schedule_digest"]:
        raise ScenarioError(
            f"{folder}: the re-run's schedule differs from the recorded one (digest "
            f"{again['schedule_digest'][:12]}, not {result['schedule_digest'][:12]}): the run "
            f"was not reproducible here (frames lost to timeouts, or another --max-phases), "
            f"so its negotiation cannot be recorded after the fact")
    doc = rec.document(result, max_phases)
    return atomic_write_text(folder / FILE, json.dumps(doc, separators=(",", ":")))


def read_negotiation(folder: Path) -> dict[str, Any] | None:
    """The folder's ``negotiation.json`` (``None`` if there is none); a clear error if it is
    not one."""
    path = Path(folder) / FILE
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ScenarioError(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ScenarioError(f"{path}: not a negotiation record (format {FORMAT})")
    return doc
