"""`swarm channel`: the output names users script against, and one-line refusals."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tools.commands.cli import main

SCENE = {"radio": "ns3-80211a",
         "nodes": [{"id": 0, "x_m": 0.0, "y_m": 0.0}, {"id": 1, "x_m": 30.0, "y_m": 0.0},
                   {"id": 2, "x_m": 0.0, "y_m": 30.0, "label": "extra fields are allowed"}],
         "traffic": [{"node": 0, "bytes": 200, "at_s": [1.0, 1.1]},
                     {"node": 1, "bytes": 200, "at_s": [1.0, 1.1]},
                     {"node": 2, "bytes": 500, "poisson_per_s": 150.0, "from_s": 1.0,
                      "to_s": 2.0}],
         "duration_s": 3.0, "seed": 0}


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_run_json_has_the_documented_names(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "scene.json"
    p.write_text(json.dumps(SCENE))
    code, out, _ = _run(["channel", "run", str(p), "--json"], capsys)
    assert code == 0
    doc = json.loads(out)
    assert {"links", "bursts", "collisions", "airtime_fraction"} <= set(doc)
    assert len(doc["links"]) == 6
    assert set(doc["links"][0]) == {"sender", "receiver", "sent", "delivered", "delay_ms_p50",
                                    "delay_ms_p99"}
    assert [b["index"] for b in doc["bursts"]] == [0, 1]
    assert set(doc["bursts"][0]) == {"index", "senders", "delivered_fraction", "completion_ms"}
    # burst 0: nodes 0 and 1 ready at one instant: the post-idle rule, both collide
    assert doc["bursts"][0]["senders"] == 2
    assert doc["bursts"][0]["delivered_fraction"] < 1.0
    assert 0 < doc["airtime_fraction"] < 1
    code, out, _ = _run(["channel", "run", str(p)], capsys)
    assert code == 0 and "sender receiver" in out


def test_link_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["channel", "link", "--radio", "ns3-80211a", "--bytes", "27",
                         "--distance-m", "10:70:20", "--json"], capsys)
    rows = json.loads(out)
    assert code == 0 and [r["distance_m"] for r in rows] == [10.0, 30.0, 50.0, 70.0]
    assert set(rows[0]) == {"distance_m", "delivery_ratio", "rx_dbm", "snr_db"}
    assert rows[0]["delivery_ratio"] == 1.0 and rows[-1]["delivery_ratio"] == 0.0


def test_profiles_and_profile(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["channel", "profiles"], capsys)
    assert code == 0
    assert [ln.split()[0] for ln in out.splitlines()][:2] == ["ideal", "lora-sf12"]
    code, out, _ = _run(["channel", "profile", "wifi"], capsys)
    assert code == 0 and json.loads(out)["name"] == "wifi"


@pytest.mark.parametrize(("doc", "field"), [
    ({"name": "x", "kind": "ofdm", "colour": 1}, "colour"),
    ({"name": "x", "kind": "ofdm", "bandwidth_hz": -20e6}, "bandwidth_hz"),
])
def test_a_bad_profile_is_one_line_and_exit_2(tmp_path: Path, doc: dict[str, object],
                                              field: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "radio.json"
    p.write_text(json.dumps(doc))
    code, _, err = _run(["channel", "link", "--radio", str(p)], capsys)
    assert code == 2
    assert err.count("\n") == 1 and field in err
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(SCENE | {"radio": doc}))
    code, _, err = _run(["channel", "run", str(scene)], capsys)
    assert code == 2 and err.count("\n") == 1 and field in err


def test_a_nan_exponent_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "radio.json"
    p.write_text('{"name": "x", "kind": "ofdm", "path_loss": {"exponent": NaN}}')
    code, _, err = _run(["channel", "link", "--radio", str(p)], capsys)
    assert code == 2 and "path_loss.exponent" in err and err.count("\n") == 1


def test_a_bad_scene_names_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "scene.json"
    bad = dict(SCENE, traffic=[{"node": 9, "bytes": 10, "at_s": [1.0]}])
    p.write_text(json.dumps(bad))
    code, _, err = _run(["channel", "run", str(p)], capsys)
    assert code == 2 and "traffic.0.node: no node has id 9" in err


def test_schema_channel_and_radio(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["schema", "channel"], capsys)
    doc = json.loads(out)
    assert code == 0 and {"scene", "output"} <= set(doc)
    assert "links" in doc["output"]["properties"]
    code, out, _ = _run(["schema", "radio"], capsys)
    radio = json.loads(out)
    prof = radio["$defs"]["RadioProfile"]
    assert "description" in prof["properties"]["tx_power_dbm"]
    assert "PathLoss" in radio["$defs"]
