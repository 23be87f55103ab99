"""Reading a file someone handed over: text that must be UTF-8, JSON that must be strict.

Every reader of a user's or a run folder's file goes through here, so every failure reads
the same way: one :class:`FileFormatError` (a ValueError) whose message starts with the
file's path and says what is wrong with it -- not UTF-8 (a UTF-16 file says so), too large,
not JSON (the line and column), a JSON constant strict JSON does not have (``NaN``,
``Infinity``), nested too deeply -- never a bare codec or parser message that names no file.
"""

from __future__ import annotations

import json
from itertools import accumulate
from pathlib import Path
from typing import Any

#: nesting that no document swarm reads needs (a scenario's ``meta`` included): deeper
#: JSON is refused when read, before a validator or a serializer recurses into it
MAX_JSON_DEPTH = 64


class FileFormatError(ValueError):
    """A file that cannot be read as what it should be; the message starts with its path."""


def read_bytes(path: str | Path, *, what: str = "file", max_bytes: int | None = None) -> bytes:
    """The bytes of ``path`` (at most ``max_bytes``, checked before reading)."""
    p = Path(path)
    try:
        if max_bytes is not None:
            size = p.stat().st_size
            if size > max_bytes:
                raise FileFormatError(f"{p}: {size:,} bytes; a {what} is at most "
                                      f"{max_bytes:,} bytes")
        return p.read_bytes()
    except IsADirectoryError:
        raise FileFormatError(f"{p}: is a folder, expected a {what}") from None
    except FileNotFoundError:
        raise FileFormatError(f"{p}: no such {what}") from None
    except OSError as err:
        raise FileFormatError(f"{p}: cannot read the {what} ({err.strerror})") from None


def decode(data: bytes, where: str | Path) -> str:
    """``data`` as UTF-8 text (a leading byte-order mark dropped)."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise FileFormatError(f"{where}: UTF-16 text; save it as UTF-8")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise FileFormatError(f"{where}: not UTF-8 text (byte {err.start}: "
                              f"{data[err.start:err.start + 1]!r})") from None


def read_text(path: str | Path, *, what: str = "file", max_bytes: int | None = None) -> str:
    """The UTF-8 text of ``path``."""
    return decode(read_bytes(path, what=what, max_bytes=max_bytes), path)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number (strict JSON has no NaN or Infinity)")


def depth(doc: Any) -> int:
    """How deeply ``doc``'s lists and objects nest (a number or string: 0), walked without
    recursion."""
    deepest, todo = 0, [(doc, 1)]
    while todo:
        v, d = todo.pop()
        if isinstance(v, dict):
            v = list(v.values())
        if isinstance(v, list):
            deepest = max(deepest, d)
            todo.extend((x, d + 1) for x in v if isinstance(x, dict | list))
    return deepest


#: outside its strings, JSON text is ASCII: every character but the brackets deleted
_BRACKETS_ONLY = {c: None for c in range(128) if chr(c) not in "[]{}"}
_STEP = {"[": 1, "{": 1, "]": -1, "}": -1}


def text_depth(text: str) -> int:
    """:func:`depth` of the document that valid JSON ``text`` holds, read from the text:
    escaped backslashes and quotes dropped, every quote left opens or closes a string,
    and outside the strings the deepest run of open brackets is the nesting. Tens of
    times faster than walking the parsed document (a run's negotiation record is tens of
    megabytes)."""
    bare = text.replace("\\\\", "").replace('\\"', "")
    outside = "".join(bare.split('"')[::2])
    return max(accumulate(map(_STEP.__getitem__, outside.translate(_BRACKETS_ONLY))),
               default=0)


def check_depth(doc: Any, where: str | Path, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """``doc`` if its nesting is at most ``max_depth``; else a FileFormatError."""
    d = depth(doc)
    if d > max_depth:
        raise FileFormatError(f"{where}: JSON nested {d} deep; at most {max_depth}")
    return doc


def parse_json(text: str, where: str | Path, *, max_depth: int | None = MAX_JSON_DEPTH
               ) -> Any:
    """Strict JSON (no NaN or Infinity), nested at most ``max_depth`` (None: unchecked)."""
    try:
        doc = json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as err:
        raise FileFormatError(f"{where}: not valid JSON at line {err.lineno} column "
                              f"{err.colno}: {err.msg}") from None
    except RecursionError:
        raise FileFormatError(f"{where}: JSON nested too deeply to read") from None
    except ValueError as err:  # a NaN constant, an integer literal of over 4300 digits
        raise FileFormatError(f"{where}: unreadable JSON value: {err}") from None
    if max_depth is not None and (d := text_depth(text)) > max_depth:
        raise FileFormatError(f"{where}: JSON nested {d} deep; at most {max_depth}")
    return doc


def read_json(path: str | Path, *, what: str = "file", max_bytes: int | None = None,
              max_depth: int | None = MAX_JSON_DEPTH) -> Any:
    """The strict JSON document in ``path``."""
    return parse_json(read_text(path, what=what, max_bytes=max_bytes), path,
                      max_depth=max_depth)


def read_json_object(path: str | Path, *, what: str = "file", max_bytes: int | None = None,
                     max_depth: int | None = MAX_JSON_DEPTH) -> dict[str, Any]:
    """The strict JSON object (not a list, a number or null) in ``path``."""
    doc = read_json(path, what=what, max_bytes=max_bytes, max_depth=max_depth)
    if not isinstance(doc, dict):
        shown = "null" if doc is None else type(doc).__name__.replace("list", "a list")
        raise FileFormatError(f"{path}: expected a JSON object (a {what}), got {shown}")
    return doc
