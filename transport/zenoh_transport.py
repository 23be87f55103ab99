"""The Zenoh transport (eclipse-zenoh 1.x): the only module that imports ``zenoh``.

Every callback Zenoh runs on its own threads does one thing: copy the payload
out of the sample and hand ``handler(key, data)`` to the asyncio loop with
``call_soon_threadsafe``. Publishers use blocking congestion control and
express (unbatched) sends, so the transport never drops a frame silently: a
put that fails is counted in ``counters.dropped`` and never raised.

Sessions are opened with multicast scouting off and explicit endpoints, so
runs on one machine never find each other by accident.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import logging
import socket
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh

from transport.base import FrameHandler, LivelinessHandler, Subscription, Transport, TransportCounters

log = logging.getLogger(__name__)
_log_ready = False


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A loopback TCP endpoint on a port that was free a moment ago (bind to 0, release)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


@dataclass(frozen=True)
class ZenohConfig:
    """How a session joins: ``mode`` peer / client / router, and its endpoints."""

    mode: str = "peer"
    listen: Sequence[str] = ()
    connect: Sequence[str] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    def to_zenoh(self) -> Any:
        if self.mode not in ("peer", "client", "router"):
            raise ValueError(f"zenoh mode must be peer, client or router, got {self.mode!r}")
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/delay", "0")
        conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.mode == "client" and self.connect:
            # keep retrying while the router comes up instead of failing at once
            conf.insert_json5("connect/timeout_ms", "10000")
        for k, v in self.extra.items():
            conf.insert_json5(k, json.dumps(v))
        return conf


class _ZSub(Subscription):
    def __init__(self, inner: Any) -> None:
        self._inner: Any = inner

    def close(self) -> None:
        if self._inner is not None:
            with contextlib.suppress(Exception):  # the session may already be closed
                self._inner.undeclare()
            self._inner = None


class ZenohTransport(Transport):
    """One Zenoh session (one per process); handlers run on ``loop``."""

    def __init__(self, config: ZenohConfig, loop: asyncio.AbstractEventLoop) -> None:
        global _log_ready
        if not _log_ready:
            zenoh.init_log_from_env_or("error")
            _log_ready = True
        self.config = config
        self.loop = loop
        self.counters = TransportCounters()
        self.session: Any = zenoh.open(config.to_zenoh())
        self._pubs: dict[str, Any] = {}
        self._inbox: collections.deque[tuple[FrameHandler, str, bytes]] = collections.deque()
        self._lock = threading.Lock()
        self._subs: list[_ZSub] = []
        self._closed = False

    # ------------------------------------------------------------ publishing
    def publish(self, key: str, data: bytes) -> None:
        pub = self._pubs.get(key)
        try:
            if pub is None:
                pub = self._pubs[key] = self.session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.BLOCK, express=False)
            pub.put(data)
        except Exception as err:  # a closed session or a refused put: count, never raise
            self.counters.dropped += 1
            log.warning("zenoh put on %s failed: %s", key, err)
            return
        self.counters.published += 1
        self.counters.bytes_published += len(data)

    def forget_publisher(self, key: str) -> None:
        """Undeclare the cached publisher of ``key`` (a cell nobody local sends on any more)."""
        pub = self._pubs.pop(key, None)
        if pub is not None:
            pub.undeclare()

    # ----------------------------------------------------------- subscribing
    def subscribe(self, key_expr: str, handler: FrameHandler) -> Subscription:
        inbox, lock = self._inbox, self._lock

        def on_sample(sample: Any) -> None:  # Zenoh thread: copy out, queue, return
            item = (handler, str(sample.key_expr), sample.payload.to_bytes())
            with lock:
                wake = not inbox
                inbox.append(item)
            if wake:  # one loop wake-up per burst of samples, not one per sample
                with contextlib.suppress(RuntimeError):  # loop closed: shutting down
                    self.loop.call_soon_threadsafe(self._drain)

        sub = _ZSub(self.session.declare_subscriber(key_expr, on_sample))
        self._subs.append(sub)
        return sub

    def _drain(self) -> None:
        """On the loop: run the handlers of everything queued since the last drain."""
        with self._lock:
            items = list(self._inbox)
            self._inbox.clear()
        self.counters.received += len(items)
        for handler, key, data in items:
            try:
                handler(key, data)
            except Exception:  # a handler bug must not stop delivery to the others
                log.exception("handler for %s raised", key)

    # ------------------------------------------------------------ liveliness
    def declare_token(self, key: str) -> Subscription:
        tok = _ZSub(self.session.liveliness().declare_token(key))
        self._subs.append(tok)
        return tok

    def subscribe_liveliness(self, key_expr: str, handler: LivelinessHandler) -> Subscription:
        loop = self.loop

        def on_sample(sample: Any) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(handler, str(sample.key_expr), alive)

        sub = _ZSub(self.session.liveliness().declare_subscriber(key_expr, on_sample,
                                                                 history=True))
        self._subs.append(sub)
        return sub

    def alive_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """A liveliness query: blocks (at most ``timeout_s``) until the network answered."""
        keys = set()
        for reply in self.session.liveliness().get(key_expr, timeout=timeout_s):
            ok = getattr(reply, "ok", None)
            if ok is not None:
                keys.add(str(ok.key_expr))
        return sorted(keys)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for s in reversed(self._subs):
            s.close()
        self._subs.clear()
        for p in self._pubs.values():
            with contextlib.suppress(Exception):
                p.undeclare()
        self._pubs.clear()
        self.session.close()


def run_router(listen: Sequence[str], stop: threading.Event) -> None:
    """Run a plain Zenoh router (no swarm code) until ``stop`` is set: a meeting point
    for ``swarm run --connect`` and ``swarm host --connect`` on several machines."""
    zenoh.init_log_from_env_or("error")
    with zenoh.open(ZenohConfig(mode="router", listen=tuple(listen)).to_zenoh()):
        stop.wait()
