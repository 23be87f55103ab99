"""Which column holds what: given by name or by number, else detected from the header.

Detection knows names in several languages (:data:`LAT_NAMES`, :data:`LON_NAMES`,
:data:`TIME_NAMES`), compared after lower-casing and dropping everything but letters
and digits (``Breite (°)`` -> ``breite``). It tries, in order: a header equal to a
name; a header holding a name as a word (``pickup_latitude``); a bare ``y`` / ``x``
header. When it finds nothing, the error lists what it tried. Columns can always
be named by their number (1-based), which is the only way for a headerless file.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from scenarios.model import ScenarioError

#: Latitude column names: English, Spanish/Portuguese, Italian, French, German, Dutch, Polish,
#: Turkish (after normalization: ``länge`` becomes ``lnge``, so both spellings are listed).
LAT_NAMES = ("lat", "latitude", "latitud", "latitudine", "breite", "breitengrad", "geobreite",
             "breedte", "breedtegraad", "szerokosc", "enlem", "wgs84lat", "latdeg")
LON_NAMES = ("lon", "lng", "long", "longitude", "longitud", "longitudine", "laenge", "lnge",
             "laengengrad", "lngengrad", "geolaenge", "lengte", "lengtegraad", "dlugosc",
             "boylam", "wgs84lon", "londeg")
TIME_NAMES = ("time", "timestamp", "datetime", "fecha", "hora", "fechahora", "zeit", "zeitpunkt",
              "zeitstempel", "datum", "heure", "horodatage", "orario", "tempo", "tijd", "czas")
#: Last resort, compared exactly: a plane's axes as latitude/longitude columns.
LAT_AXIS, LON_AXIS = ("y",), ("x",)

# kept for callers of the older names
_LAT_NAMES, _LON_NAMES, _TIME_NAMES = LAT_NAMES, LON_NAMES, TIME_NAMES

#: How much of a header a message quotes: a file that is not a table (JSON read as CSV)
#: has one "column" of the whole first line.
QUOTE_CHARS = 40
QUOTE_COLUMNS = 12


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _tokens(name: str) -> set[str]:
    return set(re.split(r"[^a-z0-9]+", name.lower())) - {""}


def short(text: str, limit: int = QUOTE_CHARS) -> str:
    """``text`` quoted, cut to ``limit`` characters."""
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


def describe_columns(header: Sequence[str]) -> str:
    """The columns for a message: numbered, each name and the list cut short."""
    shown = [f"{i + 1}={short(h)}" for i, h in enumerate(header[:QUOTE_COLUMNS])]
    more = f" and {len(header) - QUOTE_COLUMNS} more" if len(header) > QUOTE_COLUMNS else ""
    return ", ".join(shown) + more


def column_by_number(header: Sequence[str], given: str, role: str, source: str,
                     flag: str) -> int | None:
    """The 0-based index of a column given by its 1-based number (None: not a number)."""
    text = given.strip().lstrip("#")
    if not text.isdigit():
        return None
    k = int(text)
    if not 1 <= k <= len(header):
        raise ScenarioError(f"{source}: column number {k} for {role} ({flag}) is out of range: "
                            f"the file has {len(header)} columns")
    return k - 1


def _find_column(header: Sequence[str], given: str | None, role: str, names: tuple[str, ...],
                 source: str, flag: str, axis: tuple[str, ...] = ()) -> int | None:
    """Index of the column for ``role``: the given name or number, else a detected one.

    Detection: a header whose normalized name is one of ``names``; else one that
    has one of them as a word; else one exactly named as in ``axis``. Several
    candidates at the first tier that has any is an error naming them (the caller
    passes ``flag`` to choose); none returns None.
    """
    if given is not None:
        for i, h in enumerate(header):
            if h.strip() == given.strip():
                return i
        lowered = [i for i, h in enumerate(header) if h.strip().lower() == given.strip().lower()]
        if len(lowered) == 1:
            return lowered[0]
        by_number = column_by_number(header, given, role, source, flag)
        if by_number is not None:
            return by_number
        raise ScenarioError(f"{source}: no column {short(given)} for {role} ({flag}); "
                            f"columns are: {describe_columns(header)}")
    exact = [i for i, h in enumerate(header) if _norm(h) in names]
    cands = exact or [i for i, h in enumerate(header) if _tokens(h) & set(names)]
    if not cands and axis:
        cands = [i for i, h in enumerate(header) if _norm(h) in axis]
    if len(cands) > 1:
        raise ScenarioError(f"{source}: several columns could be the {role}: "
                            f"{', '.join(short(header[i]) for i in cands)}; choose one with {flag}")
    return cands[0] if cands else None


def not_found(source: str, role: str, flag: str, names: tuple[str, ...],
              axis: tuple[str, ...], header: Sequence[str]) -> ScenarioError:
    """The error for a column that detection did not find: what it tried, what there is."""
    tried = ", ".join((*names, *axis))
    return ScenarioError(f"{source}: found no {role} column ({flag} NAME or {flag} NUMBER); "
                         f"tried the names {tried}; columns are: {describe_columns(header)}")
