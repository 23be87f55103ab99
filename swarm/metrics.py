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


#: candidate pairs looked at per block of agents (bounds the memory of coupling_strength)
_PAIRS_PER_BLOCK = 4_000_000
#: agents up to which the coupling sums over every pair at once (no k-d tree, and no import
#: of SciPy's spatial package, for a swarm of a few hundred)
DENSE_AGENTS = 500


def coupling_strength(xy: NDArray[np.float64], radius: NDArray[np.float64]) -> float:
    """Eq. 26: mean over agent pairs of |Cover_i ∩ Cover_j| / |Cover_i ∪ Cover_j|.

    Up to :data:`DENSE_AGENTS` agents the sum runs over every pair at once
    (:func:`coupling_strength_dense`). Beyond, only pairs closer than ``r_i + r_j`` have a
    non-empty intersection, so it runs over the pairs a k-d tree finds, a block of agents
    at a time (:func:`coupling_strength_sparse`): memory grows with the pairs in range,
    never with n x n (100,000 agents fit), and the value is the one the sum over all
    n (n - 1) / 2 pairs gives.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    radius = np.asarray(radius, dtype=np.float64)
    if len(xy) <= DENSE_AGENTS:
        return coupling_strength_dense(xy, radius)
    return coupling_strength_sparse(xy, radius)


def coupling_strength_sparse(xy: NDArray[np.float64], radius: NDArray[np.float64]) -> float:
    """:func:`coupling_strength` over the pairs a k-d tree finds (any number of agents)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    radius = np.asarray(radius, dtype=np.float64)
    n = len(xy)
    if n < 2:
        return 0.0
    # imported here: SciPy's spatial package is a quarter of a second of imports, and the
    # agent-host processes, which import this module, never compute the coupling
    from scipy.spatial import cKDTree

    tree = cKDTree(xy)
    rmax = float(radius.max())
    # rows per block so that a block holds about _PAIRS_PER_BLOCK candidates on average
    candidates = int(tree.count_neighbors(tree, 2 * rmax))
    block = int(min(n, max(1, n * _PAIRS_PER_BLOCK // max(candidates, 1))))
    total = 0.0
    for lo in range(0, n, block):
        hi = min(n, lo + block)
        near = cKDTree(xy[lo:hi]).sparse_distance_matrix(
            tree, max_distance=float(radius[lo:hi].max()) + rmax, output_type="ndarray")
        i = near["i"].astype(np.int64) + lo
        j = near["j"].astype(np.int64)
        d = near["v"]
        keep = (j > i) & (d < radius[i] + radius[j])  # each unordered pair once, overlapping
        i, j, d = i[keep], j[keep], d[keep]
        if not len(i):
            continue
        r1, r2 = radius[i], radius[j]
        inter = circle_intersection_area(d, r1, r2)
        union = math.pi * (r1**2 + r2**2) - inter
        total += float(np.sum(inter / union))
    return total / (n * (n - 1) / 2)


def coupling_strength_dense(xy: NDArray[np.float64], radius: NDArray[np.float64]) -> float:
    """Eq. 26 over every pair at once (n (n - 1) / 2 of them: small n only): what
    :func:`coupling_strength` computes for a small swarm, and the reference its sparse sum
    is tested against."""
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
