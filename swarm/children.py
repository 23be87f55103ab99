"""Child processes end with the run that started them.

Starting a process with multiprocessing's ``spawn`` method also starts its resource
tracker, a helper process that ignores SIGINT and SIGTERM and lives until its parent
exits. Nobody waits for it, so it outlives the main process for a moment (a timer of the
whole process group still sees it) and is left a ``<defunct>`` zombie. Stopping it when
the process exits, once everything else multiprocessing cleans up is done, leaves nothing
behind.
"""

from __future__ import annotations

import contextlib
import gc
from multiprocessing import resource_tracker, util


def stop_resource_tracker() -> None:
    """Have multiprocessing's resource tracker, if this process started one, stopped and
    reaped when this process exits.

    Not at once: the tracker unlinks every named semaphore still registered when it
    stops, and semaphores may well be alive (a progress bar's lock is one wherever
    ``spawn`` is the default start method, as importing torchrl makes it), whose own
    finalizers then fail at exit on the missing names, with a traceback. So the stop is
    itself a multiprocessing finalizer, of the lowest priority: it runs after theirs.
    Pools that were shut down can still hold their queues' semaphores in reference
    cycles; those are collected now."""
    global _stop_at_exit
    gc.collect()
    if _stop_at_exit is None:
        _stop_at_exit = util.Finalize(None, _stop_now, exitpriority=-100)


def _stop_now() -> None:
    gc.collect()
    tracker = getattr(resource_tracker, "_resource_tracker", None)
    stop = getattr(tracker, "_stop", None)  # CPython >= 3.11.? has it; else nothing to do
    if stop is not None:
        with contextlib.suppress(Exception):  # already gone or reaped elsewhere
            stop()


_stop_at_exit: util.Finalize | None = None
