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
measured the same way: 4 % of its CPU in the collector and 3 full collections; a
1,000-epoch run ends 2-3 MB higher in resident memory (cycles wait longer to be freed).
Nothing a run computes depends on when the collector runs: every digest is the same.

:func:`big_import` is for one large import in the middle of work: torch's (with the
compiler packages its deterministic mode imports), which makes hundreds of thousands of
containers. Counting them, the collector ran five full collections during it, each
scanning all of them, and more after it: 0.6 s of a learned row's 2.8 s run here. With the
collector off during the import and what it made frozen at its end, it runs none of
those, and no later collection scans them again.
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


@contextlib.contextmanager
def big_import() -> Iterator[None]:
    """A block that imports a large library (module docstring): the collector off during
    it, then everything alive at its end frozen (``gc.freeze``) and the collector as it
    was. A :func:`few_collections` block around it unfreezes them at its end, as it does
    its own; outside one they stay frozen, as a module's objects live as long as the
    process anyway (the caller's objects of that moment too: cycles among them wait
    for the next ``gc.unfreeze``)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if was:
            gc.enable()
