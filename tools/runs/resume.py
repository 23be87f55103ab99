"""Resuming an interrupted run: what ``result.json`` keeps of the epochs done, and the
check that a resumed run is the same setting.

An interrupted ``swarm run`` writes ``result.json`` with ``status: "interrupted"`` and a
``resume`` object: the commits of every epoch done and the counters the epochs' rows do
not carry. ``swarm run --resume`` replays those commits on a fresh world (the world is
deterministic: it ends where the interrupted one stood, in milliseconds) and negotiates
only the epochs that are missing, so the finished run has the digest of an uninterrupted
one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarm.agent.actions import Action, ActionKind
from swarm.infra.textfiles import FileFormatError, read_json_object
from swarm.measures import names
from swarm.runtime.airstats import ChannelTally
from swarm.runtime.base import HostCounters
from swarm.runtime.run import ResolvedRun
from swarm.simulation import RunRecord

#: the run's counts kept in the ``resume`` object: every host count's total (swarm.measures)
_COUNTERS = names("host")

def record_to_json(rec: RunRecord, key: str) -> dict[str, Any]:
    """The ``resume`` object of an interrupted run's ``result.json``."""
    return {"setting_key": key,
            "commits": [[e, a, int(act.kind), act.point] for e, a, act in rec.commits],
            "commit_delay_min": list(rec.commit_delay_min),
            "agent_wall_s": list(rec.agent_wall_s),
            "agent_critical_s": list(rec.agent_critical_s),
            "counters": {k: getattr(rec.totals, k) for k in _COUNTERS},
            "channel": rec.channel.to_wire(), "channel_epochs": rec.channel_epochs}


def _channel_epoch(e: Any) -> dict[str, Any]:
    """One epoch's links and collisions from a resume record, checked."""
    if not isinstance(e, dict) or not isinstance(e.get("epoch"), int):
        raise ValueError("a channel epoch is not a map with its epoch")
    t = ChannelTally.from_wire({**ChannelTally().to_wire(), "links": e.get("links"),
                                "collisions": e.get("collisions")})
    return {"epoch": e["epoch"], **t.epoch_links()}


def load_interrupted(path: Path, run: ResolvedRun) -> RunRecord | None:
    """The record to continue from ``path`` (a ``result.json``), or None when the run
    there is complete. Refuses (ValueError naming the file) a document that is not an
    interrupted run of this setting."""
    try:
        doc = read_json_object(path, what="result document")
    except FileFormatError as err:
        raise ValueError(f"{err}: cannot resume from it") from None
    if "status" not in doc:
        raise ValueError(f"{path}: not a result document with a status (written by an "
                         f"older version?): cannot resume from it")
    if doc["status"] == "complete":
        if doc.get("setting_key") not in (None, run.setting_key):  # (None: an older result)
            raise ValueError(f"{path}: the complete run there is another setting (scenario, "
                             f"algorithm, seed, parameters, radio or mission differ): "
                             f"nothing to resume; run with the same options, or another "
                             f"--out")
        return None
    res = doc.get("resume")
    epochs = doc.get("epochs")
    if doc["status"] != "interrupted" or not isinstance(res, dict) or not isinstance(epochs,
                                                                                      list):
        raise ValueError(f"{path}: status {doc['status']!r} without a resume record: "
                         f"cannot resume from it")
    if res.get("setting_key") != run.setting_key:
        raise ValueError(f"{path}: the interrupted run there is another setting (scenario, "
                         f"algorithm, seed, parameters, radio or mission differ): run with "
                         f"the same options, or another --out")
    try:
        rec = RunRecord(epochs=list(epochs),
                        commits=[(int(e), int(a), Action(ActionKind(int(k)), int(p)))
                                 for e, a, k, p in res["commits"]],
                        agent_wall_s=[float(x) for x in res["agent_wall_s"]],
                        agent_critical_s=[float(x) for x in res["agent_critical_s"]],
                        commit_delay_min=[float(x) for x in res.get("commit_delay_min", [])])
        if rec.commit_delay_min and len(rec.commit_delay_min) != len(rec.commits):
            raise ValueError("commit_delay_min and commits differ in length")
        rec.totals = HostCounters(**{k: int(res["counters"][k]) for k in _COUNTERS})
        rec.channel = ChannelTally.from_wire(res["channel"])
        rec.channel_epochs = [_channel_epoch(e) for e in res.get("channel_epochs", [])]
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: damaged resume record ({type(err).__name__}: {err})") from None
    return rec
