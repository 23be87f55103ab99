"""`swarm view --live`: follow a running Zenoh run and show it on a local web page.

The world node of a networked run publishes each finished epoch's summary, signed as the
world, on ``swarm/RUN/view/epoch``, and answers ``swarm/RUN/view/state`` with every epoch
so far (:mod:`swarm.runtime.worldnode`). This process is a Zenoh client of the run's
endpoint: it asks for the state so far (so a viewer who joins at epoch 7 has epochs
0-6), subscribes to the new epochs, and serves

- ``GET /``: the replay page (``tools/viewer/templates/replay.html``) with the epochs so far,
  which then takes each new epoch from
- ``GET /events``: a Server-Sent-Events stream (``epoch`` and ``status`` events);
- ``GET /state``: the latest epoch as JSON (``epoch`` 0-based as in ``result.json``,
  ``t_min``, ``agents`` as ``id``, ``kind``, ``x_km``, ``y_km``, ``online``, and
  ``tasks_done``, ``tasks_total``, ``epochs``, ``ended``, ``verified``, ``dropped``);
- ``GET /epochs``: every epoch summary so far, as JSON.

It keeps serving after the run has ended, until it is stopped (Ctrl-C or SIGTERM).

The server is aiohttp: one asyncio library gives the HTTP server, the SSE stream and the
client the tests drive the browser with (Chrome's DevTools protocol is a WebSocket), and
asyncio is also how the Zenoh transport hands samples over. The viewer never slows the
run: it is a separate process, Zenoh samples are copied into a bounded inbox on arrival
(:class:`transport.zenoh_transport.ZenohTransport`), and a page that cannot keep up
loses frames of its own bounded queue (counted in ``dropped``), never of the run.
"""

from __future__ import annotations

import asyncio
import contextlib
import html
import json
import logging
import math
import signal
import sys
from pathlib import Path
from typing import Any

import msgpack
from aiohttp import web

from swarm.runtime.backplane import check_name, world_token_key
from swarm.runtime.security import WORLD_SIGNER, read_key_file
from swarm.runtime.worldnode import MAX_VIEW_EPOCHS, view_key
from tools.outputs.result_schema import STATUS_NAMES
from tools.viewer.replay import STATUSES, render
from transport.auth import SignedTransport
from transport.zenoh_transport import ZenohConfig, ZenohTransport

#: epochs a page may lag behind before its frames are dropped (the page reloads to catch up)
CLIENT_QUEUE = 256
#: pages connected at once
MAX_CLIENTS = 32


def _summary(obj: Any) -> dict[str, Any] | None:
    """An epoch summary as the world publishes it, or ``None`` if it is not one."""
    if not isinstance(obj, dict):
        return None
    try:
        epoch, t = int(obj["epoch"]), float(obj["t_min"])
        agents = [[int(a), float(x), float(y), float(e), bool(on), int(st)]
                  for a, x, y, e, on, st in obj["agents"]]
        completed = [[float(tc), int(tid)] for tc, tid in obj["completed"]]
        row = dict(obj["row"])
        channel = _channel(obj.get("channel"))
    except (KeyError, TypeError, ValueError):
        return None
    if epoch < 0:
        return None
    out = {"epoch": epoch, "t_min": t, "agents": agents, "completed": completed, "row": row}
    return out | ({"channel": channel} if channel is not None else {})


def _channel(obj: Any) -> dict[str, Any] | None:
    """An epoch's links and collisions (the world's summary carries them), checked and
    bounded like a channel tally; None when the summary has none."""
    if obj is None:
        return None
    from swarm.runtime.airstats import ChannelTally

    t = ChannelTally.from_wire({**ChannelTally().to_wire(), "links": obj["links"],
                                "collisions": obj["collisions"]})
    return t.epoch_links()


KINDS = ("uav", "worker", "vehicle")


