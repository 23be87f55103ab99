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

The record is one of the run folder's files: its checksum goes into the folder's
``result.json`` (:func:`tools.outputs.runfolder.add_to_run_folder`), so a record copied
in from another run is refused like any file of another run, and a record is read only
once it has the shape above (:func:`check_negotiation`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from scenarios.model import ScenarioError
from scenarios.resolve import resolve_run
from swarm.runtime.run import ResolvedRun, RunSpec
from tools.outputs.runfolder import add_to_run_folder, check_run_folder, read_json_doc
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
    ``negotiation.json`` (into the folder's checksummed set); a clear error if the folder is
    not one run's, whole, or the re-run's schedule is not the folder's."""
    folder = Path(folder)
    result = check_run_folder(folder, optional=())  # a record there already is replaced
    rec = Recorder()
    again = run_once(run_of(folder, result, max_phases), trace=rec)
    if again["schedule_digest"] != result["schedule_digest"]:
        raise ScenarioError(
            f"{folder}: the re-run's schedule differs from the recorded one (digest "
            f"{again['schedule_digest'][:12]}, not {result['schedule_digest'][:12]}): the run "
            f"was not reproducible here (frames lost to timeouts, or another --max-phases), "
            f"so its negotiation cannot be recorded after the fact")
    doc = rec.document(result, max_phases)
    data = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()
    return add_to_run_folder(folder, FILE, data)


#: a message type is a class name (the page shows it): at most this many characters
MAX_TYPE_CHARS = 64


_INT_END = 2**31


def _int(v: Any) -> bool:
    return type(v) is int and 0 <= v < _INT_END


def check_negotiation(doc: Any, where: str | Path) -> dict[str, Any]:
    """``doc`` if it is a negotiation record of the shape in the module's docstring (agent
    ids, epochs and phases integers, message types short strings, fields objects); else a
    ScenarioError naming the file and the first place that is not."""
    def fail(at: str, what: str) -> ScenarioError:
        return ScenarioError(f"{where}: not a negotiation record: {at}: {what}")

    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ScenarioError(f"{where}: not a negotiation record (format {FORMAT})")
    if not isinstance(doc.get("schedule_digest"), str) or not _int(doc.get("max_phases")):
        raise fail("<document>", "needs a schedule_digest and max_phases")
    epochs = doc.get("epochs")
    if not isinstance(epochs, list):
        raise fail("epochs", "not a list")
    for i, e in enumerate(epochs):
        at = f"epochs[{i}]"
        if not isinstance(e, dict) or not _int(e.get("epoch")) or not isinstance(
                e.get("phases"), list):
            raise fail(at, "needs an integer epoch and a list of phases")
        for j, ph in enumerate(e["phases"]):
            pat = f"{at}.phases[{j}]"
            if (not isinstance(ph, dict) or not _int(ph.get("phase"))
                    or not isinstance(ph.get("sent"), list)
                    or not isinstance(ph.get("links"), list)):
                raise fail(pat, "needs an integer phase and lists sent and links")
            for k, m in enumerate(ph["sent"]):
                if not (isinstance(m, list) and len(m) == 3 and _int(m[0])
                        and isinstance(m[1], str) and 0 < len(m[1]) <= MAX_TYPE_CHARS
                        and isinstance(m[2], dict | str)):
                    raise fail(f"{pat}.sent[{k}]", "expected [agent id, message type, "
                                                   "fields]")
            # the bulk of a record (hundreds of thousands of links): checked inline
            for k, link in enumerate(ph["links"]):
                if not (isinstance(link, list) and len(link) == 2
                        and type(link[0]) is int and 0 <= link[0] < _INT_END
                        and type(link[1]) is int and 0 <= link[1] < _INT_END):
                    raise fail(f"{pat}.links[{k}]", "expected [receiver id, sender id]")
    return doc


def read_negotiation(folder: Path, result: dict[str, Any] | None = None
                     ) -> dict[str, Any] | None:
    """The folder's ``negotiation.json`` (``None`` if there is none); a clear error if it is
    not a record, or (with the folder's ``result``) not the record of that run."""
    path = Path(folder) / FILE
    if not path.is_file():
        return None
    doc = check_negotiation(read_json_doc(path, "negotiation record"), path)
    if result is not None and doc["schedule_digest"] != result.get("schedule_digest"):
        raise ScenarioError(f"{path}: the negotiation of another run (schedule digest "
                            f"{doc['schedule_digest'][:12]}, the folder's is "
                            f"{str(result.get('schedule_digest'))[:12]})")
    return doc
