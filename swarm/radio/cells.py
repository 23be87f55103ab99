"""Geographic cells and the radio key space: a frame goes out on its sender's cell key,
and a host listens to the cells its agents can hear."""

from __future__ import annotations

from math import floor

import numpy as np
from numpy.typing import NDArray

from transport.base import FrameHandler, Subscription, Transport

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


class CellListener:
    """Keeps a host subscribed to the radio cells its agents can hear, and moves the
    subscriptions at every epoch start (``everything``: one wildcard subscription, for
    methods whose agents hear every frame)."""

    def __init__(self, transport: Transport, run: str, cell_km: float, handler: FrameHandler,
                 *, everything: bool = False) -> None:
        self.t, self.run, self.cell_km, self.handler = transport, run, cell_km, handler
        self.everything = everything
        self._subs: dict[Cell, Subscription] = {}
        self._every: Subscription | None = None  # the wildcard subscription, if it is on

    @property
    def cells(self) -> frozenset[Cell]:
        """The cells listened to one by one (the wildcard subscription is not a cell)."""
        return frozenset(self._subs)

    def move(self, xy: NDArray[np.float64], reach: float) -> None:
        """Listen to the cells within ``reach`` km of the positions ``xy``."""
        if self.everything:
            self.listen(None if len(xy) else set())
        else:
            self.listen(cells_around(np.asarray(xy, dtype=np.float64).reshape(-1, 2),
                                     max(reach, self.cell_km), self.cell_km))

    def listen(self, cells: set[Cell] | None) -> None:
        """Listen to exactly these cells (``None``: every cell of the run, with one
        wildcard subscription)."""
        every = cells is None or (self.everything and bool(cells))
        want: set[Cell] = set() if every or cells is None else set(cells)
        if every and self._every is None:
            self._every = self.t.subscribe(radio_prefix(self.run), self.handler)
        elif not every and self._every is not None:
            self._every.close()
            self._every = None
        for c in [c for c in self._subs if c not in want]:
            self._subs.pop(c).close()
        for c in sorted(want - set(self._subs)):
            self._subs[c] = self.t.subscribe(radio_key(self.run, c), self.handler)

    def close(self) -> None:
        for s in self._subs.values():
            s.close()
        self._subs.clear()
        if self._every is not None:
            self._every.close()
            self._every = None
