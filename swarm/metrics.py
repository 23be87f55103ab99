"""Run metrics (docs/spec.md §8): coupling strength (Eq. 26), schedule digest, summaries."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from swarm.agent.actions import Action


def circle_intersection_area(d: NDArray[np.float64], r1: NDArray[np.float64],
                             r2: NDArray[np.float64]) -> NDArray[np.float64]:
    """Exact area of the intersection of circles with radii r1, r2 at centre distance d."""
    d, r1, r2 = np.broadcast_arrays(np.asarray(d, float), np.asarray(r1, float),
                                    np.asarray(r2, float))
    out = np.zeros(d.shape)
    inside = d <= np.abs(r1 - r2)
    out[inside] = math.pi * np.minimum(r1, r2)[inside] ** 2
    lens = ~inside & (d < r1 + r2)
    if lens.any():
        dd, a, b = d[lens], r1[lens], r2[lens]
        c1 = np.clip((dd**2 + a**2 - b**2) / (2 * dd * a), -1.0, 1.0)
        c2 = np.clip((dd**2 + b**2 - a**2) / (2 * dd * b), -1.0, 1.0)
        k = (-dd + a + b) * (dd + a - b) * (dd - a + b) * (dd + a + b)
        out[lens] = a**2 * np.arccos(c1) + b**2 * np.arccos(c2) - 0.5 * np.sqrt(np.maximum(k, 0))
    return out


def coupling_strength(xy: NDArray[np.float64], radius: NDArray[np.float64]) -> float:
    """Eq. 26: mean over agent pairs of |Cover_i ∩ Cover_j| / |Cover_i ∪ Cover_j|."""
    n = len(xy)
    if n < 2:
        return 0.0
    iu, ju = np.triu_indices(n, k=1)
    d = np.hypot(xy[iu, 0] - xy[ju, 0], xy[iu, 1] - xy[ju, 1])
    r1, r2 = radius[iu], radius[ju]
    inter = circle_intersection_area(d, r1, r2)
    union = math.pi * (r1**2 + r2**2) - inter
    return float(np.sum(inter / union) / (n * (n - 1) / 2))


def schedule_digest(commits: Iterable[tuple[int, int, Action]]) -> str:
    """SHA-256 over every (epoch, agent, action) commit, in sorted order."""
    h = hashlib.sha256()
    for epoch, agent, act in sorted(commits, key=lambda c: (c[0], c[1])):
        h.update(f"{epoch}:{agent}:{int(act.kind)}:{act.point};".encode())
    return h.hexdigest()


def percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, float), q)) if len(values) else 0.0


def mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if len(values) else 0.0
