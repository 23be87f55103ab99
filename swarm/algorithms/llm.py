"""``llm``: an OpenAI-compatible chat model as each agent's decision-maker (docs/llm.md).

The paper's LLM baseline, per agent and with local knowledge only: every free agent
renders its own view and the beacons its neighbours sent as a prompt (a documented,
replaceable template, :data:`DEFAULT_TEMPLATE`), sends it to a chat-completions endpoint
with a ``json_schema`` response format whose ``enum`` is the agent's legal action ids,
validates the answer anyway, and commits it. An answer that is missing or illegal (bad
JSON, an action outside the set, a timeout, an HTTP error, a dropped or refused
connection ...) is counted by kind and replaced by the declared fallback (``stay``, or
the ``nearest`` legal point). A broken endpoint never raises out of the agent and never
hangs it: every attempt has a whole-request deadline of ``timeout_s`` (connecting,
sending, and the answer's headers and body: a server that drips its body a byte at a
time is cut off at the deadline, not let through one read timeout at a time), so an
answer ends within :func:`answer_bound_s` = ``(retries + 1) * timeout_s`` plus the
backoff waits.

Phases (``rounds=0``): 0 beacon; 1 submit the request; 2 collect the answer and commit.
With ``rounds=1`` the first answer is a proposal: 2 broadcast it; 3 submit a second
request whose prompt also lists the neighbours' proposals; 4 collect and commit.

Concurrency without blocking the host: a host calls its agents one after another
within a phase, so an agent submits its request in one phase and collects the answer in
the next; the requests of one phase are all in flight while the host walks its agents,
and the waits overlap. Requests run as tasks of one event loop per process, on a daemon
thread (at most ``concurrency`` at once), each under ``asyncio.wait_for``: the deadline
cancels the request wherever it is, and a Ctrl-C of the run is never held up by
requests in flight (nothing waits for them at exit).

The answer time (first attempt to final answer, retries and backoff included, the
pool's queueing excluded: a real agent has its own link) enters the agent's critical
path through ``Step.wait_s``, as the compute time of the collecting call. With a cache
(``cache=DIR``) an answer is stored once per (model, prompt, schema), with its answer
time and tokens; a rerun replays both, so it has the same schedule digest and the same
critical path. The cache is one file per key, written atomically, so processes may
share it.

The API key is read from the environment variable named by ``api_key_env`` (default
``OPENAI_API_KEY``), in the process that sends the request; it is never a parameter,
so it is never on a command line, in a result file or in a log.
"""

from __future__ import annotations

import asyncio
import hashlib
import importlib.resources
import importlib.util
import json
import logging
import math
import os
import string
import threading
import time
from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, NamedTuple

from pydantic import Field, field_validator, model_validator

from swarm.agent.actions import Action, ActionKind
from swarm.agent.algorithm import Params, Received, Step
from swarm.agent.messages import Beacon
from swarm.agent.registry import register
from swarm.agent.views import EpochView, Kind, SensedPoint
from swarm.algorithms.common import (
    BeaconFirst,
    charge_feasible,
    dist,
    neighbour_table,
    reach_ok,
    task_feasible,
    worker_task_ok,
)
from swarm.infra.atomic_files import atomic_write_text

log = logging.getLogger(__name__)

#: the placeholders a prompt template may use (string.Template syntax: ``$name``)
PLACEHOLDERS = ("id", "kind", "epoch", "t_min", "x", "y", "speed", "energy", "power",
                "full_energy", "online_left", "neighbours", "actions", "action_ids", "proposals")
#: a line holding only this splits a template into the system and the user message
SYSTEM_SPLIT = "---"
#: kinds of invalid or missing answers, as counted in ``decision.llm.invalid``
INVALID_KINDS = ("bad_json", "out_of_set", "empty", "timeout", "connection", "http_error",
                 "bad_response", "error")
KIND_NAMES = {Kind.UAV: "UAV", Kind.WORKER: "worker", Kind.VEHICLE: "vehicle"}
MAX_TEMPLATE_CHARS = 64_000
MAX_ANSWER_CHARS = 4_096  # an answer longer than this is not a decision (bad_json)


def _template_text(path: str | None) -> str:
    if path is None:
        return importlib.resources.files("swarm.algorithms").joinpath(
            "llm_prompt.txt").read_text(encoding="utf-8")
    return Path(path).read_text(encoding="utf-8")


