"""Child processes end with the run that started them.

Starting a process with multiprocessing's ``spawn`` method also starts its resource
tracker, a helper process that ignores SIGINT and SIGTERM and lives until its parent
exits. Nobody waits for it, so it outlives the main process for a moment (a timer of the
whole process group still sees it) and is left a ``<defunct>`` zombie. Stopping it once
the run's processes are joined leaves nothing behind; a later spawn starts a new one.
"""

from __future__ import annotations

import contextlib
import gc
from multiprocessing import resource_tracker


def stop_resource_tracker() -> None:
    """Stop and reap multiprocessing's resource tracker, if this process started one.

    Pools that were shut down can still hold their queues' semaphores in reference
    cycles; those are collected first, so the tracker does not unlink them as leaked
    (with a warning) and their own finalizers later fail on the missing names."""
    gc.collect()
    tracker = getattr(resource_tracker, "_resource_tracker", None)
    stop = getattr(tracker, "_stop", None)  # CPython >= 3.11.? has it; else nothing to do
    if stop is not None:
        with contextlib.suppress(Exception):  # already gone or reaped elsewhere
            stop()
