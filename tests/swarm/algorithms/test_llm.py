"""The ``llm`` row against a real local HTTP server process (tests/llm_server.py) that
speaks OpenAI chat completions with ``json_schema`` structured output, with a scripted
policy behind it (a seeded choice among the schema's enum): the answers committed are the
server's; every fault mode is counted by kind, the run finishes and nothing is traced
back; the API key never reaches a file the run writes; the whole conformance kit passes;
and with the response cache the same digest comes in memory and over Zenoh between
processes, with no server at all."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from swarm import figures
from swarm.agent.actions import ActionKind
from swarm.agent.registry import AlgorithmError, make_params
from swarm.algorithms import get_algorithm
from swarm.algorithms.llm import (
    DEFAULT_TEMPLATE,
    Llm,
    LlmParams,
    ask,
    cache_key,
    check_template,
    schema_of,
)
from swarm.runtime.backplane import BackplaneError, HostReport
from swarm.runtime.base import HostCounters
from swarm.simulation import RunConfig, simulate_in_memory
from swarm.testing import check_algorithm
from tests.helpers import REPO_ROOT, SWARM, free_port, host_spec, swarm_here, world_of
from tests.llm_server import Scripted

if importlib.util.find_spec("openai") is None:  # (found, not imported: 0.9 s per collection)
    pytest.skip("the llm extra (openai) is not installed", allow_module_level=True)

ROOT = REPO_ROOT
SECRET = "sk-scripted-7f3a9c1e5b2d4f60-never-in-a-file"
#: a small run: random_10, seed 2, 30 minutes (11 decisions that ask the model)
SMALL = ["random_10", "--seed", "2", "--limit-time", "30"]
#: the critical path without the CPU and with a fixed link hop (as the equivalence tests)
CAUSAL = ["--agent-cpu-scale", "0", "--hop-us", "50"]


@pytest.fixture
def server(tmp_path: Path) -> Iterator[Scripted]:
    s = Scripted(tmp_path, "--seed", "0")
    yield s
    s.stop()


def _cli(args: list[str], key: str = SECRET) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "OPENAI_API_KEY": key}
    return subprocess.run([*SWARM, *args], cwd=ROOT, capture_output=True, text=True,
                          env=env, timeout=600)


def _params(url: str, **kw: Any) -> list[str]:
    vals = {"endpoint": url, "model": "scripted", "retries": 0, "backoff_s": 0.01,
            "timeout_s": 10.0, **kw}
    return [a for k, v in vals.items() for a in ("--param", f"{k}={v}")]


def _run_cli(out: Path, url: str, *extra: str, code: int = 0, **kw: Any) -> dict[str, Any]:
    p = _cli(["run", *SMALL, "--algo", "llm", "--transport", "memory", "--quiet",
              "--out", str(out), *_params(url, **kw), *extra])
    assert p.returncode == code, p.stderr
    assert "Traceback" not in p.stderr + p.stdout
    if code == 3:  # every answer failed: a failed run, said in one line, its files kept
        assert re.search(r"error: llm: all \d+ answers invalid or missing", p.stderr), p.stderr
    result: dict[str, Any] = json.loads((out / "result.json").read_text())
    return result


# ------------------------------------------------------------------ answers
@pytest.mark.slow  # a scripted HTTP server process
def test_a_run_completes_and_its_answers_are_the_servers(server: Scripted) -> None:
    params = make_params(Llm, {"endpoint": server.url, "model": "scripted", "retries": 0})
    setup = world_of("random_1", 0)
    _world, rec = simulate_in_memory(setup, host_spec(Llm, 0, params=params, setup=setup),
                                     RunConfig(limit_time=40.0))
    asked = server.requests()
    assert len(asked) > 20
    answer = {}
    for r in asked:
        m = re.search(r"You are agent (\d+), a \w+, at epoch (\d+)", r["user"])
        assert m is not None, r["user"][:200]
        answer[(int(m.group(2)), int(m.group(1)))] = r["answer"]
        assert r["answer"] in r["enum"] and "stay" in r["enum"] and r["fault"] == "none"
    committed = {(e, a): act for e, a, act in rec.commits}
    for key, label in answer.items():
        assert committed[key].label() == label, key  # the server's answer, committed
    moved = [a for a in committed.values() if a.kind != ActionKind.STAY]
    assert moved, "the scripted policy moved nobody: the test would prove nothing"
    llm = figures.summary(rec.figures)["llm"]
    assert llm["requests"] == len(asked) and llm["invalid"] == {}
    assert llm["tokens"] > 0 and 0 < llm["answer_s_p50"] <= llm["answer_s_p99"]
    assert rec.agent_errors == 0


@pytest.mark.slow  # a scripted HTTP server process
def test_answer_time_is_on_the_critical_path_and_requests_overlap(tmp_path: Path) -> None:
    slow = Scripted(tmp_path, "--delay-ms", "150")
    try:
        r = _run_cli(tmp_path / "out", slow.url, "--agent-cpu-scale", "0")
        asked = slow.requests()
    finally:
        slow.stop()
    # the requests of a phase go out together: some came in while another was held
    events = sorted([(q["t_in"], 1) for q in asked] + [(q["t_out"], -1) for q in asked])
    in_flight = [sum(d for _, d in events[:k + 1]) for k in range(len(events))]
    assert max(in_flight) >= 2
    llm = r["decision"]["llm"]
    assert llm["answer_s_p50"] >= 0.15
    for e in r["epochs"]:
        if e.get("llm"):
            # CPU left out: one model answer per agent, and the answers overlap
            assert e["llm"]["answer_s_p99"] <= e["critical_s"] < 3 * e["llm"]["answer_s_p99"]
    epochs = [e for e in r["epochs"] if e.get("llm")]
    assert sum(e["llm"]["requests"] for e in epochs) == llm["requests"] == len(asked) > 3


@pytest.mark.slow  # a scripted HTTP server process
def test_rounds_1_shows_the_neighbours_proposals_before_the_second_answer(
        server: Scripted, tmp_path: Path) -> None:
    r = _run_cli(tmp_path / "out", server.url, "--scenario-seed", "0", rounds=1)
    asked = server.requests()
    assert r["decision"]["rounds_max"] == 1 and r["agent_errors"] == 0
    assert r["decision"]["llm"]["requests"] == len(asked)
    assert any("first proposals" in q["user"] for q in asked)


@pytest.mark.slow  # a scripted HTTP server process
def test_a_replaced_prompt_template_is_what_the_server_gets(server: Scripted,
                                                            tmp_path: Path) -> None:
    tpl = tmp_path / "mine.txt"
    tpl.write_text("Agent $id ($kind) may do: $action_ids. Pick one.\n")
    _run_cli(tmp_path / "out", server.url, prompt=tpl)
    users = [q["user"] for q in server.requests()]
    assert users and all(re.fullmatch(r"Agent \d+ \((UAV|worker|vehicle)\) may do: stay(, "
                                      r"(task|charge):\d+)+\. Pick one\.", u) for u in users)


# ------------------------------------------------------------------- faults
FAULTS = {"bad_json": "bad_json", "out_of_set": "out_of_set", "http_500": "http_error",
          "slow": "timeout", "drop": "connection", "bad_body": "bad_response",
          "drip": "timeout"}


@pytest.mark.slow  # a scripted HTTP server process
@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_each_fault_is_counted_by_kind_and_the_run_finishes(fault: str, tmp_path: Path) -> None:
    s = Scripted(tmp_path, "--fault", fault, "--slow-s", "3")
    try:
        r = _run_cli(tmp_path / "out", s.url, timeout_s=0.4, retries=1, fallback="stay",
                     code=3)  # every answer failed: the run failed
    finally:
        s.stop()
    llm = r["decision"]["llm"]
    assert llm["invalid"] == {FAULTS[fault]: llm["requests"]} and llm["requests"] > 3
    retried = fault in ("http_500", "slow", "drop", "drip")  # worth a retry; bad answers not
    assert llm.get("retries", 0) == (llm["requests"] if retried else 0)
    assert len(s.requests()) == llm["requests"] * (2 if retried else 1)
    assert r["mean_moving_distance_km"] == 0.0  # fallback=stay: everyone stayed
    assert r["agent_errors"] == 0 and r["invalid_commits"] == 0


@pytest.mark.slow  # waits out the connection attempts of a whole run
def test_no_server_at_all_is_counted_and_falls_back_to_the_nearest_point(tmp_path: Path) -> None:
    r = _run_cli(tmp_path / "out", f"http://127.0.0.1:{free_port()}/v1", retries=2, code=3)
    llm = r["decision"]["llm"]
    assert llm["invalid"] == {"connection": llm["requests"]} and llm["requests"] > 3
    assert llm["retries"] == 2 * llm["requests"]
    assert r["mean_moving_distance_km"] > 0  # fallback=nearest (the default) moved them
    assert r["agent_errors"] == 0 and r["invalid_commits"] == 0


@pytest.mark.slow  # a scripted HTTP server process
def test_a_mix_of_faults_is_counted_and_the_rest_committed(tmp_path: Path) -> None:
    s = Scripted(tmp_path, "--fault", "out_of_set", "--fault-rate", "0.5")
    try:
        r = _run_cli(tmp_path / "out", s.url, "--scenario-seed", "0")
        faults = sum(q["fault"] != "none" for q in s.requests())
    finally:
        s.stop()
    llm = r["decision"]["llm"]
    assert 0 < llm["invalid"]["out_of_set"] == faults < llm["requests"]


# --------------------------------------------------------------------- the key
@pytest.mark.slow  # a scripted HTTP server process
def test_the_key_is_sent_but_never_written(tmp_path: Path) -> None:
    s = Scripted(tmp_path, "--key-env", "SCRIPTED_KEY", env={"SCRIPTED_KEY": SECRET})
    try:
        out, cache = tmp_path / "out", tmp_path / "cache"
        p = _cli(["run", *SMALL, "--algo", "llm", "--transport", "memory", "--out", str(out),
                  *_params(s.url, cache=cache)])
        assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    finally:
        s.stop()
    r = json.loads((out / "result.json").read_text())
    assert r["decision"]["llm"]["invalid"] == {} and r["decision"]["llm"]["requests"] > 3
    assert r["params"]["algorithm"]["api_key_env"] == "OPENAI_API_KEY"
    written = [f for d in (out, cache) for f in d.rglob("*") if f.is_file()]
    assert any(f.suffix == ".json" and f.parent.parent == cache for f in written)
    for f in written:
        assert SECRET.encode() not in f.read_bytes(), f
    assert SECRET not in p.stdout + p.stderr


@pytest.mark.slow  # a scripted HTTP server process
def test_a_wrong_key_is_an_http_error(tmp_path: Path) -> None:
    s = Scripted(tmp_path, "--key-env", "SCRIPTED_KEY", env={"SCRIPTED_KEY": SECRET})
    try:
        p = _cli(["run", *SMALL, "--algo", "llm", "--transport", "memory", "--quiet", "--out",
                  str(tmp_path / "out"), *_params(s.url)], key="sk-wrong")
    finally:
        s.stop()
    # every answer failed: a failed run (exit 3, as when agents raise), its files kept
    assert p.returncode == 3 and "Traceback" not in p.stderr, p.stderr
    assert "error: llm: all" in p.stderr
    llm = json.loads((tmp_path / "out" / "result.json").read_text())["decision"]["llm"]
    assert llm["invalid"] == {"http_error": llm["requests"]}


# ------------------------------------------------------------------- the kit
@pytest.mark.slow  # a scripted HTTP server process
def test_the_whole_conformance_kit_passes_against_the_scripted_server(server: Scripted) -> None:
    check_algorithm("llm", params={"endpoint": server.url, "model": "scripted"})


# ------------------------------------------------------------------- cache
@pytest.mark.slow  # a scripted HTTP server process
@pytest.mark.parametrize("rounds", [0, 1])
def test_same_digest_in_memory_and_over_zenoh_with_two_processes_from_the_cache(
        rounds: int, tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    s = Scripted(tmp_path, "--delay-ms", "5")
    try:
        first = _run_cli(tmp_path / "first", s.url, "--scenario-seed", "0",
                         *CAUSAL, cache=cache, rounds=rounds)
    finally:
        s.stop()  # from here on there is no server: every answer comes from the cache
    runs = {"memory": _run_cli(tmp_path / "mem", s.url, "--scenario-seed", "0",
                               *CAUSAL, cache=cache, rounds=rounds),
            "zenoh": _run_cli(tmp_path / "zen", s.url, "--scenario-seed", "0",
                              *CAUSAL, "--transport", "zenoh", "--processes", "2",
                              cache=cache, rounds=rounds)}
    n = first["decision"]["llm"]["requests"]
    assert n > 3 and "cache_hits" not in first["decision"]["llm"]
    for name, r in runs.items():
        assert r["schedule_digest"] == first["schedule_digest"], name
        assert r["decision"]["llm"]["cache_hits"] == r["decision"]["llm"]["requests"] == n
        assert r["decision"]["llm"]["answer_s_p50"] == first["decision"]["llm"]["answer_s_p50"]
        assert r["phase_timeouts"] == 0 and r["agent_errors"] == 0
    # CPU left out, a fixed hop, the answer times replayed: the same critical path, epoch
    # by epoch
    assert ([e["critical_s"] for e in runs["zenoh"]["epochs"]]
            == [e["critical_s"] for e in runs["memory"]["epochs"]])


@pytest.mark.slow  # a scripted HTTP server process
def test_a_cache_entry_is_one_atomic_file_and_a_broken_one_is_asked_again(
        server: Scripted, tmp_path: Path) -> None:
    p = LlmParams(endpoint=server.url, model="scripted", cache=str(tmp_path / "c"))
    msgs, schema = [{"role": "user", "content": "pick"}], schema_of(["stay", "task:1"])
    first = ask(p, msgs, schema)
    assert first.failure is None and not first.cached
    files = [f for f in (tmp_path / "c").rglob("*") if f.is_file()]
    key = cache_key("scripted", msgs, schema)
    assert [f.name for f in files] == [f"{key}.json"]  # no temporary file left behind
    again = ask(p, msgs, schema)
    assert again.cached and again.content == first.content
    assert again.answer_s == first.answer_s and again.tokens == first.tokens
    files[0].write_text("{not json")
    fresh = ask(p, msgs, schema)  # a broken entry is ignored (a warning), asked, rewritten
    assert not fresh.cached and fresh.content == first.content
    assert ask(p, msgs, schema).cached
    assert len(server.requests()) == 2


# ------------------------------------------------------------ bad settings
@pytest.mark.parametrize(("values", "says"), [
    ({"endpoint": "127.0.0.1:8000"}, "http:// or https://"),
    ({"prompt": "/nonexistent/prompt.txt"}, "cannot read the prompt template"),
    ({"api_key_env": "sk-abc"}, "api_key_env"),
    ({"rounds": 2}, "rounds"),
    ({"fallback": "random"}, "fallback"),
    ({"api_key": "sk-abc"}, "no parameter 'api_key'"),
])
def test_bad_parameters_are_one_line_errors(values: dict[str, Any], says: str) -> None:
    with pytest.raises(AlgorithmError, match=re.escape(says)):
        make_params(get_algorithm("llm"), values)


def test_a_template_with_an_unknown_placeholder_is_refused(tmp_path: Path) -> None:
    tpl = tmp_path / "t.txt"
    tpl.write_text("I am $id and $nonsense\n")
    p = swarm_here("run", *SMALL, "--algo", "llm", "--out", str(tmp_path / "o"),
                   "--param", f"prompt={tpl}")
    assert p.returncode != 0 and "Traceback" not in p.stderr
    assert "unknown placeholder(s) nonsense" in p.stderr
    check_template(DEFAULT_TEMPLATE)  # the shipped one uses known placeholders only
    assert LlmParams().prompt is None


def test_host_reports_carry_figures_and_refuse_bad_ones() -> None:
    fig = {"llm": {"requests": 2, "invalid": {"timeout": 1}, "answer_s": [0.1, 0.3]}}
    rep = HostReport("h1", 3, 2, HostCounters(), 0, 0, 0.0, fig)
    assert HostReport.from_wire(rep.to_wire()).figures == fig
    assert HostReport.from_wire(HostReport("h1", 3, 2, HostCounters(), 0, 0).to_wire()).figures == {}
    for bad in ({"llm": {"answer_s": [float("nan")]}}, {"llm": "x"}, {"": 1},
                {"a": {"b": {"c": {"d": {"e": 1}}}}}):
        with pytest.raises(BackplaneError):
            HostReport.from_wire(HostReport("h1", 3, 2, HostCounters(), 0, 0, 0.0,
                                            bad).to_wire())
    merged = figures.merge(figures.merge({}, fig), fig)
    assert figures.summary(merged) == {"llm": {"requests": 4, "invalid": {"timeout": 2},
                                               "answer_s_p50": pytest.approx(0.2),
                                               "answer_s_p99": pytest.approx(0.3)}}


def test_docs_show_the_shipped_template_as_it_is() -> None:
    doc = (ROOT / "docs" / "llm.md").read_text()
    block = doc.split("The shipped template:\n\n```text\n", 1)[1].split("```", 1)[0]
    assert block == DEFAULT_TEMPLATE