#: the shipped prompt template (swarm/algorithms/llm_prompt.txt)
DEFAULT_TEMPLATE = _template_text(None)


class LlmParams(Params):
    endpoint: str = Field("http://127.0.0.1:8000/v1",
                          description="API base of an OpenAI-compatible server (…/v1)")
    model: Annotated[str, Field(min_length=1, max_length=200)] = Field(
        "default", description="model name as the server knows it")
    api_key_env: Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]{0,127}$")] = Field(
        "OPENAI_API_KEY", description="environment variable holding the API key (never the key)")
    temperature: Annotated[float, Field(ge=0, le=2)] = 0.0
    max_tokens: Annotated[int, Field(ge=1, le=4096)] = Field(
        64, description="completion token cap per answer")
    timeout_s: Annotated[float, Field(gt=0, le=600)] = Field(
        30.0, description="whole-request deadline of one attempt (connect, send, the answer's "
                          "headers and body), seconds")
    retries: Annotated[int, Field(ge=0, le=10)] = Field(
        1, description="extra attempts after a timeout, a connection error or an HTTP 429/5xx")
    backoff_s: Annotated[float, Field(ge=0, le=60)] = Field(
        0.5, description="wait before retry n: backoff_s * 2**n, seconds")
    concurrency: Annotated[int, Field(ge=1, le=256)] = Field(
        8, description="requests in flight at once, per agent-host process")
    rounds: Annotated[int, Field(ge=0, le=1)] = Field(
        0, description="1: answer again after seeing the neighbours' first proposals")
    fallback: Literal["stay", "nearest"] = Field(
        "nearest", description="action when the answer is missing or illegal")
    prompt: str | None = Field(None, description="prompt template file (default: the shipped one)")
    cache: str | None = Field(None, description="response cache folder (reruns replay answers)")
    max_actions: Annotated[int, Field(ge=1, le=200)] = Field(
        24, description="legal points offered, nearest first (stay is always offered)")
    max_neighbours: Annotated[int, Field(ge=0, le=200)] = Field(
        16, description="neighbours listed in the prompt, nearest first")

    @field_validator("endpoint")
    @classmethod
    def _endpoint(cls, v: str) -> str:
        if not v.startswith(("http://", "https://")) or len(v) > 2000:
            raise ValueError("must be an http:// or https:// API base, such as "
                             "http://127.0.0.1:8000/v1")
        return v

    @field_validator("prompt")
    @classmethod
    def _prompt(cls, v: str | None) -> str | None:
        if v is None:
            return v
        p = Path(v)
        try:
            size = p.stat().st_size
            text = p.read_text(encoding="utf-8") if size <= MAX_TEMPLATE_CHARS * 4 else ""
        except (OSError, UnicodeDecodeError) as err:
            raise ValueError(f"cannot read the prompt template {v}: {err}") from None
        check_template(text, v)
        return v

    @model_validator(mode="after")
    def _client(self) -> LlmParams:
        if importlib.util.find_spec("openai") is None:
            raise ValueError("the llm algorithm needs the openai client: pip install "
                             "'swarm-emulator[llm]'")
        return self


def check_template(text: str, where: str = "prompt template") -> None:
    """Raise ValueError naming what is wrong with a template (size, syntax, placeholders)."""
    if not text.strip() or len(text) > MAX_TEMPLATE_CHARS:
        raise ValueError(f"{where}: must be 1 to {MAX_TEMPLATE_CHARS} characters")
    t = string.Template(text)
    if not t.is_valid():
        raise ValueError(f"{where}: invalid placeholder syntax (use $name; $$ for a dollar)")
    unknown = sorted(set(t.get_identifiers()) - set(PLACEHOLDERS))
    if unknown:
        raise ValueError(f"{where}: unknown placeholder(s) {', '.join(unknown)}; "
                         f"valid: {', '.join(PLACEHOLDERS)}")


class Proposal(NamedTuple):
    """A neighbour's first answer (``rounds=1``): action kind and point (-1: stay)."""

    kind: int
    point: int


@dataclass(frozen=True)
class Answer:
    """What one request gave: the raw content, or the failure kind; its answer time."""

    content: str | None
    failure: str | None
    answer_s: float
    tokens: int = 0
    cached: bool = False
    retries: int = 0


