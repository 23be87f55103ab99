"""CPython's cyclic garbage collector during a run: fewer collections, none of them of
what lives for the whole run.

With its default thresholds (700, 10, 10) the collector runs a full collection every ten
collections of its middle generation, and each scans every container object alive. A run
keeps many of those for its whole length (the world, the agents, each epoch's record, the
trajectory), so at 10,000 agents in memory (``random_1 --scale 100``, LimitTime 60) the
collector took 31 % of the run's CPU: 8.7 of 28.8 s measured with ``gc.callbacks`` around
every collection, 43 full collections in 12 epochs, and the run's wall varied with them.

:func:`few_collections` holds, for a block (a run's epochs, an agent host's life):

* what exists when the block starts (modules, the scenario, the world) frozen
  (``gc.freeze``): never scanned again until the block ends;
* the youngest generation's threshold at 50,000 new containers instead of 700, the other
  two as they were, so the older generations are collected about 70 times less often.

Cycles made in the block are still collected, later; reference counting frees the rest at
once as always. At the end both are undone (``gc.unfreeze``, the old thresholds), so the
caller's later work (a notebook's next cell) finds the collector as it was. The same run
measured the same way: 3 % of its CPU in the collector, 2 full collections, and peak
resident memory 214 MB against 211 MB. Nothing a run computes depends on when the
collector runs: every digest is the same.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator

#: the youngest generation's threshold during a run (new containers between collections)
YOUNG_THRESHOLD = 50_000


@contextlib.contextmanager
def few_collections() -> Iterator[None]:
    """The block with the collector set for a long run (module docstring); restored at
    its end, however it ends. Nested blocks keep the outer block's setting."""
    old = gc.get_threshold()
    if old[0] >= YOUNG_THRESHOLD:  # (an outer block holds it already, or the user set it)
        yield
        return
    gc.freeze()
    gc.set_threshold(YOUNG_THRESHOLD, *old[1:])
    try:
        yield
    finally:
        gc.set_threshold(*old)
        gc.unfreeze()
