"""Which column holds what: given by name or by number, else detected from the header."""

from __future__ import annotations

import re
from collections.abc import Sequence

from scenarios.model import ScenarioError


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _tokens(name: str) -> set[str]:
    return set(re.split(r"[^a-z0-9]+", name.lower())) - {""}


_LAT_NAMES = ("lat", "latitude")
_LON_NAMES = ("lon", "lng", "long", "longitude")
_TIME_NAMES = ("time", "timestamp", "datetime")


def _find_column(header: Sequence[str], given: str | None, role: str, names: tuple[str, ...],
                 source: str, flag: str) -> int | None:
    """Index of the column for ``role``: the given name, else a detected one.

    Detection: a header whose normalized name is one of ``names``; else one that
    has one of them as a word. Several candidates for a required column is an
    error naming them (the caller passes ``flag`` to choose); none returns None.
    """
    if given is not None:
        for i, h in enumerate(header):
            if h.strip() == given.strip():
                return i
        lowered = [i for i, h in enumerate(header) if h.strip().lower() == given.strip().lower()]
        if len(lowered) == 1:
            return lowered[0]
        raise ScenarioError(f"{source}: no column {given!r} for {role} ({flag}); "
                            f"columns are: {', '.join(repr(h) for h in header)}")
    exact = [i for i, h in enumerate(header) if _norm(h) in names]
    cands = exact or [i for i, h in enumerate(header) if _tokens(h) & set(names)]
    if len(cands) > 1:
        raise ScenarioError(f"{source}: several columns could be the {role}: "
                            f"{', '.join(repr(header[i]) for i in cands)}; choose one with {flag}")
    return cands[0] if cands else None