def _meta(obj: Any) -> dict[str, Any] | None:
    """The run's static part as the world publishes it, checked field by field (ids ints,
    kinds known, numbers finite, strings short), or ``None``: without --key-file it is
    unverified, and the page draws only what has the shape it expects."""
    def num(v: Any) -> float:
        if type(v) not in (int, float) or not math.isfinite(v):
            raise ValueError("not a finite number")
        return float(v)

    def short(v: Any) -> str:
        if not isinstance(v, str) or len(v) > 200:
            raise ValueError("not a short string")
        return v

    if not isinstance(obj, dict):
        return None
    try:  # (a field left out takes the page's default; one that is there must fit)
        area = obj.get("area", {"w": 1, "h": 1})
        agents = [{"id": int(a["id"]), "kind": a["kind"], "radius": num(a["radius"])}
                  for a in obj.get("agents", []) if type(a["id"]) is int and a["kind"] in KINDS]
        if len(agents) != len(obj.get("agents", [])):
            return None
        return {"area": {"w": num(area["w"]), "h": num(area["h"])}, "agents": agents,
                "tasks": [[int(t), num(x), num(y), num(w)] for t, x, y, w in obj.get("tasks", [])],
                "charges": [[int(c), num(x), num(y)] for c, x, y in obj.get("charges", [])],
                "limit_time": num(obj.get("limit_time", 0)),
                "tasks_total": int(obj.get("tasks_total", 0)),
                "algorithm": short(obj.get("algorithm", "?")), "seed": int(obj.get("seed", 0)),
                "run": short(obj.get("run", ""))}
    except (KeyError, TypeError, ValueError, OverflowError):
        return None


class LiveState:
    """What the viewer knows of the run: its static part, every epoch so far, whether it
    has ended; and the pages it pushes to (each with a bounded queue)."""

    def __init__(self, run: str, *, verified: bool) -> None:
        self.run, self.verified = run, verified
        self.meta: dict[str, Any] | None = None
        self.epochs: dict[int, dict[str, Any]] = {}
        self.world_seen = False
        self.ended = False
        self.dropped = 0
        self.invalid = 0
        self.clients: set[asyncio.Queue[tuple[str, str] | None]] = set()

    # ------------------------------------------------------------- updates
    def add(self, raw: Any) -> bool:
        s = _summary(raw)
        if s is None:
            self.invalid += 1
            return False
        if s["epoch"] in self.epochs or len(self.epochs) >= MAX_VIEW_EPOCHS:
            return False
        self.epochs[s["epoch"]] = s
        self.push("epoch", json.dumps(s, separators=(",", ":")))
        return True

    def merge(self, doc: Any) -> None:
        """The queryable's reply: the run's static part and every epoch so far."""
        if not isinstance(doc, dict):
            self.invalid += 1
            return
        if doc.get("meta") is not None and self.meta is None:
            self.meta = _meta(doc["meta"])
            if self.meta is None:
                self.invalid += 1
        for s in doc.get("epochs") or ():
            self.add(s)

    def set_ended(self, ended: bool) -> None:
        if ended != self.ended:
            self.ended = ended
            self.push("status", json.dumps(self.status()))

    def push(self, event: str, data: str) -> None:
        for q in list(self.clients):
            try:
                q.put_nowait((event, data))
            except asyncio.QueueFull:  # a slow page loses view frames, never the run
                self.dropped += 1

    # ------------------------------------------------------------- reads
    def gap(self) -> bool:
        """Whether some epoch before the latest one is missing (then ask for the state)."""
        return bool(self.epochs) and len(self.epochs) <= max(self.epochs)

    def status(self) -> dict[str, Any]:
        return {"run": self.run, "ended": self.ended, "dropped": self.dropped,
                "verified": self.verified, "epochs": len(self.epochs),
                "world_seen": self.world_seen}

    def state(self) -> dict[str, Any]:
        """``GET /state``: the latest epoch (``None`` fields before the first)."""
        out: dict[str, Any] = {**self.status(), "epoch": None, "t_min": None, "agents": [],
                               "tasks_done": None,
                               "tasks_total": self.meta.get("tasks_total") if self.meta else None}
        if not self.epochs or self.meta is None:  # joined once the run's static part is in
            return out
        s = self.epochs[max(self.epochs)]
        kinds = {a["id"]: a["kind"] for a in (self.meta or {}).get("agents", [])}
        out.update(epoch=s["epoch"], t_min=s["t_min"], tasks_done=s["row"].get("tasks_done"),
                   agents=[{"id": a, "kind": kinds.get(a), "x_km": x, "y_km": y, "online": on,
                            "status": STATUS_NAMES.get(st)}
                           for a, x, y, _e, on, st in s["agents"]])
        return out

    def page_data(self) -> dict[str, Any]:
        """The replay page's data of the run so far (one "run", growing as epochs come)."""
        m = self.meta or {}
        agents = sorted(m.get("agents", []), key=lambda a: a["id"])
        order = {a["id"]: k for k, a in enumerate(agents)}
        eps = [self.epochs[e] for e in sorted(self.epochs)]
        frames = []
        for s in eps:
            frame: list[list[Any]] = [[0.0, 0.0, 0.0, False, 0] for _ in agents]
            for a, x, y, en, on, st in s["agents"]:
                if a in order:
                    frame[order[a]] = [x, y, en, on, st]
            frames.append(frame)
        completions = sorted(c for s in eps for c in s["completed"])
        return {"meta": {"algorithm": m.get("algorithm", "?"), "scenario": f"run {self.run}",
                         "seed": m.get("seed", "?"), "completion_rate": None,
                         "tasks_total": m.get("tasks_total", 0),
                         "limit_time": m.get("limit_time", 0), "label": "live"},
                "area": m.get("area", {"w": 1, "h": 1}), "tasks": m.get("tasks", []),
                "charges": m.get("charges", []), "completions": completions,
                "agents": agents, "statuses": STATUSES, "times": [s["t_min"] for s in eps],
                "frames": frames, "epochs": [s["row"] for s in eps], "negotiation": None}


