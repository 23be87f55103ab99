"""The replay page: one self-contained HTML file that plays one finished run, or two
side by side on one timeline.

Everything the page needs (the runs' data, its script and style) is inside the file:
no network at view time. The data come from each run folder's ``result.json``,
``trajectory.csv`` and ``scenario.json``, and its ``negotiation.json`` where there is one
(:mod:`tools.viewer.negotiation`); the page (``tools/viewer/templates/replay.html``) draws agents by
kind epoch by epoch on a zoomable map in km, task points open and done, charge points,
radio ranges (of the selected and hovered agents, or all), each epoch's negotiation
figures (the critical-path decision latency, and the emulator's wall time labelled as
such), who heard whom and what each agent proposed per round, and the completion curve,
with play / pause / step, a speed control and a time slider. ``#epoch=N`` in the URL
opens it at decision epoch ``N`` (0-based, as everywhere on the page and in
``result.json``); ``#t=MIN`` at a time; without either it opens at the first epoch with
agents online. The live view
(:mod:`tools.viewer.live`) serves the same page and pushes epochs into it.
"""

from __future__ import annotations

import csv
import json
import math
from importlib import resources
from pathlib import Path
from typing import Any

from scenarios.model import ScenarioError, load_scenario
from swarm.infra.atomic_files import atomic_write_text
from tools.outputs.result_schema import STATUS_NAMES
from tools.outputs.runfolder import check_labels, check_run_folder, need_folder, read_json_doc
from tools.viewer.negotiation import read_negotiation

PLACEHOLDER = "/*__SWARM_REPLAY_DATA__*/"
STATUSES = list(STATUS_NAMES.values())
#: an epoch's figures on the page (``critical_s``: the decision latency; ``wall_s``: the
#: emulator's wall time, docs/latency.md)
EPOCH_FIELDS = ("epoch", "t_min", "rounds", "phases", "agents", "frames_sent",
                "frames_delivered", "wall_s", "critical_s", "tasks_done")


def _need(folder: Path, name: str) -> Path:
    path = folder / name
    if not path.is_file():
        if (folder / "runs.csv").is_file():
            raise ScenarioError(f"{folder} is a compare/experiment folder; view one run's folder "
                                f"(one of {folder / 'runs'}/.../seed0)")
        raise ScenarioError(f"{folder}: no {name} (not the folder of a finished `swarm run`)")
    return path


