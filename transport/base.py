"""The transport interface: move opaque frames on key expressions. Nothing more.

A transport knows keys and bytes. It does not know agents, positions or
algorithms: the radio layer (:mod:`swarm.radio`) decides who hears what,
and the swarm's hosts turn frames into messages.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

FrameHandler = Callable[[str, bytes], None]
LivelinessHandler = Callable[[str, bool], None]
#: a queryable's answer to one query's payload: the reply's bytes, or None for no reply
QueryHandler = Callable[[bytes], "bytes | None"]


class TransportError(RuntimeError):
    """A transport that cannot open: a malformed endpoint, a port in use, no router at a
    ``connect`` endpoint. The message is one line and names the endpoint."""


@dataclass
class TransportCounters:
    published: int = 0
    bytes_published: int = 0
    received: int = 0
    dropped: int = 0  # lost by the transport itself (never by the radio model)


class Subscription(ABC):
    @abstractmethod
    def close(self) -> None: ...

    def forget_publisher(self, key: str) -> None:  # noqa: B027  (optional hook)
        """Release whatever the transport keeps for publishing on ``key`` (a cell nobody
        local sends on any more); publishing there again re-creates it."""


class Transport(ABC):
    """Publish bytes on a key; receive the bytes published on matching keys."""

    counters: TransportCounters

    @abstractmethod
    def publish(self, key: str, data: bytes) -> None: ...

    @abstractmethod
    def subscribe(self, key_expr: str, handler: FrameHandler) -> Subscription: ...

    @abstractmethod
    def close(self) -> None: ...

    def forget_publisher(self, key: str) -> None:  # noqa: B027  (optional hook)
        """Release whatever the transport keeps for publishing on ``key`` (a cell nobody
        local sends on any more); publishing there again re-creates it."""

    def declare_token(self, key: str) -> Subscription:
        """Announce this process as alive under ``key`` until the token is closed."""
        raise NotImplementedError(f"{type(self).__name__} has no liveliness")

    def subscribe_liveliness(self, key_expr: str, handler: LivelinessHandler) -> Subscription:
        """Call ``handler(key, alive)`` for every token matching ``key_expr`` (current ones too)."""
        raise NotImplementedError(f"{type(self).__name__} has no liveliness")

    def alive_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """The keys of the tokens matching ``key_expr`` alive now (asked of the network,
        waiting at most ``timeout_s``)."""
        raise NotImplementedError(f"{type(self).__name__} has no liveliness")

    def declare_queryable(self, key: str, answer: QueryHandler) -> Subscription:
        """Answer every query on ``key`` with ``answer(query payload)`` (no reply when it
        returns None) until closed. It may be called on another thread (Zenoh's): it must
        be quick and thread-safe."""
        raise NotImplementedError(f"{type(self).__name__} has no queries")

    def query(self, key_expr: str, payload: bytes = b"", timeout_s: float = 1.0) -> list[bytes]:
        """Ask every queryable matching ``key_expr``, with ``payload``; the replies that came
        within ``timeout_s`` (blocks): e.g. whether another world claims a run id."""
        raise NotImplementedError(f"{type(self).__name__} has no queries")


def key_matches(key_expr: str, key: str) -> bool:
    """Zenoh-style matching: ``*`` is one chunk, ``**`` any number of chunks (also none)."""
    return _match(key_expr.split("/"), key.split("/"))


def _match(pat: list[str], key: list[str]) -> bool:
    if not pat:
        return not key
    head = pat[0]
    if head == "**":
        return any(_match(pat[1:], key[i:]) for i in range(len(key) + 1))
    if not key:
        return False
    return (head == "*" or head == key[0]) and _match(pat[1:], key[1:])
