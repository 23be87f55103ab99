"""One name per figure: the registry (swarm.measures) is what the code and the result
files use, everywhere."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

from swarm.measures import BY_NAME, MEASURES, host_counts, names
from swarm.runtime.base import HostCounters
from tools.commands.cli import main
from tools.outputs.result_schema import EpochRow, Frames
from tools.runs.compare import RUN_COLUMNS


def test_the_host_counters_are_the_registrys_host_counts_in_order() -> None:
    assert tuple(f.name for f in fields(HostCounters)) == host_counts()


def test_every_name_is_unique_and_every_count_of_frames_says_so() -> None:
    assert len(BY_NAME) == len(MEASURES)
    for m in MEASURES:
        assert m.meaning and m.unit, m.name
        if m.unit == "frames" and m.source == "host":
            assert m.name.startswith("frames_"), m.name


def test_the_schema_and_the_csv_columns_come_from_the_registry() -> None:
    epoch_fields = set(EpochRow.model_fields)
    assert set(names("host", epoch=True)) <= epoch_fields
    assert set(Frames.model_fields) == set(names("host", total=True))
    for n in names("host", total=True):
        assert Frames.model_fields[n].description == BY_NAME[n].description
    assert set(names(csv=True)) <= set(RUN_COLUMNS)


def test_a_run_writes_every_count_under_its_one_name(tmp_path: Path) -> None:
    out = tmp_path / "r"
    assert main(["run", "random_10", "--transport", "memory", "--limit-time", "15",
                 "--quiet", "--out", str(out)]) == 0
    doc = json.loads((out / "result.json").read_text())
    assert set(doc["frames"]) == set(names("host", total=True))
    for e in doc["epochs"]:
        assert set(names("host", epoch=True)) <= set(e)
    text = (out / "result.json").read_text()
    for old in ("wire_frames", "unheard_frames", '"unheard"', '"bytes"', '"timeouts"'):
        assert old not in text, old
