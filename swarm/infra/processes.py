"""Child processes end with the run that started them.

Every child a run starts (agent hosts, grid workers) arms :func:`die_with_parent` first:
the kernel kills it when its parent dies, even by SIGKILL, which no handler sees.

Starting a process with multiprocessing's ``spawn`` method also starts its resource
tracker, a helper process that ignores SIGINT and SIGTERM and lives until its parent
exits. Nobody waits for it, so it outlives the main process for a moment (a timer of the
whole process group still sees it) and is left a ``<defunct>`` zombie. Stopping it when
the process exits, once everything else multiprocessing cleans up is done, leaves nothing
behind.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import signal
import sys
from collections.abc import Iterator
from multiprocessing import resource_tracker, util

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent_pid: int | None = None) -> bool:
    """Have the kernel kill this process (SIGKILL) when the process that started it dies,
    however it dies (kill -9 included), so no worker is left running under init. Linux
    only (``prctl(PR_SET_PDEATHSIG)``); False where it is not available. ``parent_pid``:
    the parent to expect; if it is already gone (it died before this call), exit now."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)  # the parent died before the death signal was armed
    return True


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


@contextlib.contextmanager
def main_hidden() -> Iterator[None]:
    """Start ``spawn`` children inside this block: they do not import the caller's main
    script. A spawned child normally runs the parent's ``__main__`` file again (as
    ``__mp_main__``) before its target, which in a plain script without an
    ``if __name__ == "__main__":`` guard starts the whole script again in every child.
    The children here run functions of installed modules only, so the main module's file
    and spec are hidden from multiprocessing while they start (and restored after)."""
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    saved: dict[str, object] = {k: main.__dict__[k] for k in ("__file__", "__spec__")
                                if k in main.__dict__}
    main.__dict__.pop("__file__", None)
    main.__dict__["__spec__"] = None
    try:
        yield
    finally:
        main.__dict__.pop("__spec__", None)
        main.__dict__.update(saved)