# ------------------------------------------------------------------ the client side
_lock = threading.Lock()
_loop: asyncio.AbstractEventLoop | None = None
_gates: dict[int, asyncio.Semaphore] = {}  # requests in flight at once, per concurrency
_clients: dict[tuple[str, str, float], Any] = {}
MAX_CACHE_ENTRY_BYTES = 1 << 20


def answer_bound_s(p: LlmParams) -> float:
    """The longest one answer can take once its request starts (the documented bound):
    every attempt's whole-request deadline plus the waits between attempts."""
    return (p.retries + 1) * p.timeout_s + sum(p.backoff_s * 2 ** n for n in range(p.retries))


def _requests_loop() -> asyncio.AbstractEventLoop:
    """The process's event loop for requests, on a daemon thread (started once): nothing
    waits for a request in flight when the process exits."""
    global _loop
    with _lock:
        if _loop is None or _loop.is_closed():
            loop = asyncio.new_event_loop()
            threading.Thread(target=loop.run_forever, name="llm-requests", daemon=True).start()
            _loop = loop
        return _loop


def submit(p: LlmParams, messages: list[dict[str, str]], schema: dict[str, Any]
           ) -> Future[Answer]:
    """Start one decision request; its answer (never an exception) arrives on the future."""
    return asyncio.run_coroutine_threadsafe(ask_async(p, messages, schema), _requests_loop())


def _client(p: LlmParams) -> Any:
    """One OpenAI client per (endpoint, key, timeout) and process; it keeps its connections
    alive. Its own retries are off: ours count each kind. The key is read here, from the
    environment, each time (a changed variable gets a new client); it is kept only in the
    client, and in this table only as a hash. (Called on the requests' loop.)"""
    secret = os.environ.get(p.api_key_env) or "none"
    key = (p.endpoint, hashlib.sha256(secret.encode()).hexdigest(), p.timeout_s)
    c = _clients.get(key)
    if c is None:
        import openai

        c = _clients[key] = openai.AsyncOpenAI(base_url=p.endpoint, api_key=secret,
                                               timeout=p.timeout_s, max_retries=0)
    return c


def schema_of(ids: Sequence[str]) -> dict[str, Any]:
    """The ``response_format`` json_schema: one property, ``action``, from ``ids``."""
    return {"type": "object", "properties": {"action": {"type": "string", "enum": list(ids)}},
            "required": ["action"], "additionalProperties": False}


def cache_key(model: str, messages: Sequence[dict[str, str]], schema: dict[str, Any]) -> str:
    blob = json.dumps({"model": model, "messages": list(messages), "schema": schema},
                      sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(blob.encode()).hexdigest()


def _cache_path(folder: str, key: str) -> Path:
    return Path(folder) / key[:2] / f"{key}.json"


def _cache_get(folder: str, key: str) -> Answer | None:
    path = _cache_path(folder, key)
    try:
        if path.stat().st_size > MAX_CACHE_ENTRY_BYTES:
            raise ValueError(f"over {MAX_CACHE_ENTRY_BYTES} bytes")
        rec = json.loads(path.read_text(encoding="utf-8"))
        content, answer_s, tokens = rec["content"], float(rec["answer_s"]), int(rec["tokens"])
        if not isinstance(content, str) or not (math.isfinite(answer_s) and answer_s >= 0):
            raise ValueError("bad entry")
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError) as err:
        log.warning("llm cache: ignoring unreadable entry %s: %s", key[:16], err)
        return None
    return Answer(content, None, answer_s, max(tokens, 0), cached=True)


def _cache_put(folder: str, key: str, model: str, ans: Answer) -> None:
    rec = {"model": model, "content": ans.content, "answer_s": ans.answer_s,
           "tokens": ans.tokens}
    try:
        atomic_write_text(_cache_path(folder, key), json.dumps(rec, sort_keys=True) + "\n")
    except OSError as err:
        log.warning("llm cache: cannot write %s: %s", _cache_path(folder, key), err)


