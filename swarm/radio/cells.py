"""Geographic cells and the radio key space: a frame goes out on its sender's cell key,
and a host listens to the cells its agents can hear."""

from __future__ import annotations

from math import floor

import numpy as np
from numpy.typing import NDArray

Cell = tuple[int, int]


def cell_of(x: float, y: float, cell_km: float) -> Cell:
    return floor(x / cell_km), floor(y / cell_km)


def cells_around(xy: NDArray[np.float64], reach: float, cell_km: float) -> set[Cell]:
    """Cells overlapped by the bounding squares of disks of radius ``reach`` around ``xy``."""
    out: set[Cell] = set()
    if len(xy) == 0:
        return out
    lo = np.floor((xy - reach) / cell_km).astype(np.int64)
    hi = np.floor((xy + reach) / cell_km).astype(np.int64)
    for (x0, y0), (x1, y1) in zip(lo.tolist(), hi.tolist(), strict=True):
        for cx in range(x0, x1 + 1):
            for cy in range(y0, y1 + 1):
                out.add((cx, cy))
    return out


def radio_key(run: str, cell: tuple[int, int]) -> str:
    return f"swarm/{run}/radio/{cell[0]}/{cell[1]}"


def radio_prefix(run: str) -> str:
    """Every radio key of a run (a wildcard expression)."""
    return f"swarm/{run}/radio/**"
