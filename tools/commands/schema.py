"""`swarm schema`: the JSON Schemas of the files swarm reads and writes."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

#: what each field of a radio document means (the model lives in swarm.radio)
RADIO_FIELDS = {
    "loss": "probability that the radio drops a frame on its way to one receiver, 0..1 "
            "(drawn per sender, receiver, epoch and phase from the run seed)",
    "latency_ms": "emulated radio delay of every frame, milliseconds of wall time",
    "jitter_ms": "extra uniform random delay of a frame, up to this many milliseconds",
    "range_rule": "sender: a frame reaches everyone within the sender's radius; min: within "
                  "the smaller of the two radii (both must reach each other)",
    "partitions": "network splits: during epochs [from_epoch, to_epoch) the agents listed "
                  "(or inside region) hear only each other, the rest only the rest",
    "failures": "radio failures: agent's radio neither sends nor receives during epochs "
                "[from_epoch, to_epoch)",
    "from_epoch": "first epoch it applies to (0-based)",
    "to_epoch": "the epoch it ends before (exclusive; greater than from_epoch)",
    "agents": "agent ids on one side of the split (give agents or region, not both); "
              "integers written as such (7, not 7.0 or \"7\")",
    "region": "[x0, y0, x1, y1] in km: the agents whose true position lies inside",
    "agent": "the agent id whose radio fails: an integer written as such (7, not 7.0 or "
             "\"7\")",
}


def radio_schema() -> dict[str, Any]:
    """The JSON Schema of a radio document (``swarm run --radio FILE.json``, a scenario's
    ``radio``), every field described."""
    from swarm.radio import RadioConfig

    schema = RadioConfig.model_json_schema()

    def describe(node: dict[str, Any]) -> None:
        for name, prop in node.get("properties", {}).items():
            if name in RADIO_FIELDS:
                prop.setdefault("description", RADIO_FIELDS[name])
    describe(schema)
    for sub in schema.get("$defs", {}).values():
        describe(sub)
    from swarm.radio.channel.profiles import profile_schema

    prof = profile_schema()
    schema.setdefault("$defs", {}).update(prof.pop("$defs", {}))
    schema["$defs"]["RadioProfile"] = prof
    schema["$id"] = "swarm-radio-v1"
    schema["title"] = "swarm radio settings"
    schema["description"] = ("Radio settings of a run (swarm run --radio FILE.json; "
                             "--loss, --latency-ms and --jitter-ms override its fields) or "
                             "of a scenario (its radio). Every field may be left out. "
                             "docs/inputs.md has an example. $defs.RadioProfile is a radio "
                             "profile document (swarm channel profile NAME prints one; "
                             "docs/channel.md).")
    return schema


def _result() -> dict[str, Any]:
    from tools.outputs.result_schema import result_schema

    return result_schema()


def _trajectory() -> dict[str, Any]:
    from tools.outputs.result_schema import trajectory_schema

    return trajectory_schema()


def _scenario() -> dict[str, Any]:
    from scenarios.model import json_schema

    return json_schema()


def channel_schema() -> dict[str, Any]:
    """The schemas of ``swarm channel run``'s scene and of its --json output."""
    from swarm.radio.channel.scene import channel_schemas

    return channel_schemas()


#: each schema, built when asked for (the models behind them are imported then)
SCHEMAS = {
    "result": _result,
    "trajectory": _trajectory,
    "scenario": _scenario,
    "radio": radio_schema,
    "channel": channel_schema,
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    s = sub.add_parser("schema", help="print (or write) the JSON Schema of result.json, "
                                      "trajectory.csv, a scenario or a radio file",
                       description="The JSON Schema of a file swarm writes or reads: "
                                   "result.json (versioned by its schema_version field), "
                                   "trajectory.csv's columns and values, the scenario "
                                   "document, or a radio document (--radio FILE.json). "
                                   "docs/inputs.md shows every hand-written input.")
    s.add_argument("what", choices=tuple(SCHEMAS), help="which file's schema")
    s.add_argument("--out", type=Path, default=None, help="file to write (default: print)")
    s.set_defaults(func=_schema)


def _schema(a: argparse.Namespace) -> int:
    from tools.runs.single import emit_text

    doc: dict[str, Any] = SCHEMAS[a.what]()
    emit_text(json.dumps(doc, indent=1) + "\n", a.out)
    return 0