class Follower:
    """The Zenoh side: a client session of the run's endpoint, verifying what the world
    signed when the run's key is given."""

    def __init__(self, endpoint: str, run: str, key: bytes | None, state: LiveState,
                 loop: asyncio.AbstractEventLoop) -> None:
        self.run, self.state = run, state
        self.raw = ZenohTransport(ZenohConfig(mode="client", connect=(endpoint,)), loop)
        self.signed = (SignedTransport(self.raw, run, key, "viewer") if key is not None
                       else None)
        self._subs = []
        if self.signed is not None:
            self._subs.append(self.signed.subscribe_from(view_key(run, "epoch"), WORLD_SIGNER,
                                                         self._on_epoch))
        else:
            self._subs.append(self.raw.subscribe(view_key(run, "epoch"), self._on_unsigned))
        if self.signed is not None:  # the world's token, its MAC verified
            self._subs.append(self.signed.subscribe_liveliness(world_token_key(run),
                                                               self._on_world))
        else:  # no key: any token of the run's world, unverified (the page says so)
            self._subs.append(self.raw.subscribe_liveliness(f"{world_token_key(run)}/*",
                                                            self._on_world))
        self.resync = asyncio.Event()
        self.resync.set()
        self._warned = False

    def _open(self, key: str, wire: bytes) -> bytes | None:
        if self.signed is not None:
            got = self.signed.open(key, wire)
            return None if got is None or got[1] != WORLD_SIGNER else got[0]
        try:  # no key: the payload as it is, unverified (the page says so)
            obj = msgpack.unpackb(wire, raw=False)
        except Exception:  # any malformed input: msgpack raises several types
            return None
        ok = isinstance(obj, list) and len(obj) == 3 and isinstance(obj[0], bytes)
        return obj[0] if ok and obj[1] == WORLD_SIGNER else None

    def _decode(self, data: bytes) -> Any:
        try:
            return msgpack.unpackb(data, raw=False, strict_map_key=False)
        except Exception:
            return None

    def _on_epoch(self, _key: str, data: bytes) -> None:
        self.state.add(self._decode(data))
        if self.state.meta is None or self.state.gap():
            self.resync.set()

    def _on_unsigned(self, key: str, wire: bytes) -> None:
        data = self._open(key, wire)
        if data is None:
            self.state.invalid += 1
            return
        self._on_epoch(key, data)

    def _on_world(self, _key: str, alive: bool) -> None:
        if alive:
            self.state.world_seen = True
            self.resync.set()
        self.state.set_ended(not alive and self.state.world_seen)

    async def sync_forever(self) -> None:
        """Ask for every epoch so far whenever something is missing (at the start, until
        the run answers; after a gap)."""
        key = view_key(self.run, "state")
        while True:
            await self.resync.wait()
            self.resync.clear()
            replies = await asyncio.to_thread(self.raw.query, key, b"", 2.0)
            for wire in replies:
                data = self._open(key, wire)
                if data is None:
                    self.state.invalid += 1
                    if not self._warned:
                        self._warned = True
                        print(f"warning: run {self.run}'s state does not verify"
                              + (" with --key-file (is it this run's key?)" if self.signed
                                 else ""), file=sys.stderr, flush=True)
                    continue
                self.state.merge(self._decode(data))
            if self.state.meta is None or self.state.gap():
                await asyncio.sleep(0.5)  # not up yet (or still missing epochs): again soon
                self.resync.set()

    def close(self) -> None:
        for s in self._subs:
            s.close()
        self.raw.close()


