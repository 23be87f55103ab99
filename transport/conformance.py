"""The transport conformance kit: what every :class:`~transport.base.Transport` must do,
checked with plain publish / subscribe / liveliness, nothing above the transport.

Run it on your own transport (each check is a coroutine; run them on the loop your
transport hands its callbacks to)::

    from transport.conformance import check_transport
    await check_transport(lambda: MyTransport(...))   # raises TransportConformanceError

A transport must

* deliver the bytes published on a key, unchanged, to every subscription whose key
  expression matches it (exact keys, ``*`` for one chunk, ``**`` for any number), in the
  order one publisher put them, and to nobody else;
* stop delivering to a subscription once it is closed;
* (with liveliness) show a subscriber every matching token, those declared before it
  subscribed too, and the token's end when it is closed; answer ``alive_tokens``.

``pump`` is called whenever a check waits for deliveries: a transport that delivers
only when told (the in-memory one without a loop, ``flush``) passes it.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from transport.base import Transport

TransportFactory = Callable[[], Transport]


class TransportConformanceError(AssertionError):
    """One or more transport checks failed; the message names each."""


class _Inbox:
    def __init__(self) -> None:
        self.got: list[tuple[str, bytes]] = []
        self.alive: list[tuple[str, bool]] = []
        self.changed = asyncio.Event()

    def frame(self, key: str, data: bytes) -> None:
        self.got.append((key, data))
        self.changed.set()

    def token(self, key: str, alive: bool) -> None:
        self.alive.append((key, alive))
        self.changed.set()

    async def until(self, done: Callable[[], bool], pump: Callable[[], None],
                    timeout_s: float) -> bool:
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout_s
        pump()
        while not done():
            self.changed.clear()
            left = end - loop.time()
            if left <= 0:
                return False
            try:
                await asyncio.wait_for(self.changed.wait(), left)
            except TimeoutError:
                return done()
            pump()
        return True


async def check_publish_subscribe(t: Transport, pump: Callable[[], None] = lambda: None,
                                  timeout_s: float = 10.0) -> None:
    """Exact and wildcard subscriptions get exactly the matching payloads, unchanged and in
    order; a closed subscription gets nothing more."""
    exact, one, many, other = _Inbox(), _Inbox(), _Inbox(), _Inbox()
    subs = [t.subscribe("kit/a/b", exact.frame), t.subscribe("kit/*/b", one.frame),
            t.subscribe("kit/**", many.frame), t.subscribe("kit/x/y", other.frame)]
    sent = [("kit/a/b", bytes([k]) * (k + 1)) for k in range(20)] + [("kit/c/b", b"\x00\xff"),
                                                                        ("kit/a/b/c", b"deep")]
    for key, data in sent:
        t.publish(key, data)
    errors = []
    if not await many.until(lambda: len(many.got) >= len(sent), pump, timeout_s):
        errors.append(f"kit/** got {len(many.got)} of {len(sent)} payloads")
    await exact.until(lambda: len(exact.got) >= 20, pump, timeout_s)
    await one.until(lambda: len(one.got) >= 21, pump, timeout_s)
    if exact.got != sent[:20]:
        errors.append("an exact subscription did not get the payloads unchanged, in order")
    if one.got != sent[:21]:
        errors.append("'*' did not match exactly one chunk")
    if many.got != sent:
        errors.append("'**' did not get every payload under its prefix, in order")
    if other.got:
        errors.append(f"a subscription on another key got {len(other.got)} payloads")
    subs[0].close()
    t.publish("kit/a/b", b"after close")
    await many.until(lambda: len(many.got) > len(sent), pump, timeout_s)
    if len(exact.got) != 20:
        errors.append("a closed subscription still got a payload")
    for s in subs[1:]:
        s.close()
    if errors:
        raise TransportConformanceError("; ".join(errors))


async def check_liveliness(t: Transport, pump: Callable[[], None] = lambda: None,
                           timeout_s: float = 10.0) -> None:
    """Tokens are seen by later and earlier subscribers, their end too, and listed."""
    before = t.declare_token("kit/alive/one")
    seen = _Inbox()
    sub = t.subscribe_liveliness("kit/alive/*", seen.token)
    errors = []
    if not await seen.until(lambda: ("kit/alive/one", True) in seen.alive, pump, timeout_s):
        errors.append("a token declared before the subscription was not seen")
    after = t.declare_token("kit/alive/two")
    if not await seen.until(lambda: ("kit/alive/two", True) in seen.alive, pump, timeout_s):
        errors.append("a token declared after the subscription was not seen")
    alive = t.alive_tokens("kit/alive/*", timeout_s)
    if sorted(alive) != ["kit/alive/one", "kit/alive/two"]:
        errors.append(f"alive_tokens listed {sorted(alive)}")
    before.close()
    if not await seen.until(lambda: ("kit/alive/one", False) in seen.alive, pump, timeout_s):
        errors.append("the end of a closed token was not seen")
    after.close()
    sub.close()
    if errors:
        raise TransportConformanceError("; ".join(errors))


async def check_transport(make: TransportFactory, pump: Callable[[Transport], None] | None = None,
                          *, liveliness: bool = True, timeout_s: float = 10.0) -> None:
    """Every check, each on a fresh transport from ``make``; one error naming each failure."""
    failures = []
    checks = [check_publish_subscribe] + ([check_liveliness] if liveliness else [])
    for check in checks:
        t = make()

        def pumped(t: Transport = t) -> None:
            if pump is not None:
                pump(t)
        try:
            await check(t, pumped, timeout_s)
        except TransportConformanceError as err:
            failures.append(f"{check.__name__}: {err}")
        finally:
            t.close()
    if failures:
        raise TransportConformanceError(f"{len(failures)} transport check(s) failed: "
                                        + " | ".join(failures))
