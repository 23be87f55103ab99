"""An in-memory transport: the same interface as the network ones, for fast deterministic
runs and for tests.

Two ways to deliver. Without a loop, frames published between two :meth:`flush` calls
are delivered at the flush, in publication order, to every matching subscription
(lockstep runtimes flush once per phase). With an event loop, every publish is handed
to the loop (``call_soon``), as the Zenoh transport hands each sample over from its
threads; under a virtual-time loop a networked runtime then runs deterministically.
Liveliness tokens behave as Zenoh's: subscribers see current tokens at once
(history) and every later appearance and disappearance (a key held twice ends when the
last holder closes it). A query is answered at once by every matching queryable. Nothing is ever dropped,
except by an optional ``drop`` filter that tests use to make a link fail.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from transport.base import (
    FrameHandler,
    LivelinessHandler,
    QueryHandler,
    Subscription,
    Transport,
    TransportCounters,
    key_matches,
)

if TYPE_CHECKING:
    import asyncio


class _Once(Subscription):
    """Closed at most once: the bus forgets it at the first :meth:`close`."""

    open = True

    def close(self) -> None:
        if self.open:
            self.open = False
            self._forget()

    def _forget(self) -> None:
        raise NotImplementedError


class _MemSub(_Once):
    def __init__(self, bus: MemoryTransport, key_expr: str, handler: FrameHandler) -> None:
        self.bus, self.key_expr, self.handler = bus, key_expr, handler

    def _forget(self) -> None:
        self.bus._remove(self)


class _Token(_Once):
    def __init__(self, bus: MemoryTransport, key: str) -> None:
        self.bus, self.key = bus, key

    def _forget(self) -> None:
        self.bus._token_gone(self)


class _LiveSub(Subscription):
    def __init__(self, bus: MemoryTransport, key_expr: str, handler: LivelinessHandler) -> None:
        self.bus, self.key_expr, self.handler = bus, key_expr, handler

    def close(self) -> None:
        if self in self.bus._live_subs:
            self.bus._live_subs.remove(self)


class _Queryable(_Once):
    def __init__(self, bus: MemoryTransport, key: str, answer: QueryHandler) -> None:
        self.bus, self.key, self.answer = bus, key, answer

    def _forget(self) -> None:
        if self in self.bus._queryables:
            self.bus._queryables.remove(self)


class MemoryTransport(Transport):
    """One in-process bus; several "sessions" may share it (see :meth:`session`)."""

    def __init__(self, loop: asyncio.AbstractEventLoop | None = None,
                 drop: Callable[[str, bytes], bool] | None = None) -> None:
        self.counters = TransportCounters()
        self.loop = loop
        self.drop = drop
        self._exact: dict[str, list[_MemSub]] = {}  # subscriptions on a key without wildcards
        self._wild: list[_MemSub] = []
        self._match: dict[tuple[str, str], bool] = {}
        self._pending: list[tuple[str, bytes]] = []
        self._tokens: list[_Token] = []
        self._live_subs: list[_LiveSub] = []
        self._queryables: list[_Queryable] = []

    # ------------------------------------------------------------- frames
    def publish(self, key: str, data: bytes) -> None:
        self.counters.published += 1
        self.counters.bytes_published += len(data)
        if self.drop is not None and self.drop(key, data):
            self.counters.dropped += 1
            return
        if self.loop is not None:
            self.loop.call_soon(self._deliver, key, data)
        else:
            self._pending.append((key, data))

    def subscribe(self, key_expr: str, handler: FrameHandler) -> Subscription:
        sub = _MemSub(self, key_expr, handler)
        if "*" in key_expr:
            self._wild.append(sub)
        else:
            self._exact.setdefault(key_expr, []).append(sub)
        return sub

    def _remove(self, sub: _MemSub) -> None:
        # (a bus closed meanwhile has forgotten every subscription already)
        if "*" in sub.key_expr:
            if sub in self._wild:
                self._wild.remove(sub)
            return
        subs = self._exact.get(sub.key_expr, [])
        if sub in subs:
            subs.remove(sub)
            if not subs:
                del self._exact[sub.key_expr]

    def flush(self) -> int:
        """Deliver everything published since the last flush; return the frame count."""
        pending, self._pending = self._pending, []
        for key, data in pending:
            self._deliver(key, data)
        return len(pending)

    def _deliver(self, key: str, data: bytes) -> None:
        targets = list(self._exact.get(key, ()))
        for sub in self._wild:
            hit = self._match.get((sub.key_expr, key))
            if hit is None:
                hit = self._match[(sub.key_expr, key)] = key_matches(sub.key_expr, key)
            if hit:
                targets.append(sub)
        for sub in targets:
            if sub.open:
                self.counters.received += 1
                sub.handler(key, data)

    # --------------------------------------------------------- liveliness
    def declare_token(self, key: str) -> Subscription:
        tok = _Token(self, key)
        self._tokens.append(tok)
        for s in list(self._live_subs):
            if key_matches(s.key_expr, key):
                self._notify(s, key, True)
        return tok

    def _token_gone(self, tok: _Token) -> None:
        if tok not in self._tokens:
            return
        self._tokens.remove(tok)
        if any(t.key == tok.key for t in self._tokens):
            return
        for s in list(self._live_subs):
            if key_matches(s.key_expr, tok.key):
                self._notify(s, tok.key, False)

    def subscribe_liveliness(self, key_expr: str, handler: LivelinessHandler) -> Subscription:
        sub = _LiveSub(self, key_expr, handler)
        self._live_subs.append(sub)
        for key in sorted({t.key for t in self._tokens}):
            if key_matches(key_expr, key):
                self._notify(sub, key, True)
        return sub

    def alive_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        return sorted({t.key for t in self._tokens if key_matches(key_expr, t.key)})

    # ------------------------------------------------------------ queries
    def declare_queryable(self, key: str, answer: QueryHandler) -> Subscription:
        q = _Queryable(self, key, answer)
        self._queryables.append(q)
        return q

    def query(self, key_expr: str, payload: bytes = b"", timeout_s: float = 1.0) -> list[bytes]:
        """Every matching queryable answers at once, in the order they were declared."""
        replies = []
        for q in list(self._queryables):
            if q.open and key_matches(key_expr, q.key):
                reply = q.answer(payload)
                if reply is not None:
                    replies.append(reply)
        return replies

    def _notify(self, sub: _LiveSub, key: str, alive: bool) -> None:
        if self.loop is not None:
            self.loop.call_soon(sub.handler, key, alive)
        else:
            sub.handler(key, alive)

    def close(self) -> None:
        self._exact.clear()
        self._wild.clear()
        self._pending.clear()
        for t in list(self._tokens):
            t.close()
        self._live_subs.clear()
        for q in list(self._queryables):
            q.close()
