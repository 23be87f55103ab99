"""Inputs read as their schemas say: ids are integers, strictly, in a scenario's radio and
a radio file alike; a radio failure's epochs are ordered like a partition's; `swarm
schema radio` and `swarm schema scenario` accept exactly what the readers accept (checked
with a JSON Schema validator, value by value); a file in another encoding, a CSV quote
that never closes and a scenario nested too deeply are each one line naming the file;
the 65th radio partition counts like the first; a new key file is never readable by
others, not even for the moment it is staged."""

from __future__ import annotations

import copy
import json
import os
import stat
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from scenarios.generate import generate
from scenarios.model import ScenarioError, json_schema, parse_scenario
from swarm.radio import RadioConfig, make_radio
from swarm.radio.model import Partition, partition_groups
from tests.helpers import swarm_here
from tools.commands.schema import radio_schema

jsonschema = pytest.importorskip("jsonschema")

COERCED = ["1000", 1000.0, True, "7"]


def _scenario() -> dict[str, Any]:
    return json.loads(generate("random_10", 0).model_dump_json())


# ------------------------------------------------------------------ ids, strictly
@pytest.mark.parametrize("bad", COERCED)
@pytest.mark.parametrize("where", ["partition", "failure"])
def test_radio_ids_are_integers_strictly_in_a_scenario_and_a_radio_file(
        bad: Any, where: str, tmp_path: Path) -> None:
    radio = ({"partitions": [{"from_epoch": 0, "to_epoch": 2, "agents": [1, bad]}]}
             if where == "partition" else
             {"failures": [{"agent": bad, "from_epoch": 0, "to_epoch": 2}]})
    doc = _scenario() | {"radio": radio}
    with pytest.raises(ScenarioError, match="must be an integer, not a"):
        parse_scenario(doc, "s.json")
    f = tmp_path / "radio.json"
    f.write_text(json.dumps(radio))
    p = swarm_here("run", "random_10", "--transport", "memory", "--quiet", "--radio", str(f),
                   "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert f"--radio {f}: " in p.stderr and "must be an integer, not a" in p.stderr


@pytest.mark.parametrize(("lo", "hi"), [(3, 1), (2, 2)])
def test_a_radio_failure_ends_after_it_begins_like_a_partition(lo: int, hi: int) -> None:
    for radio in ({"failures": [{"agent": 1, "from_epoch": lo, "to_epoch": hi}]},
                  {"partitions": [{"from_epoch": lo, "to_epoch": hi, "agents": [1]}]}):
        with pytest.raises(ValidationError, match=rf"to_epoch \({hi}\) must exceed "
                                                  rf"from_epoch \({lo}\)"):
            RadioConfig.model_validate(radio)


# ------------------------------------------------------------------ schema == reader
def _accepts_radio(doc: Any) -> bool:
    try:
        RadioConfig.model_validate(doc)
        return True
    except (ValidationError, ValueError):
        return False


RADIO_CASES: list[Any] = [
    {}, {"loss": 0.5}, {"loss": "0.5"}, {"loss": True}, {"loss": 1.5}, {"loss": -0.1},
    {"latency_ms": 1e300}, {"latency_ms": 60_000}, {"latency_ms": 60_000.5}, {"jitter_ms": "1"},
    {"range_rule": "min"}, {"range_rule": "max"}, {"extra": 1},
    {"failures": [{"agent": 2**31, "from_epoch": 0, "to_epoch": 1}]},
    {"failures": [{"agent": 2**31 - 1, "from_epoch": 0, "to_epoch": 1}]},
    {"failures": [{"agent": -1, "from_epoch": 0, "to_epoch": 1}]},
    {"failures": [{"agent": 1, "from_epoch": 0}]},
    {"partitions": [{"from_epoch": 0, "to_epoch": 1, "region": [0, 0, 1]}]},
    {"partitions": [{"from_epoch": 0, "to_epoch": 1, "region": [0, 0, 1, 1e9]}]},
    {"partitions": [{"from_epoch": 0, "to_epoch": 1, "region": [0, 0, 1, 1]}]},
    {"partitions": [{"from_epoch": 0, "to_epoch": 1, "region": [0, 0, 1, "1"]}]},
    {"partitions": [{"from_epoch": 0, "to_epoch": 1, "agents": [1, 2]}]},
    {"partitions": [{"from_epoch": 0, "to_epoch": 1, "agents": [1], "region": [0, 0, 1, 1]}]},
    {"partitions": [{"from_epoch": 0, "to_epoch": 1}]},
    {"partitions": [{"from_epoch": 0, "to_epoch": 1, "agents": None,
                     "region": [0, 0, 1, 1]}]},
    *({"failures": [{"agent": v, "from_epoch": 0, "to_epoch": 1}]} for v in COERCED
      if not isinstance(v, float)),
]
#: what only the reader can check, documented in the schema's descriptions and accepted
#: by the schema alone: a relation between two fields, and an integer written as a
#: float (JSON Schema's "integer" admits 7.0; the reader, as documented, does not)
CROSS_FIELD = [{"failures": [{"agent": 1, "from_epoch": 3, "to_epoch": 1}]},
               {"partitions": [{"from_epoch": 2, "to_epoch": 2, "agents": [1]}]},
               {"failures": [{"agent": 1000.0, "from_epoch": 0, "to_epoch": 1}]},
               {"partitions": [{"from_epoch": 0.0, "to_epoch": 1, "agents": [1]}]}]


@pytest.mark.parametrize("doc", RADIO_CASES, ids=lambda d: json.dumps(d)[:60])
def test_swarm_schema_radio_accepts_exactly_what_the_reader_accepts(doc: Any) -> None:
    schema = radio_schema()
    by_schema = jsonschema.Draft202012Validator(schema).is_valid(doc)
    assert by_schema == _accepts_radio(doc), (doc, by_schema)


def test_the_relations_only_the_reader_checks_are_in_the_schemas_words() -> None:
    schema = radio_schema()
    text = json.dumps(schema)
    assert "greater than from_epoch" in text and "7, not 7.0" in text
    for doc in CROSS_FIELD:
        assert jsonschema.Draft202012Validator(schema).is_valid(doc)
        assert not _accepts_radio(doc)


def _scenario_cases() -> list[tuple[str, Any]]:
    base = _scenario()
    cases: list[tuple[str, Any]] = [("as generated", base)]

    def edit(name: str, path: tuple[Any, ...], value: Any) -> None:
        doc = copy.deepcopy(base)
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
        cases.append((name, doc))

    for v in COERCED:
        if not isinstance(v, float):  # (7.0: JSON Schema's integer, refused by the reader)
            edit(f"uav id {v!r}", ("uavs", 0, "id"), v)
            edit(f"task id {v!r}", ("tasks", 0, "id"), v)
    edit("x as a string", ("uavs", 0, "x"), "1.5")
    edit("speed as a boolean", ("workers", 0, "speed"), True)
    edit("width as a string", ("width",), "30")
    edit("radius huge", ("uavs", 0, "radius"), 1e308)
    edit("weight zero", ("tasks", 0, "weight"), 0)
    edit("id too large", ("charges", 0, "id"), 2**31)
    edit("radio loss as a string", ("radio",), {"loss": "0.1"})
    edit("radio id as a string", ("radio",), {"failures": [{"agent": "1", "from_epoch": 0,
                                                            "to_epoch": 1}]})
    return cases


@pytest.mark.parametrize(("name", "doc"), _scenario_cases(), ids=lambda v: str(v)[:40])
def test_swarm_schema_scenario_accepts_exactly_what_the_reader_accepts(name: str,
                                                                       doc: Any) -> None:
    by_schema = jsonschema.Draft202012Validator(json_schema()).is_valid(doc)
    try:
        parse_scenario(doc, "s.json")
        by_reader = True
    except ScenarioError:
        by_reader = False
    assert by_schema == by_reader, (name, by_schema, by_reader)


# ------------------------------------------------------------------ files, named
def test_a_utf16_radio_file_is_one_line_naming_it(tmp_path: Path) -> None:
    f = tmp_path / "radio.json"
    f.write_bytes(json.dumps({"loss": 0.1}).encode("utf-16"))
    p = swarm_here("run", "random_10", "--transport", "memory", "--quiet", "--radio", str(f),
                   "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert p.stderr == f"swarm: error: --radio {f}: UTF-16 text; save it as UTF-8\n"


def test_a_csv_quote_that_never_closes_is_one_line_naming_its_line(tmp_path: Path) -> None:
    rows = ["lat,lon,weight"] + [f"{40 + k / 1000:.4f},{-74 - k / 1000:.4f},1"
                                 for k in range(400)]
    rows[4] = '"40.5,-74.0,1'  # 397 rows after it would have been one field
    f = tmp_path / "points.csv"
    f.write_text("\n".join(rows) + "\n")
    p = swarm_here("scenario", "import", str(f), "--out", str(tmp_path / "s.json"))
    assert p.returncode == 2 and not (tmp_path / "s.json").exists(), p.stderr
    assert p.stderr.strip().splitlines()[-1] == (
        f"swarm: error: {f}: line 5: not a well-formed CSV record: a quoted field starts "
        f"here and is never closed (an unmatched \")")


@pytest.mark.parametrize("deep", [65, 950])
def test_a_scenario_nested_too_deeply_is_refused_by_show_and_run_alike(
        deep: int, tmp_path: Path) -> None:
    doc = _scenario()
    meta: Any = 1
    for _ in range(deep):
        meta = {"m": meta}
    doc["meta"] = meta
    f = tmp_path / "deep.json"
    f.write_text(json.dumps(doc))
    for args in (["scenario", "show", str(f)],
                 ["run", str(f), "--transport", "memory", "--quiet", "--out",
                  str(tmp_path / "o")]):
        p = swarm_here(*args)
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
        # (so deep the parser itself may stop first, on a deep stack: as clear)
        assert p.stderr.strip().splitlines()[-1] in (
            f"swarm: error: {f}: meta: JSON nested {deep} deep; at most 64",
            f"swarm: error: {f}: JSON nested too deeply to read"), p.stderr
    doc["meta"] = {"m": {"m": 1}}  # a shallow one is fine
    f.write_text(json.dumps(doc))
    assert swarm_here("scenario", "show", str(f)).returncode == 0


def test_show_prints_a_free_form_meta_with_control_characters_escaped(tmp_path: Path) -> None:
    # meta is anything the file's author wrote: its escape sequences and newlines were
    # printed raw (a repainted terminal, a forged line)
    doc = _scenario()
    doc["meta"] = {"note": "x\x1b[31mRED\x1b[0m\nforged line", "k\x1b[2J": 1,
                   "import": {"a\nb": "c\x07"}, "plain": "São Paulo"}
    f = tmp_path / "meta.json"
    f.write_text(json.dumps(doc))
    p = swarm_here("scenario", "show", str(f))
    assert p.returncode == 0, p.stderr
    assert not any(c in p.stdout for c in "\x1b\x07"), p.stdout
    lines = p.stdout.splitlines()
    assert any(x.split() == ["meta.note", '"x\\u001b[31mRED\\u001b[0m\\nforged', 'line"']
               for x in lines), lines
    assert any(x.startswith('meta."k\\u001b[2J"') for x in lines), lines
    assert any(x.split() == ['meta.import."a\\nb"', '"c\\u0007"'] for x in lines), lines
    assert any(x.split() == ["meta.plain", "São", "Paulo"] for x in lines), lines


# ------------------------------------------------------------------ partitions
@pytest.mark.parametrize("count", [1, 64, 65, 200])
def test_every_partition_counts_however_many_there_are(count: int) -> None:
    """The last of ``count`` partitions cuts agent 0 off from agent 1 (the others cut
    agents 2.. 5 apart): the two no longer hear each other, whatever its position."""
    ids = np.arange(6, dtype=np.int64)
    xy = np.zeros((6, 2))
    parts = [Partition(from_epoch=0, to_epoch=1, agents=(2 + k % 4,)) for k in range(count - 1)]
    parts.append(Partition(from_epoch=0, to_epoch=1, agents=(0,)))
    g = partition_groups(ids, xy, parts, 0)
    assert g[0] != g[1]
    radio = make_radio(RadioConfig(partitions=tuple(parts)), 0)
    radio.begin_epoch(0, ids, xy, np.full(6, 5.0))
    heard = radio.hear(np.array([1]), np.array([0]), phase=0)
    assert heard.lost.tolist() == [True]
    radio.begin_epoch(1, ids, xy, np.full(6, 5.0))  # past every partition: they talk
    assert radio.hear(np.array([1]), np.array([0]), phase=0).lost.tolist() == [False]


# ------------------------------------------------------------------ the key file
def test_a_new_key_file_is_never_readable_by_others(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    from swarm.runtime import security

    staged: list[int] = []
    real_replace = os.replace

    def watch(src: Any, dst: Any) -> None:  # the staged file, the moment it is renamed
        staged.append(stat.S_IMODE(os.stat(src).st_mode))
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", watch)
    old = os.umask(0o000)  # the most permissive umask: still 0600
    try:
        security.key_from_file(tmp_path / "run.key")
    finally:
        os.umask(old)
    assert staged == [0o600]
    assert stat.S_IMODE((tmp_path / "run.key").stat().st_mode) == 0o600
