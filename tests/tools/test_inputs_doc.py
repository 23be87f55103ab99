"""docs/inputs.md's radio example runs as written, `swarm schema radio` describes every
field, and a mistake in a radio file is one line naming the file and the field."""

from __future__ import annotations

import json
import re
from pathlib import Path

from tests.helpers import REPO_ROOT, swarm_here

ROOT = REPO_ROOT


def _example() -> dict[str, object]:
    blocks = re.findall(r"```json[^\n]*\n(.*?)```", (ROOT / "docs" / "inputs.md").read_text(), re.S)
    assert len(blocks) == 1
    doc: dict[str, object] = json.loads(blocks[0])
    return doc


def test_the_radio_schema_describes_every_field() -> None:
    from tools.commands.schema import radio_schema

    schema = radio_schema()
    props = [p for node in (schema, *schema["$defs"].values())
             for p in node["properties"].values()]
    assert props and all(p.get("description") for p in props)
    assert set(_example()) <= set(schema["properties"])


def test_the_docs_radio_file_runs_and_a_bad_field_is_named(tmp_path: Path) -> None:
    radio = tmp_path / "radio.json"
    radio.write_text(json.dumps(_example()))
    p = swarm_here("run", "random_10", "--radio", str(radio), "--transport", "memory",
                   "--limit-time", "40", "--quiet", "--out", str(tmp_path / "o"))
    assert p.returncode == 0, p.stderr
    used = json.loads((tmp_path / "o" / "result.json").read_text())["params"]["radio"]
    assert used["loss"] == 0.05 and used["failures"][0]["agent"] == 7
    bad = {**_example(), "partitions": [{"from_epoch": 3, "to_epoch": 3, "agents": [1]}]}
    radio.write_text(json.dumps(bad))
    p = swarm_here("run", "random_10", "--radio", str(radio), "--transport", "memory",
                   "--out", str(tmp_path / "o2"))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip() == (f"swarm: error: --radio {radio}: partitions.0: "
                                f"to_epoch (3) must exceed from_epoch (3) (swarm schema radio "
                                f"gives every field)")
