"""Ctrl-C and SIGTERM that cannot be lost.

A Python signal handler runs at the next bytecode boundary of the main thread, wherever
that is, and the exception it raises unwinds from there. Most of the time that is what we
want: the run unwinds, its runtime closes, the epochs done are written. But the boundary
can be inside Python code that C code called and whose error it then clears: numpy, when
it compares one of its scalars with an ``IntEnum`` member, looks up ``__array_ufunc__``
and friends on the enum class; Python 3.11's ``EnumType.__getattr__`` runs, the handler
fires in it, and numpy clears the error as if the attribute were missing. The signal is
gone and the run goes on to its end (seen in about one interrupted run in ten).

So the handlers installed here remember the signal as well as raise it, and the loops
that run for long (:func:`swarm.simulation.simulate`, once per epoch) call
:func:`raise_pending`: a swallowed interrupt is raised again there, at most one epoch
late. Only the command line installs these handlers (:func:`installed`); a library user's
own handlers are left alone, and :func:`raise_pending` is then a no-op.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process is, so that it unwinds like Ctrl-C: runtimes close,
    spawned processes are joined, temporary files are removed. A KeyboardInterrupt subclass
    so that asyncio and every ``except Exception`` let it through, as they do Ctrl-C."""


#: the interrupt raised by the last signal while :func:`installed` holds (or None)
_pending: type[KeyboardInterrupt] | None = None
#: an interrupt came to this process (never cleared: the finalizers it leaves behind run
#: as late as the interpreter's exit)
_interrupted = False
_hushed = False


def _remember(kind: type[KeyboardInterrupt]) -> None:
    global _pending
    _pending = kind
    note_interrupt()
    raise kind


def note_interrupt() -> None:
    """Say that an interrupt came to this process (see :func:`hush_finalizers`)."""
    global _interrupted
    _interrupted = True


def hush_finalizers() -> None:
    """From now on in this process, an error in a finalizer (``__del__``, a weakref
    callback) after an interrupt is not printed: Python reports such an error as
    "Exception ignored in ..." with a traceback on stderr, and after an interrupt it is the
    interrupt's doing (the KeyboardInterrupt itself raised in a finalizer, or an object the
    interrupt cut short in its ``__init__``: an asyncio loop without its self-pipe fails in
    its ``__del__`` with ``AttributeError: ... '_ssock'``). The command's one exit line
    says what happened. Before any interrupt, such errors are reported as before.
    Installed once per process (by a command's process and every spawned child, not by
    :func:`installed`, which a library user may call); it stays for the interpreter's
    exit."""
    global _hushed
    if _hushed:
        return
    _hushed = True
    hook = sys.unraisablehook

    def quiet(u: Any) -> None:
        if not _interrupted:
            hook(u)

    sys.unraisablehook = quiet


def on_sigint(_signum: int, _frame: Any) -> None:
    """The SIGINT handler: raise KeyboardInterrupt, and remember it."""
    _remember(KeyboardInterrupt)


def on_sigterm(_signum: int, _frame: Any) -> None:
    """The SIGTERM handler: raise :class:`Terminated`, and remember it."""
    _remember(Terminated)


def interrupt_in(err: BaseException) -> BaseException | None:
    """The interrupt behind ``err``: ``err`` itself if it is a KeyboardInterrupt (a
    :class:`Terminated` included), else the first KeyboardInterrupt or SystemExit it was
    raised from or while handling (its ``__cause__`` and ``__context__``, followed all the
    way). A signal that lands inside an import or a class body is often re-raised as
    another error: ``RuntimeError: Error calling __set_name__ ...`` (its cause the
    KeyboardInterrupt), ``ImportError: initialization failed`` of an extension module; it
    is still the signal. Where the chain shows none but a signal came while
    :func:`installed` holds, it is that signal's interrupt: its exception was swallowed on
    the way and ``err`` is what became of it (pydantic-core, when SIGINT lands while it
    builds a model's schema, a ``class Scenario(...)`` body at its first import, folds the
    KeyboardInterrupt into the text of a ``SchemaError``: ``... literal serializer:
    KeyboardInterrupt:``, with no exception to follow). ``None``: no interrupt (a plain
    ``SystemExit``, such as argparse's, is an exit, not an interrupt)."""
    if isinstance(err, KeyboardInterrupt):
        return err
    seen: set[int] = set()
    todo: list[BaseException | None] = [err.__cause__, err.__context__]
    while todo:
        e = todo.pop(0)
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, KeyboardInterrupt | SystemExit):
            return e
        todo += [e.__cause__, e.__context__]
    return _pending() if _pending is not None else None


def exit_line(interrupt: BaseException, note: str = "") -> tuple[int, str]:
    """The exit code and the one line of a command that ``interrupt`` ended: 143 for
    SIGTERM (a :class:`Terminated`, or a SystemExit raised under another error), 130 for
    Ctrl-C."""
    if isinstance(interrupt, Terminated | SystemExit):
        return 143, f"swarm: terminated (SIGTERM){note}"
    return 130, f"swarm: interrupted (SIGINT){note}"


def pending() -> type[KeyboardInterrupt] | None:
    """The interrupt a signal raised since :func:`installed` began, if any."""
    return _pending


def raise_pending() -> None:
    """Raise again an interrupt whose exception was swallowed (see the module's note); a
    no-op when no signal came. Called between the steps of a long loop, never while an
    exception unwinds."""
    if _pending is not None:
        raise _pending


def forget() -> None:
    """Clear the remembered interrupt (a command that handled it and goes on)."""
    global _pending
    _pending = None


@contextmanager
def installed() -> Iterator[None]:
    """SIGINT and SIGTERM raise (and remember) for the duration of the block; the handlers
    before it come back after it. Outside the main thread (where Python runs no signal
    handler) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    forget()
    old = {signal.SIGINT: signal.signal(signal.SIGINT, on_sigint),
           signal.SIGTERM: signal.signal(signal.SIGTERM, on_sigterm)}
    hook = sys.unraisablehook

    def quiet(u: Any) -> None:
        # an interrupt raised in a finalizer (__del__, a weakref callback) is "ignored" with
        # a traceback on stderr; it is remembered and raised again, so it needs no word
        if not (isinstance(u.exc_value, KeyboardInterrupt) and _pending is not None):
            hook(u)

    sys.unraisablehook = quiet
    try:
        yield
    finally:
        sys.unraisablehook = hook
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        forget()


@contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back while the block runs (writing a run's files), so an
    interrupt never leaves a run folder with some of its files and not the others; a
    signal that came meanwhile is raised again at the end of the block."""
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread runs Python signal handlers
        return
    held: list[int] = []
    sigs = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.signal(s, lambda signum, _frame: held.append(signum)) for s in sigs}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        if held:
            signal.raise_signal(held[0])