def replay_data(folder: Path) -> dict[str, Any]:
    """The page's data from a run folder (compact: one frame of agent states per time).
    Every file it reads is one of the folder's checksummed set, each read only once the
    folder checks (:func:`tools.outputs.runfolder.check_run_folder`)."""
    folder = need_folder(folder)
    _need(folder, "result.json")
    _need(folder, "scenario.json")
    # one run, whole: not a mix of two, nor a file cut short, nor another run's record
    result = check_run_folder(folder)
    scen = load_scenario(folder / "scenario.json").model_dump(mode="json")
    agents: list[dict[str, Any]] = []
    for kind, key in (("uav", "uavs"), ("worker", "workers"), ("vehicle", "vehicles")):
        agents += [{"id": a["id"], "kind": kind, "radius": a["radius"]} for a in scen.get(key, [])]
    agents.sort(key=lambda a: a["id"])
    order = {a["id"]: k for k, a in enumerate(agents)}
    frames: dict[float, list[list[Any]]] = {}
    with _need(folder, "trajectory.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            try:
                t = float(r["t_min"])
                k = order[int(r["agent"])]
                status = r["status"]
                st = int(status) if status.isdigit() else STATUSES.index(status)
                row = [round(float(r["x"]), 4), round(float(r["y"]), 4),
                       round(float(r["energy"]), 3), r["online"] in ("1", "true"), st,
                       r.get("target") or ""]
                if not all(math.isfinite(float(v)) for v in (t, *row[:3])):
                    raise ValueError("a number that is not finite")
            except (KeyError, ValueError, TypeError) as err:
                raise ScenarioError(f"{folder / 'trajectory.csv'}: line {f.tell()}: "
                                    f"unreadable row ({err})") from None
            frames.setdefault(t, [[0.0, 0.0, 0.0, False, 0, ""] for _ in agents])[k] = row
    times = sorted(frames)
    if not times:
        raise ScenarioError(f"{folder / 'trajectory.csv'}: no rows")
    completions = result.get("task_completions")
    if completions is None:  # an older result: which task when is unknown, show them at the end
        end = float(result["params"]["limit_time"])
        completions = [[end, tid] for tid in result.get("tasks_done_ids", [])]
    return {
        "meta": {"algorithm": result["algorithm"], "scenario": result["scenario"],
                 "seed": result["seed"], "completion_rate": result["completion_rate"],
                 "tasks_total": result["tasks_total"],
                 "limit_time": result["params"]["limit_time"],
                 "interval": result["params"]["interval"],
                 "transport": result["params"].get("transport"),
                 "schedule_digest": result.get("schedule_digest")},
        "area": {"w": scen["width"], "h": scen["height"]},
        "tasks": [[t["id"], t["x"], t["y"], t.get("weight", 1.0)] for t in scen["tasks"]],
        "charges": [[c["id"], c["x"], c["y"]] for c in scen["charges"]],
        "completions": completions,
        "agents": agents,
        "statuses": STATUSES,
        "times": times,
        "frames": [frames[t] for t in times],
        "epochs": [{k: e.get(k) for k in EPOCH_FIELDS} for e in result["epochs"]],
        "negotiation": read_negotiation(folder, result),
        "channel": read_channel(folder, result),
    }


def read_channel(folder: Path, result: dict[str, Any]) -> dict[str, Any] | None:
    """The folder's ``channel.json`` (``None`` where a run has none: an older one); a
    clear error if it is not one. ``check_run_folder`` has checked its checksum."""
    from tools.runs.single import CHANNEL_FILE, CHANNEL_FORMAT

    path = folder / CHANNEL_FILE
    if not path.is_file():
        return None
    doc = read_json_doc(path, "channel record")
    if doc.get("format") != CHANNEL_FORMAT or not isinstance(doc.get("epochs"), list):
        raise ScenarioError(f"{path}: not a channel record (format {CHANNEL_FORMAT})")
    if doc.get("schedule_digest") != result.get("schedule_digest"):
        raise ScenarioError(f"{path}: not the run of {folder / 'result.json'} (another digest)")
    return doc


#: what JSON inside a ``<script>`` element must not hold as such: ``<`` and ``>`` (no
#: ``</script>``, ``<!--`` or ``<script`` can then appear, which by the HTML rules end the
#: element or keep it from ending), ``&``, and the two line separators JavaScript reads as
#: line ends; written as JSON's ``\\uXXXX`` escapes, they read back as the same strings
_SCRIPT_ESCAPES = str.maketrans({c: f"\\u{ord(c):04x}" for c in "<>&\u2028\u2029"})


def script_json(doc: Any) -> str:
    """``doc`` as JSON that is safe as the text of a ``<script>`` element: nothing in it
    can end, restart or comment out the element (strict JSON: no NaN or Infinity)."""
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).translate(_SCRIPT_ESCAPES)


def render(runs: list[dict[str, Any]], live: dict[str, Any] | None = None) -> str:
    """The page with the runs' data embedded (:func:`script_json`: no data can end the
    script). ``live``: the live view's settings (where the page listens for epochs)."""
    template = (resources.files("tools.viewer") / "templates" / "replay.html").read_text("utf-8")
    doc: dict[str, Any] = {"runs": runs}
    if live is not None:
        doc["live"] = live
    return template.replace(PLACEHOLDER, script_json(doc))


def write_viewer(folders: Path | list[Path], out: Path, *, negotiation: bool = False,
                 labels: list[str] | None = None) -> Path:
    """Write the replay page of the run in ``folders`` (one folder, or two: side by side)
    to ``out``. ``negotiation``: record the negotiation first where a folder has none
    (:func:`tools.viewer.negotiation.record_negotiation`)."""
    dirs = [Path(folders)] if isinstance(folders, str | Path) else [Path(f) for f in folders]
    if not 1 <= len(dirs) <= 2:
        raise ScenarioError(f"swarm view takes one run folder, or two to compare; got {len(dirs)}")
    check_labels(labels, dirs)
    runs = []
    for k, d in enumerate(dirs):
        if negotiation and d.is_dir() and not (d / "negotiation.json").is_file():
            from tools.viewer.negotiation import record_negotiation

            _need(d, "result.json")
            record_negotiation(d)
        data = replay_data(d)
        data["meta"]["label"] = labels[k] if labels else (d.name if len(dirs) > 1 else None)
        runs.append(data)
    if len(runs) == 2 and runs[0]["area"] != runs[1]["area"]:
        raise ScenarioError(f"{dirs[0]} and {dirs[1]} are runs on areas of different sizes; "
                            f"two runs side by side share one map")
    return atomic_write_text(Path(out), render(runs))
