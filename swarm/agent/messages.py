"""Message schemas and their codec.

An algorithm declares its messages as ``NamedTuple`` classes. On the wire a
message is ``[tag, field, ...]`` inside a frame body (msgpack); on receipt it
is validated against the declared schema with pydantic, and anything that does
not fit raises :class:`MessageError`, which the host counts and drops.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

from pydantic import TypeAdapter, ValidationError


class MessageError(ValueError):
    """A frame body that does not decode to one of the algorithm's messages."""


class Beacon(NamedTuple):
    """An agent's state, broadcast at the start of every epoch (docs/spec.md §4.1)."""

    id: int
    kind: int
    x: float
    y: float
    power: float
    full_power: float
    speed: float
    charge_rate: float
    busy: bool
    uptime: float
    downtime: float


class MessageCodec:
    """Packs and validates the messages of one algorithm."""

    def __init__(self, types: Sequence[type[Any]]) -> None:
        self._by_tag: dict[str, tuple[type[Any], TypeAdapter[Any]]] = {}
        for t in types:
            if not (isinstance(t, type) and issubclass(t, tuple) and hasattr(t, "_fields")):
                raise TypeError(f"message type {t!r} must be a NamedTuple class")
            self._by_tag[t.__name__] = (t, TypeAdapter(t))

    def pack(self, msg: Any) -> list[Any]:
        tag = type(msg).__name__
        if tag not in self._by_tag:
            raise MessageError(f"message type {tag} is not declared by this algorithm")
        return [tag, *msg]

    def unpack(self, body: Any) -> Any:
        if not isinstance(body, list | tuple) or not body or not isinstance(body[0], str):
            raise MessageError(f"body is not [tag, fields...]: {body!r:.80}")
        entry = self._by_tag.get(body[0])
        if entry is None:
            raise MessageError(f"unknown message tag {body[0]!r:.40}")
        cls, adapter = entry
        if len(body) - 1 != len(cls._fields):
            raise MessageError(f"{body[0]} needs {len(cls._fields)} fields, got {len(body) - 1}")
        try:
            return adapter.validate_python(body[1:])
        except ValidationError as err:
            raise MessageError(f"{body[0]}: {err.errors()[0]['msg']}") from None
