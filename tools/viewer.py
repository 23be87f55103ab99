"""The replay page: one self-contained HTML file that plays a finished run.

Everything the page needs (the run's data, its script and style) is inside the file:
no network at view time. The data come from the run folder's ``result.json``,
``trajectory.csv`` and ``scenario.json``; the page (``tools/templates/replay.html``)
draws agents by kind epoch by epoch, task points open and done, charge points,
radio ranges (on hover, or all with a toggle), each epoch's negotiation figures and
the completion curve, with play / pause / step and a time slider. ``#epoch=N`` in
the URL opens it at decision epoch ``N`` (0-based); ``#t=MIN`` at a time.
"""

from __future__ import annotations

import csv
import json
from importlib import resources
from pathlib import Path
from typing import Any

from scenarios.model import ScenarioError
from swarm.atomic import atomic_write_text
from tools.results import STATUS_NAMES
from tools.runfolder import check_run_folder

PLACEHOLDER = "/*__SWARM_REPLAY_DATA__*/"
STATUSES = list(STATUS_NAMES.values())


def _need(folder: Path, name: str) -> Path:
    path = folder / name
    if not path.is_file():
        if (folder / "runs.csv").is_file():
            raise ScenarioError(f"{folder} is a compare/experiment folder; view one run's folder "
                                f"(one of {folder / 'runs'}/.../seed0)")
        raise ScenarioError(f"{folder}: no {name} (not the folder of a finished `swarm run`)")
    return path


def _json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ScenarioError(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None
    if not isinstance(doc, dict):
        raise ScenarioError(f"{path}: expected a JSON object")
    return doc


def replay_data(folder: Path) -> dict[str, Any]:
    """The page's data from a run folder (compact: one frame of agent states per time)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ScenarioError(f"{folder}: no such folder")
    result = _json(_need(folder, "result.json"))
    scen = _json(_need(folder, "scenario.json"))
    check_run_folder(folder)  # one run, whole: not a mix of two, nor a file cut short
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
                       round(float(r["energy"]), 3), r["online"] in ("1", "true"), st]
            except (KeyError, ValueError) as err:
                raise ScenarioError(f"{folder / 'trajectory.csv'}: line {f.tell()}: "
                                    f"unreadable row ({err})") from None
            frames.setdefault(t, [[0.0, 0.0, 0.0, False, 0] for _ in agents])[k] = row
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
                 "interval": result["params"]["interval"]},
        "area": {"w": scen["width"], "h": scen["height"]},
        "tasks": [[t["id"], t["x"], t["y"], t.get("weight", 1.0)] for t in scen["tasks"]],
        "charges": [[c["id"], c["x"], c["y"]] for c in scen["charges"]],
        "completions": completions,
        "agents": agents,
        "statuses": STATUSES,
        "times": times,
        "frames": [frames[t] for t in times],
        "epochs": [{k: e[k] for k in ("epoch", "t_min", "rounds", "agents", "frames_sent",
                                      "frames_delivered", "wall_s", "tasks_done")}
                   for e in result["epochs"]],
    }


def render(data: dict[str, Any]) -> str:
    """The page with ``data`` embedded (``</`` escaped so the data cannot end the script)."""
    template = (resources.files("tools") / "templates" / "replay.html").read_text("utf-8")
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    return template.replace(PLACEHOLDER, payload)


def write_viewer(folder: Path, out: Path) -> Path:
    """Write the replay page of the run in ``folder`` to ``out``."""
    return atomic_write_text(Path(out), render(replay_data(folder)))
