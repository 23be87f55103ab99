"""The scenario document (validation that names what is wrong) and the Table 1 generator."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from scenarios.generate import GENERATOR_NAMES, TABLE_1, generate
from scenarios.model import ScenarioError, json_schema, load_scenario, parse_scenario, save_scenario


def _doc() -> dict:
    return json.loads(generate("random_10", 1).model_dump_json())


def test_all_27_generators_follow_table_1() -> None:
    assert tuple(f"random_{k}" for k in range(1, 28)) == GENERATOR_NAMES
    for name in GENERATOR_NAMES:
        row, sc = TABLE_1[name], generate(name, 0)
        assert (sc.width, sc.height) == (row.width, row.height)
        assert (len(sc.tasks), len(sc.charges)) == (row.tasks, row.charges)
        assert (len(sc.workers), len(sc.uavs), len(sc.vehicles)) == (row.workers, row.uavs,
                                                                      row.vehicles)
        assert {round(a.downtime - a.uptime, 9) for a in sc.agents} == {row.online_min}
        assert all(0 <= a.uptime <= 240 - row.online_min for a in sc.agents)


def test_ranges_are_drawn_per_task_and_per_vehicle() -> None:
    costs = [t.cost for t in generate("random_21", 0).tasks]
    assert min(costs) >= 3 and max(costs) <= 4 and len(set(costs)) > 10
    rates = [v.charge_rate for v in generate("random_25", 0).vehicles]
    assert min(rates) >= 6 and max(rates) <= 8 and len(set(rates)) > 5
    assert {t.cost for t in generate("random_19", 0).tasks} == {4.0}
    assert {v.charge_rate for v in generate("random_24", 0).vehicles} == {12.0}


def test_the_same_seed_gives_the_same_file_and_another_seed_another(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    save_scenario(generate("random_7", 3), a)
    save_scenario(generate("random_7", 3), b)
    save_scenario(generate("random_7", 4), c)
    assert a.read_bytes() == b.read_bytes() != c.read_bytes()
    assert load_scenario(a) == generate("random_7", 3)


def test_unknown_generator_names_the_valid_ones() -> None:
    with pytest.raises(ScenarioError, match="random_1, random_2"):
        generate("random_99", 0)


@pytest.mark.parametrize(("path", "value", "expect"), [
    (("uavs", 0, "power"), 99.0, r"uavs\[0\]: power \(99.0\) must not exceed full_power"),
    (("workers", 2, "speed"), -1, r"workers\[2\]\.speed: Input should be greater than 0 \(got -1\)"),
    (("vehicles", 0, "downtime"), 0.0, r"vehicles\[0\]: downtime \(0.0\) must be later than uptime"),
    (("tasks", 1, "x"), 500.0, r"tasks\[1\]: position \(500.0, .*\) lies outside the area"),
    (("uavs", 1, "id"), 0, r"uavs\[1\]\.id: 0 is already used by uavs\[0\]"),
    (("tasks", 0, "colour"), "red", r"tasks\[0\]\.colour: Extra inputs are not permitted"),
])
def test_invalid_documents_name_the_field_and_the_value(path: tuple, value: object,
                                                        expect: str) -> None:
    doc = _doc()
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    with pytest.raises(ScenarioError, match=expect):
        parse_scenario(doc, "s.json")


@pytest.mark.parametrize(("name", "code"), [
    ("a\x1b[2Jb", "001B"),  # an escape sequence: it would repaint the terminal
    ("two\nlines", "000A"),  # a newline: it would forge a line of the summary
    ("tab\there", "0009"), ("del\x7f", "007F"), ("c1\x85", "0085"),
    ("evil\u202egnp.exe", "202E"), ("iso\u2066late", "2066"),  # bidirectional overrides
])
def test_a_name_with_a_control_character_is_refused_naming_it(name: str, code: str) -> None:
    with pytest.raises(ScenarioError, match=rf"name: must not hold control characters "
                                            rf"\(found U\+{code}\)"):
        parse_scenario({**_doc(), "name": name}, "s.json")


def test_a_name_is_1_to_200_characters_and_a_long_value_is_not_echoed_whole() -> None:
    for ok in ("x", "a" * 200, "São Paulo – 東京 (réplica) 🚁", "../../etc/passwd"):
        assert parse_scenario({**_doc(), "name": ok}, "s.json").name == ok
    with pytest.raises(ScenarioError, match="name: String should have at least 1 character"):
        parse_scenario({**_doc(), "name": ""}, "s.json")
    with pytest.raises(ScenarioError) as err:
        parse_scenario({**_doc(), "name": "a" * 100_000}, "s.json")
    line = str(err.value).splitlines()[-1]
    assert line.startswith("  name: String should have at most 200 characters (got \"aaa")
    assert line.endswith("... (100,002 characters))") and len(line) < 200


def test_unreadable_and_foreign_files_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{ nope")
    with pytest.raises(ScenarioError, match="not valid JSON at line 1"):
        load_scenario(bad)
    v2 = tmp_path / "v2.json"
    v2.write_text(json.dumps({**_doc(), "schema_version": 2}))
    with pytest.raises(ScenarioError, match="schema_version 2 is not supported"):
        load_scenario(v2)


def test_json_schema_describes_the_document() -> None:
    schema = json_schema()
    assert schema["title"] == "Scenario"
    assert {"uavs", "workers", "vehicles", "tasks", "charges"} <= set(schema["required"])


def test_summary_reports_the_table_1_sizes() -> None:
    s = generate("random_20", 2).summary()
    assert s["tasks"] == 80 and s["agents (workers, uavs, vehicles)"] == (50, 30, 20)
    assert s["task_cost_km"].startswith("[2") and s["online_min"] == "60"


def test_scale_multiplies_agents_and_points_at_the_same_density() -> None:
    from scenarios.generate import generate

    base, big = generate("random_1", 3), generate("random_1", 3, scale=4)
    assert generate("random_1", 3, scale=1) == base
    assert (big.width, big.height) == (60, 60)
    for k in ("uavs", "workers", "vehicles", "tasks", "charges"):
        assert len(getattr(big, k)) == 4 * len(getattr(base, k))
    half = generate("random_1", 3, scale=0.5)
    assert len(half.workers) == 25 and half.width == round(30 * 0.5 ** 0.5)
    assert big.name == "random_1-x4-s3" and big.meta["scale"] == 4
    with pytest.raises(ValueError, match="scale must be in"):
        generate("random_1", 0, scale=-1)