WAITING = """<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">
<meta http-equiv="refresh" content="1"><title>swarm live view</title></head>
<body style="font: 14px system-ui, sans-serif"><p>live view of run <b>{run}</b>: waiting
for its world node (no epoch yet). This page reloads itself.</p>
<output id="state" hidden>{{"epoch": null}}</output></body></html>"""


def make_app(state: LiveState, stopping: asyncio.Event) -> web.Application:
    async def index(_req: web.Request) -> web.Response:
        if state.meta is None:
            return web.Response(text=WAITING.format(run=html.escape(state.run)),
                                content_type="text/html")
        live = {"events": "/events", "run": state.run, "verified": state.verified}
        return web.Response(text=render([state.page_data()], live=live),
                            content_type="text/html")

    async def get_state(_req: web.Request) -> web.Response:
        return web.json_response(state.state())

    async def get_epochs(_req: web.Request) -> web.Response:
        return web.json_response([state.epochs[e] for e in sorted(state.epochs)])

    async def events(req: web.Request) -> web.StreamResponse:
        if len(state.clients) >= MAX_CLIENTS:
            raise web.HTTPServiceUnavailable(text=f"at most {MAX_CLIENTS} pages at once")
        resp = web.StreamResponse(headers={"Content-Type": "text/event-stream",
                                           "Cache-Control": "no-cache"})
        await resp.prepare(req)
        q: asyncio.Queue[tuple[str, str] | None] = asyncio.Queue(CLIENT_QUEUE)
        state.clients.add(q)
        try:
            # everything so far first (the page skips epochs it already has), then news
            await resp.write(f"event: status\ndata: {json.dumps(state.status())}\n\n".encode())
            for e in sorted(state.epochs):
                data = json.dumps(state.epochs[e], separators=(",", ":"))
                await resp.write(f"event: epoch\ndata: {data}\n\n".encode())
            while not stopping.is_set():
                try:
                    item = await asyncio.wait_for(q.get(), 10.0)
                except TimeoutError:
                    await resp.write(b": keep-alive\n\n")
                    continue
                if item is None:
                    break
                event, data = item
                await resp.write(f"event: {event}\ndata: {data}\n\n".encode())
                if event == "epoch":  # the status follows each epoch: counts, dropped
                    await resp.write(f"event: status\ndata: {json.dumps(state.status())}\n\n"
                                     .encode())
        except (ConnectionResetError, asyncio.CancelledError):
            pass
        finally:
            state.clients.discard(q)
        return resp

    async def no_icon(_req: web.Request) -> web.Response:
        return web.Response(status=204)  # no favicon, and no 404 in the page's console

    app = web.Application()
    app.add_routes([web.get("/", index), web.get("/state", get_state),
                    web.get("/favicon.ico", no_icon),
                    web.get("/epochs", get_epochs), web.get("/events", events)])
    return app


