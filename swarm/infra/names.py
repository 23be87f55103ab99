"""'Did you mean ...?': the nearest valid name to a mistyped one, for one-line errors.

``hoas_paln`` for ``hoas-paln``, ``random1`` for ``random_1``, ``--limit_time`` for
``--limit-time``: case, ``_`` and ``-`` are ignored first, then the closest names by
:func:`difflib.get_close_matches` (at most three). And :func:`shown`: a value as a
one-line error quotes it, cut to a readable length.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def _norm(name: str) -> str:
    return name.lower().replace("_", "").replace("-", "")


def close_names(name: str, choices: Iterable[str], n: int = 3) -> list[str]:
    """The valid names nearest to ``name``, best first (none when nothing is near)."""
    options = list(dict.fromkeys(choices))
    exact = [c for c in options if _norm(c) == _norm(name)]
    if exact:
        return exact[:n]
    by_norm: dict[str, str] = {}
    for c in options:
        by_norm.setdefault(_norm(c), c)
    near = difflib.get_close_matches(_norm(name), list(by_norm), n=n, cutoff=0.75)
    return [by_norm[m] for m in near]


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` (or ``'x' or 'y'``) to put after the bad name in an
    error, or ``""`` when no valid name is near."""
    near = close_names(name, choices)
    if not near:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in near) + "?)"


#: at most this many characters of a value quoted in an error line
SHOWN_CHARS = 100


def shown(text: str, limit: int = SHOWN_CHARS) -> str:
    """``text`` (a value as an error quotes it: its repr or JSON) cut to ``limit``
    characters, with how long it was; a 100,000-character name is not echoed whole."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text):,} characters)"