def _classify(err: BaseException) -> tuple[str, bool]:
    """(failure kind, worth a retry) of an exception from the client."""
    import openai

    if isinstance(err, TimeoutError | openai.APITimeoutError):
        return "timeout", True
    if isinstance(err, openai.APIConnectionError):
        return "connection", True
    if isinstance(err, openai.APIStatusError):
        return "http_error", err.status_code == 429 or err.status_code >= 500
    if isinstance(err, openai.APIResponseValidationError | ValueError | TypeError):
        return "bad_response", False
    return "error", False


def ask(p: LlmParams, messages: list[dict[str, str]], schema: dict[str, Any]) -> Answer:
    """One decision request, retried with backoff, each attempt under its deadline; never
    raises (blocks until the answer, at most :func:`answer_bound_s` once it started)."""
    return submit(p, messages, schema).result()


async def ask_async(p: LlmParams, messages: list[dict[str, str]], schema: dict[str, Any]
                    ) -> Answer:
    """:func:`ask` on the requests' loop: at most ``concurrency`` in flight (the wait for a
    free slot is not part of the answer time: a real agent has its own link)."""
    key = cache_key(p.model, messages, schema) if p.cache else ""
    if p.cache:
        hit = _cache_get(p.cache, key)
        if hit is not None:
            return hit
    try:
        client = _client(p)  # made once per process: not part of any answer time
    except Exception as err:  # an unusable client configuration is an answer that failed
        log.warning("llm client: %s: %s", type(err).__name__, err)
        return Answer(None, "error", 0.0)
    gate = _gates.setdefault(p.concurrency, asyncio.Semaphore(p.concurrency))
    async with gate:
        t0 = time.perf_counter()
        kind = "error"
        attempt = 0
        for attempt in range(p.retries + 1):
            try:
                # the whole request under one deadline: connect, send, headers and body
                resp = await asyncio.wait_for(client.chat.completions.create(
                    model=p.model, messages=messages, temperature=p.temperature,
                    max_tokens=p.max_tokens,
                    response_format={"type": "json_schema",
                                     "json_schema": {"name": "decision", "strict": True,
                                                     "schema": schema}}), p.timeout_s)
                content, tokens = _content(resp)
                ans = Answer(content, None, time.perf_counter() - t0, tokens, retries=attempt)
                if p.cache:
                    _cache_put(p.cache, key, p.model, ans)
                return ans
            except Exception as err:  # every failure is counted by kind, none escapes
                kind, again = _classify(err)
                log.info("llm request failed (%s, attempt %d): %s", kind, attempt + 1,
                         type(err).__name__)
                if not again or attempt == p.retries:
                    break
                await asyncio.sleep(p.backoff_s * 2 ** attempt)
        return Answer(None, kind, time.perf_counter() - t0, retries=attempt)


def _content(resp: Any) -> tuple[str, int]:
    """The first choice's text ('' if there is none) and the tokens of a chat completion;
    ValueError for a body of another shape (counted as bad_response)."""
    choices = getattr(resp, "choices", None)
    if not isinstance(choices, list):
        raise ValueError("the response has no list of choices")
    content = getattr(getattr(choices[0], "message", None), "content", None) if choices else None
    usage = getattr(resp, "usage", None)
    tokens = getattr(usage, "total_tokens", 0) if usage is not None else 0
    if content is not None and not isinstance(content, str):
        raise ValueError("the choice's content is not text")
    return content or "", tokens if isinstance(tokens, int) and tokens > 0 else 0


def parse(content: str | None, legal: Sequence[str]) -> tuple[str | None, str | None]:
    """(chosen action id, None) for a valid answer, else (None, failure kind)."""
    if content is None or not content.strip():
        return None, "empty"
    if len(content) > MAX_ANSWER_CHARS:
        return None, "bad_json"
    try:
        obj = json.loads(content)
    except ValueError:
        return None, "bad_json"
    if not isinstance(obj, dict) or not isinstance(obj.get("action"), str):
        return None, "bad_json"
    if obj["action"] not in legal:
        return None, "out_of_set"
    return obj["action"], None


# ------------------------------------------------------------------ the agent
def _f(v: float) -> str:
    return f"{v:.3f}"


def _label(a: Action) -> str:
    return a.label()


