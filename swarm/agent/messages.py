"""Message schemas and their codec.

An algorithm declares its messages as ``NamedTuple`` classes. On the wire a
message is ``[tag, field, ...]`` inside a frame body (msgpack); on receipt it
is validated against the declared schema with pydantic, and anything that does
not fit raises :class:`MessageError`, which the host counts and drops.

The schema is bounded: an ``int`` field takes only an int (no bool, float or
string) within ``±MAX_MESSAGE_INT``, a ``float`` field only a finite int or float
within ``±MAX_MESSAGE_FLOAT``, a ``bool`` only a bool, a ``str`` at most
``MAX_MESSAGE_STR`` characters, a ``tuple[X, ...]`` at most ``MAX_MESSAGE_ITEMS``
items. Field types are ``int``, ``float``, ``bool``, ``str``, ``tuple`` of those
(variadic or fixed) and ``X | None``. Sending validates too, so the codec never
emits a body that its own decoder would reject.
"""

from __future__ import annotations

import typing
from collections.abc import Sequence
from types import NoneType, UnionType
from typing import Annotated, Any, NamedTuple

from pydantic import Field, StrictBool, StrictStr, TypeAdapter, ValidationError
from pydantic import Strict as StrictMark

#: ints in a message body fit a signed 64-bit integer (numpy arrays, msgpack)
MAX_MESSAGE_INT = 2**63 - 1
#: floats in a message body are finite and at most this large in magnitude: far above any
#: km, minute or score of the model, and its square is still finite
MAX_MESSAGE_FLOAT = 1e15
#: items of one tuple field, characters of one string field
MAX_MESSAGE_ITEMS = 100_000
MAX_MESSAGE_STR = 1_000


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


_Int = Annotated[int, StrictMark(), Field(ge=-MAX_MESSAGE_INT, le=MAX_MESSAGE_INT)]
_Float = Annotated[float, StrictMark(), Field(allow_inf_nan=False, ge=-MAX_MESSAGE_FLOAT,
                                le=MAX_MESSAGE_FLOAT)]
_Str = Annotated[StrictStr, Field(max_length=MAX_MESSAGE_STR)]


def _bounded(tp: Any, where: str) -> Any:
    """The bounded pydantic type of a declared field type (see the module docstring)."""
    if tp is bool:
        return StrictBool
    if tp is int:
        return _Int
    if tp is float:
        return _Float
    if tp is str:
        return _Str
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return Annotated[tuple[_bounded(args[0], where), ...],  # type: ignore[misc]
                             Field(max_length=MAX_MESSAGE_ITEMS)]
        return tuple[tuple(_bounded(a, where) for a in args)]  # type: ignore[misc]
    if origin in (UnionType, typing.Union) and NoneType in args and len(args) == 2:
        inner = next(a for a in args if a is not NoneType)
        return _bounded(inner, where) | None
    raise TypeError(f"{where}: field type {tp!r} is not supported in messages (use int, "
                    f"float, bool, str, tuple of those, or X | None)")


class MessageCodec:
    """Packs and validates the messages of one algorithm."""

    def __init__(self, types: Sequence[type[Any]]) -> None:
        self._by_tag: dict[str, tuple[type[Any], TypeAdapter[Any]]] = {}
        for t in types:
            if not (isinstance(t, type) and issubclass(t, tuple) and hasattr(t, "_fields")):
                raise TypeError(f"message type {t!r} must be a NamedTuple class")
            hints = typing.get_type_hints(t)
            fields = tuple(_bounded(hints[f], f"{t.__name__}.{f}") for f in t._fields)
            self._by_tag[t.__name__] = (t, TypeAdapter(tuple[fields]))  # type: ignore[valid-type]

    def pack(self, msg: Any) -> list[Any]:
        """``[tag, field, ...]`` of a declared message; raises :class:`MessageError` if the
        type is not declared or a field is out of its bounds."""
        tag = type(msg).__name__
        entry = self._by_tag.get(tag)
        if entry is None or not isinstance(msg, entry[0]):
            raise MessageError(f"message type {tag} is not declared by this algorithm")
        try:
            entry[1].validate_python(tuple(msg))
        except ValidationError as err:
            raise MessageError(f"{tag}: {_first(err, entry[0])}") from None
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
            return cls(*adapter.validate_python(tuple(body[1:])))
        except ValidationError as err:
            raise MessageError(f"{body[0]}: {_first(err, cls)}") from None


def _first(err: ValidationError, cls: type[Any]) -> str:
    """The first problem, with the field's name: ``x: Input should be a finite number``."""
    e = err.errors()[0]
    loc = list(e["loc"])
    if loc and isinstance(loc[0], int) and loc[0] < len(cls._fields):
        loc[0] = cls._fields[loc[0]]
    where = ".".join(str(p) for p in loc)
    return f"{where}: {e['msg']}" if where else str(e["msg"])
