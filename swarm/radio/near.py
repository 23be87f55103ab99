"""Which points lie near which centres: the candidate pairs of a range query, with numpy
only (an agent host needs nothing heavier to find whom its agents hear).

The points are hashed into square cells as wide as the reach; every point within the
reach of a centre lies in the 3 x 3 cells around the centre's cell, so those cells'
points are the candidates. The caller applies its exact rule (``hypot(dx, dy) <= r``)
to them, so the answer does not depend on the cells.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

_MAX_CELLS = 4096
_OFFSETS = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)


def candidates(points: NDArray[np.float64], centres: NDArray[np.float64],
               reach: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(point index, centre index)`` of every point in the 3 x 3 cells of width ``reach``
    around each centre: a superset of the pairs within ``reach`` of each other (grouped
    by centre, in centre order). ``reach`` must be positive and finite."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    ctr = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    empty = np.zeros(0, dtype=np.int64)
    if not len(pts) or not len(ctr):
        return empty, empty
    if not (reach > 0 and np.isfinite(reach)):
        raise ValueError(f"reach must be a positive number of km, got {reach}")
    lo = np.minimum(pts.min(axis=0), ctr.min(axis=0))
    span = float((np.maximum(pts.max(axis=0), ctr.max(axis=0)) - lo).max())
    # cells at least as wide as the reach (wider still keeps a superset: at most
    # _MAX_CELLS a side, so the keys stay small), from a common origin
    cell = max(reach, span / _MAX_CELLS)
    pc = np.floor((pts - lo) / cell).astype(np.int64)
    cc = np.floor((ctr - lo) / cell).astype(np.int64)
    height = int(max(pc[:, 1].max(), cc[:, 1].max())) + 3  # room for the offsets
    pkey = (pc[:, 0] + 1) * height + (pc[:, 1] + 1)
    order = np.argsort(pkey, kind="stable")
    skey = pkey[order]
    # one int64 key per cell; the 9 neighbouring cells of every centre, and the run of points in each
    nkey = ((cc[:, None, 0] + 1 + _OFFSETS[None, :, 0]) * height
            + (cc[:, None, 1] + 1 + _OFFSETS[None, :, 1])).ravel()
    start = np.searchsorted(skey, nkey, side="left")
    count = np.searchsorted(skey, nkey, side="right") - start
    total = int(count.sum())
    if not total:
        return empty, empty
    # expand the runs: for run k, positions start[k] .. start[k] + count[k] - 1
    run = np.repeat(np.arange(len(nkey), dtype=np.int64), count)
    first = np.cumsum(count) - count
    pos = start[run] + (np.arange(total, dtype=np.int64) - first[run])
    return order[pos].astype(np.int64), run // len(_OFFSETS)
