"""An algorithm's own measurements, from its agents to ``result.json``.

An agent may report figures for the epoch (:meth:`Algorithm.figures`): a nested map whose
leaves are numbers (counts, summed over agents and hosts) or lists of samples (joined).
The host merges its agents' figures, a networked host sends them in its epoch report, the
world merges the hosts', and the run keeps the epoch's summary in its epoch entry and the
merge of every epoch's figures, summarized, in ``decision``. A summary keeps the numbers
and turns a list ``x`` into ``x_p50`` and ``x_p99`` (the samples themselves are left out):
the ``llm`` algorithm's ``{"llm": {"requests": 3, "answer_s": [...]}}`` becomes
``decision.llm = {"requests": 3, "answer_s_p50": ..., "answer_s_p99": ...}``.

Figures from the network are checked (:func:`check`): bounded depth, keys, breadth and
samples, finite numbers only.
"""

from __future__ import annotations

import math
from typing import Any

from swarm.metrics import percentile

MAX_DEPTH = 4
MAX_KEYS = 64
MAX_KEY_CHARS = 64
MAX_SAMPLES = 1_000_000

Figures = dict[str, Any]


def merge(into: Figures, other: Figures) -> Figures:
    """Add ``other`` into ``into`` (numbers summed, lists joined, maps merged); returns it."""
    for k, v in other.items():
        cur = into.get(k)
        if isinstance(v, dict):
            into[k] = merge(cur if isinstance(cur, dict) else {}, v)
        elif isinstance(v, list):
            into[k] = [*(cur if isinstance(cur, list) else []), *v]
        else:
            into[k] = (cur if isinstance(cur, int | float) else 0) + v
    return into


def summary(fig: Figures) -> Figures:
    """Numbers kept, maps summarized, a list ``x`` as ``x_p50`` and ``x_p99``."""
    out: Figures = {}
    for k, v in sorted(fig.items()):
        if isinstance(v, dict):
            out[k] = summary(v)
        elif isinstance(v, list):
            out[f"{k}_p50"] = percentile(v, 50)
            out[f"{k}_p99"] = percentile(v, 99)
        else:
            out[k] = v
    return out


def check(obj: Any, depth: int = 0) -> Figures:
    """``obj`` as figures, or ValueError naming what is wrong (for figures off the wire)."""
    if not isinstance(obj, dict):
        raise ValueError("figures must be a map")
    if depth >= MAX_DEPTH or len(obj) > MAX_KEYS:
        raise ValueError(f"figures nest deeper than {MAX_DEPTH} or have over {MAX_KEYS} keys")
    out: Figures = {}
    for k, v in obj.items():
        if not isinstance(k, str) or not 0 < len(k) <= MAX_KEY_CHARS:
            raise ValueError(f"bad figure name {k!r:.40}")
        if isinstance(v, dict):
            out[k] = check(v, depth + 1)
        elif isinstance(v, list | tuple):
            if len(v) > MAX_SAMPLES or not all(_number(x) for x in v):
                raise ValueError(f"figure {k}: not a bounded list of finite numbers")
            out[k] = [float(x) for x in v]
        elif _number(v):
            out[k] = v
        else:
            raise ValueError(f"figure {k}: not a finite number")
    return out


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