@register
class Llm(BeaconFirst):
    """Beacon; ask the model with the agent's view and neighbours; commit its legal answer."""

    name: ClassVar[str] = "llm"
    params_type: ClassVar[type[Params]] = LlmParams
    messages: ClassVar[tuple[type, ...]] = (Beacon, Proposal)

    def __init__(self, agent_id: int, params: Params, seed: int) -> None:
        super().__init__(agent_id, params, seed)
        assert isinstance(params, LlmParams)
        self.p: LlmParams = params
        self.template = string.Template(_template_text(params.prompt))
        self._future: Future[Answer] | None = None
        self._legal: dict[str, Action] = {}
        self._table: dict[int, Beacon] = {}
        self._first: Action | None = None
        self._figures: dict[str, Any] = {"requests": 0, "invalid": {}, "answer_s": [], "tokens": 0}

    # -------------------------------------------------------------- per epoch
    def reset(self, view: EpochView) -> None:
        self._future = None
        self._legal = {}
        self._table = {}
        self._first = None
        self._figures = {"requests": 0, "invalid": {}, "answer_s": [], "tokens": 0}

    def figures(self) -> dict[str, Any]:
        """This epoch's measurements, under ``llm``: summed over agents and hosts."""
        return {"llm": self._figures}

    def step(self, view: EpochView, inbox: Sequence[Received]) -> Step:
        ph = self._phase
        if ph == 1:  # the beacons are in
            self._table = neighbour_table(view.me.id, inbox)
            return self._submit(view, ())
        if ph == 2:
            action, wait = self._collect()
            if self.p.rounds == 0:
                return self._commit(action, wait)
            self._first = action
            self.rounds = 1
            return Step(send=Proposal(int(action.kind), action.point), wait_s=wait,
                        commit=self.committed, expect=frozenset(self._table))
        if self.p.rounds == 1 and ph == 3:
            props = [(r.sender, r.msg) for r in inbox
                     if isinstance(r.msg, Proposal) and r.sender in self._table]
            if not props:  # nothing new to show the model: the first answer stands
                self._future = None
                return Step(expect=frozenset())
            return self._submit(view, props)
        if self.p.rounds == 1 and ph == 4:
            if self._future is None and self._first is not None:
                return self._commit(self._first, 0.0)
            action, wait = self._collect()
            return self._commit(action, wait)
        return Step(expect=frozenset())

    def _commit(self, action: Action, wait: float) -> Step:
        if self.committed is None:
            self.committed = action
        return Step(commit=self.committed, expect=frozenset(), wait_s=wait)

    # ------------------------------------------------------------- requests
    def legal_actions(self, view: EpochView) -> dict[str, Action]:
        """Action id -> action: stay, and the feasible points of the agent's kind, nearest
        first up to ``max_actions`` (then by id)."""
        me, now = view.me, view.t_min
        pts: list[tuple[float, int, Action]] = []
        if me.kind in (Kind.UAV, Kind.WORKER):
            uav_speed = max((b.speed for b in self._table.values() if b.kind == Kind.UAV),
                            default=1.0)
            for t in view.tasks:
                ok = (task_feasible(me, t, view.known_charges, now) if me.kind == Kind.UAV
                      else worker_task_ok(me, t, now, uav_speed))
                if ok:
                    pts.append((dist(me.x, me.y, t.x, t.y), t.id, Action.task(t.id)))
        if me.kind in (Kind.UAV, Kind.VEHICLE):
            for c in view.charges:
                ok = (charge_feasible(me, c, now) if me.kind == Kind.UAV
                      else reach_ok(me, c, now))
                if ok:
                    pts.append((dist(me.x, me.y, c.x, c.y), c.id, Action.charge(c.id)))
        pts.sort(key=lambda e: (e[0], int(e[2].kind), e[1]))
        legal = {"stay": Action.stay()}
        for _d, _i, a in pts[:self.p.max_actions]:
            legal[_label(a)] = a
        return legal

    def render(self, view: EpochView, legal: dict[str, Action],
               proposals: Sequence[tuple[int, Proposal]]) -> list[dict[str, str]]:
        """The chat messages of one decision (the template filled in)."""
        me = view.me
        points = {("task", p.id): p for p in view.tasks} | {("charge", p.id): p
                                                            for p in view.charges}
        lines = []
        for aid, a in legal.items():
            if a.kind == ActionKind.STAY:
                lines.append("- stay: stay where you are")
                continue
            side = "task" if a.kind == ActionKind.TASK else "charge"
            pt: SensedPoint = points[(side, a.point)]
            d = dist(me.x, me.y, pt.x, pt.y)
            extra = f", cost {_f(pt.cost)} km, weight {pt.weight:g}" if side == "task" else ""
            lines.append(f"- {aid}: {side} point at ({_f(pt.x)}, {_f(pt.y)}), "
                         f"{_f(d)} km away{extra}")
        nbrs = sorted(self._table.values(), key=lambda b: (dist(me.x, me.y, b.x, b.y), b.id))
        nb_lines = [f"- agent {b.id}, {KIND_NAMES[Kind(b.kind)]} at ({_f(b.x)}, {_f(b.y)}), "
                    f"{_f(dist(me.x, me.y, b.x, b.y))} km away, speed {_f(b.speed)} km/min"
                    + (f", energy {_f(b.power)} of {_f(b.full_power)} km"
                       if b.kind == Kind.UAV else "")
                    + f", online until minute {_f(b.downtime)}"
                    for b in nbrs[:self.p.max_neighbours]]
        prop = ""
        if proposals:
            kinds = {b.id: KIND_NAMES[Kind(b.kind)] for b in nbrs}
            mine = self._first.label() if self._first is not None else "stay"
            prop = ("\nYour first proposal was " + mine + ". Your neighbours' first proposals:\n"
                    + "\n".join(f"- agent {s} ({kinds.get(s, '?')}): "
                                f"{Action(ActionKind(m.kind), m.point).label()}"
                                for s, m in sorted(proposals)
                                if m.kind in (0, 1, 2)) + "\n")
        values = {
            "id": str(me.id), "kind": KIND_NAMES[me.kind], "epoch": str(view.epoch),
            "t_min": _f(view.t_min), "x": _f(me.x), "y": _f(me.y), "speed": _f(me.speed),
            "energy": (f"energy {_f(me.power)} of {_f(me.full_power)} km of flight"
                       if me.kind == Kind.UAV else "no energy limit"),
            "power": _f(me.power), "full_energy": _f(me.full_power),
            "online_left": _f(max(me.downtime - view.t_min, 0.0)),
            "neighbours": "\n".join(nb_lines) or "(none)",
            "actions": "\n".join(lines), "action_ids": ", ".join(legal),
            "proposals": prop,
        }
        text = self.template.safe_substitute(values)
        system, sep, user = text.partition(f"\n{SYSTEM_SPLIT}\n")
        if not sep:
            return [{"role": "user", "content": text.strip()}]
        return [{"role": "system", "content": system.strip()},
                {"role": "user", "content": user.strip()}]

    def _submit(self, view: EpochView, proposals: Sequence[tuple[int, Proposal]]) -> Step:
        self._legal = legal = self.legal_actions(view)
        if len(legal) == 1:  # only stay: nothing to ask
            self._future = None
            return Step(expect=frozenset())
        messages = self.render(view, legal, proposals)
        self._future = submit(self.p, messages, schema_of(list(legal)))
        return Step(expect=frozenset())

    def _collect(self) -> tuple[Action, float]:
        """The answer (or the fallback) and the time it took."""
        fut, self._future = self._future, None
        if fut is None:
            return Action.stay(), 0.0
        ans = fut.result()  # bounded: answer_bound_s (a Ctrl-C here is raised at once)
        fig = self._figures
        fig["requests"] += 1
        fig["answer_s"].append(ans.answer_s)
        fig["tokens"] += ans.tokens
        if ans.cached:
            fig["cache_hits"] = fig.get("cache_hits", 0) + 1
        if ans.retries:
            fig["retries"] = fig.get("retries", 0) + ans.retries
        chosen, failure = (None, ans.failure) if ans.failure else parse(ans.content,
                                                                        list(self._legal))
        if chosen is not None:
            return self._legal[chosen], ans.answer_s
        assert failure is not None
        inv = fig["invalid"]
        inv[failure] = inv.get(failure, 0) + 1
        return self._fallback(), ans.answer_s

    def _fallback(self) -> Action:
        if self.p.fallback == "stay":
            return Action.stay()
        moves = [a for a in self._legal.values() if a.kind != ActionKind.STAY]
        return moves[0] if moves else Action.stay()  # legal_actions lists nearest first