class _OneLine(logging.Handler):
    """aiohttp's server logs a malformed request (a bad request line, a header too long)
    with its traceback after answering it 400: here it is one line on stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        exc = record.exc_info[1] if record.exc_info else None
        why = (f": {type(exc).__name__}: {str(exc).strip().splitlines()[0][:160]}"
               if exc is not None and str(exc).strip() else
               f": {type(exc).__name__}" if exc is not None else "")
        with contextlib.suppress(Exception):
            print(f"live view: {record.getMessage()}{why}", file=sys.stderr, flush=True)


def quiet_server_logs() -> None:
    """Malformed requests get their 4xx answer and one line on stderr, not a traceback."""
    logger = logging.getLogger("aiohttp.server")
    if not any(isinstance(h, _OneLine) for h in logger.handlers):
        logger.addHandler(_OneLine(logging.WARNING))
    logger.propagate = False


def make_runner(state: LiveState, stopping: asyncio.Event) -> web.AppRunner:
    """The live view's HTTP server (not yet set up): its pages, malformed requests quiet."""
    quiet_server_logs()
    return web.AppRunner(make_app(state, stopping), shutdown_timeout=2.0)


async def _serve(endpoint: str, run: str, key: bytes | None, port: int) -> None:
    loop = asyncio.get_running_loop()
    state = LiveState(run, verified=key is not None)
    stopping = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stopping.set)
    follower = Follower(endpoint, run, key, state, loop)
    runner = make_runner(state, stopping)
    sync = loop.create_task(follower.sync_forever())
    try:
        await runner.setup()
        site = web.TCPSite(runner, "127.0.0.1", port)
        await site.start()
        bound = runner.addresses[0][1] if runner.addresses else port
        print(f"live view of run {run} on {endpoint}: http://127.0.0.1:{bound}/ "
              f"(GET /state; Ctrl-C stops)" + ("" if key else "; no --key-file: epochs are "
                                                "shown unverified"), flush=True)
        await stopping.wait()
    finally:
        for q in list(state.clients):
            with contextlib.suppress(asyncio.QueueFull):
                q.put_nowait(None)
        sync.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await sync
        await runner.cleanup()
        follower.close()


#: how often a viewer started before its run looks for the run's key file
KEY_POLL_S = 0.2


def wait_for_key(key_file: Path, timeout_s: float | None = None) -> None:
    """Wait until ``key_file`` exists: a viewer may be started before the run that writes
    the key (``swarm run --key-file F`` writes F when it is missing), as docs/viewer.md's
    recipe does. Says once that it waits; Ctrl-C stops it; ``timeout_s`` (tests) gives up
    with a clear error."""
    import time

    if key_file.exists():
        return
    print(f"live view: waiting for {key_file} (the run writes it when it starts: swarm run "
          f"--key-file {key_file}); Ctrl-C stops", file=sys.stderr, flush=True)
    end = None if timeout_s is None else time.monotonic() + timeout_s
    while not key_file.exists():
        if end is not None and time.monotonic() > end:
            raise ValueError(f"--key-file {key_file}: no such file after {timeout_s:g} s")
        time.sleep(KEY_POLL_S)
    # the run writes the key atomically: once it exists it is whole


def serve_live(endpoint: str, run: str, *, key_file: Path | None = None, port: int = 8765) -> int:
    """Follow run ``run`` on ``endpoint`` and serve its live page until stopped."""
    if not 0 <= port <= 65535:
        raise ValueError(f"--port {port}: not a TCP port (0-65535)")
    check_name("--run-id", run)
    if key_file is not None:
        wait_for_key(key_file)
    key = read_key_file(key_file) if key_file is not None else None
    try:
        asyncio.run(_serve(endpoint, run, key, port))
    except OSError as err:  # the port is taken, most likely
        raise ValueError(f"live view: cannot serve on 127.0.0.1:{port}: {err.strerror}") from None
    return 0
