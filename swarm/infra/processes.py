"""Child processes, started and ended one way: agent hosts, grid workers, bound solvers.

Every child a run starts goes through :func:`start` and ends through :func:`stop` (or
lives in a :class:`Workers` pool, which uses both). That one way holds these promises:

* **It dies with its parent, however the parent dies.** The child arms
  :func:`die_with_parent` before it runs anything of its own: the kernel kills it when
  its parent dies, even by SIGKILL, which no handler sees.
* **Ctrl-C is the parent's.** A terminal's Ctrl-C goes to the whole process group; the
  parent decides what happens to its children (the world stops its hosts over the
  backplane, a grid stops its runs). A child ignores SIGINT from its first step, and is
  born with it blocked (a process inherits the signal mask of the thread that started
  it), so one that lands while its interpreter starts up cannot print a traceback. In
  the parent, an interrupt that comes while a child starts is held, not lost, and raised
  once the caller knows the child (and will reap it).
* **SIGTERM is the child's to act on** as its caller says (``on_sigterm``): ``"exit"``
  (the default action: it ends at once; a host, a solver sitting in C code) or
  ``"raise"`` (:class:`~swarm.infra.interrupts.Terminated` is raised where it is: a run
  in progress unwinds, its runtime closes, it writes nothing half; once the child's work
  has ended, a later SIGTERM ends it at once, wherever it lands).
* **Nothing is left behind.** :func:`stop` joins every child it ends, so none is left a
  zombie. Starting a process with multiprocessing's ``spawn`` method also starts its
  resource tracker, a helper process that ignores SIGINT and SIGTERM and lives until its
  parent exits. Nobody waits for it, so it outlives the main process for a moment (a
  timer of the whole process group still sees it) and is left a ``<defunct>`` zombie;
  :func:`stop_resource_tracker` has it stopped when the process exits, once everything
  else multiprocessing cleans up is done.
* **A plain script is not run again.** A spawned child normally runs its parent's
  ``__main__`` file again before its target (:func:`main_hidden`).

Children are started with ``spawn``, or forked where the caller asks for it
(``fork=True``) and this process runs one thread only: a forked child of a process that
has a Zenoh session (or any other thread) open can hang in its first lock, but one of a
single-threaded process starts in milliseconds with everything its parent imported
(an agent host of ``swarm run --processes N`` skipped about 0.45 s of CPU of imports).
A forked child drops what it inherited that is its parent's to act on: the parent's
signal handlers (SIGTERM is the default again, or the child's own) and its event loop's
wake-up descriptor.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import signal
import sys
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing import connection, get_context, resource_tracker, util
from multiprocessing.process import BaseProcess
from typing import Any, Literal

from swarm.infra import interrupts

_PR_SET_PDEATHSIG = 1  # linux/prctl.h

#: what a child does on SIGTERM (see the module's docstring)
OnSigterm = Literal["exit", "raise"]
#: how a pool's workers are ended when its caller is interrupted: ``"terminate"`` (SIGTERM,
#: a grace to unwind, then SIGKILL) or ``"kill"`` (SIGKILL at once: work that cannot be
#: interrupted from inside and writes nothing)
OnInterrupt = Literal["terminate", "kill"]

#: the exit code of a child that an interrupt ended (SIGTERM's, as a shell shows it)
EXIT_INTERRUPTED = 128 + int(signal.SIGTERM)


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


#: in a child whose caller asked for ``on_sigterm="raise"``: a SIGTERM now raises
#: :class:`~swarm.infra.interrupts.Terminated` (True while its target runs)
_sigterm_raises = False


def _child_sigterm(signum: int, frame: Any) -> None:
    """The SIGTERM handler of an ``on_sigterm="raise"`` child. While the target runs, a
    SIGTERM raises :class:`~swarm.infra.interrupts.Terminated` where the child is, so its
    work unwinds (and a later one raises it again, should the first have been swallowed).
    Once the target has ended, by an interrupt or not, a SIGTERM ends the process at once
    with :data:`EXIT_INTERRUPTED`, wherever it lands: an interrupted pool's worker gets
    two or three SIGTERMs close together (the process group's, then the pool's own), and a
    Terminated raised into the handling of the first one (it landed inside the very call
    that restored the default handler) escaped as multiprocessing's traceback (seen in
    CI). The switch is a flag set by plain assignments, which no signal handler can
    interrupt halfway, not a handler changed by a call."""
    if _sigterm_raises:
        interrupts.on_sigterm(signum, frame)  # (raises)
    os._exit(EXIT_INTERRUPTED)


def _child_main(parent_pid: int, on_sigterm: OnSigterm, target: Callable[..., object],
                args: tuple[Any, ...]) -> None:
    """What every child runs first (in the child): the promises of the module, then
    ``target(*args)``. An interrupt ends it quietly with :data:`EXIT_INTERRUPTED`."""
    global _sigterm_raises
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # (one that came since birth was blocked:
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # now it is discarded)
    # (a forked child's inheritance, no-ops for a spawned one: the parent's SIGTERM handler,
    # and its event loop's wake-up descriptor, which would wake the parent's loop)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.set_wakeup_fd(-1)
    die_with_parent(parent_pid)  # even a kill -9 of the parent
    interrupts.hush_finalizers()
    try:
        try:
            if on_sigterm == "raise":  # (inside the try: a Terminated from here is caught below)
                _sigterm_raises = True
                signal.signal(signal.SIGTERM, _child_sigterm)
            # a forked child is born with SIGTERM blocked too (it had its parent's handler
            # until the lines above): one that came meanwhile lands now, as its caller asked
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
            target(*args)
        finally:
            # (first, before any call: from here a SIGTERM ends the process at once, not
            # as a Terminated raised into this handling or multiprocessing's clean-up)
            _sigterm_raises = False
    except BaseException as err:
        _sigterm_raises = False  # (already so; said again before the first call)
        # a Terminated (its caller asked for it), or another error it became: one that
        # lands inside an import or a class body (a spawned worker unpickling its first
        # call imports the call's module) can come out as an ImportError or RuntimeError
        # raised from it (:func:`~swarm.infra.interrupts.interrupt_in`)
        if interrupts.interrupt_in(err) is None:
            raise
        interrupts.note_interrupt()
        raise SystemExit(EXIT_INTERRUPTED) from None


@contextlib.contextmanager
def _signals_held(fork: bool = False) -> Iterator[None]:
    """While a child starts: SIGINT blocked in this thread, so that the child is born with
    it blocked (a process inherits the mask of the thread that started it) and its own
    first step ignores it before it can be delivered there; SIGINT and SIGTERM that reach
    this process meanwhile are remembered, not raised inside the start, and raised after
    the block, once the caller knows the child. (Outside the main thread, which runs no
    Python signal handler and may not set one, only the mask.) ``fork``: the child is
    forked, so it is born with SIGTERM blocked as well (it inherits this process's handlers
    until its first steps set its own), and it needs no resource tracker."""
    blocked = {signal.SIGINT, signal.SIGTERM} if fork else {signal.SIGINT}
    if threading.current_thread() is not threading.main_thread():
        if not fork:
            _tracker_running()
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        return
    held: list[int] = []
    sigs = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.signal(s, lambda signum, _frame: held.append(signum)) for s in sigs}
    try:
        if not fork:
            _tracker_running()  # (held from here: an interrupt cannot orphan a new tracker)
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # (a blocked one lands: held)
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        if held:
            signal.raise_signal(held[0])


def _tracker_running() -> None:
    """Multiprocessing's resource tracker started, before the mask is set (starting it
    unblocks SIGINT), and stopped when this process exits: from its start, not from the
    first :func:`stop`, so that an interrupt before any child is known (none to stop)
    does not leave the tracker outliving this process."""
    global _stop_at_exit
    resource_tracker.ensure_running()
    if _stop_at_exit is None:
        _stop_at_exit = util.Finalize(None, _stop_now, exitpriority=-100)


def start(target: Callable[..., object], args: Sequence[Any] = (), *, name: str,
          on_sigterm: OnSigterm = "exit", into: list[BaseProcess] | None = None,
          fork: bool = False) -> BaseProcess:
    """Start ``target(*args)`` in a child process named ``name`` and return it (spawned:
    ``target`` and ``args`` are pickled, a module-level function and plain values). The
    child keeps the module's promises; ``on_sigterm`` says what it does on SIGTERM.
    ``into``: the caller's list of its children, which gets the child before an interrupt
    that came while it started is raised (so the caller's cleanup reaps it). ``fork``:
    fork it instead where that is safe (:func:`can_fork`). A daemon: if nobody stops it,
    multiprocessing ends it when this process exits."""
    forked = fork and can_fork()
    ctx = get_context("fork") if forked else get_context("spawn")
    proc = ctx.Process(target=_child_main, args=(os.getpid(), on_sigterm, target, tuple(args)),
                       name=name, daemon=True)
    with _signals_held(fork=forked):
        with main_hidden():
            proc.start()
        if into is not None:
            into.append(proc)
    return proc


def can_fork() -> bool:
    """Whether a child may be forked from this process: Linux, and this process runs one
    thread, counted by the kernel (a Zenoh session's threads, BLAS pools and Python
    threads alike), so no lock can be held by a thread the child would not have."""
    try:
        return sys.platform.startswith("linux") and len(os.listdir("/proc/self/task")) == 1
    except OSError:
        return False


def stop(children: Iterable[BaseProcess], *, grace_s: float = 5.0, kill: bool = False) -> None:
    """End ``children`` and reap every one. Those told to leave (or leaving) get
    ``grace_s`` in all (not each) to do it; the rest get SIGTERM, then SIGKILL two seconds
    later. ``kill``: SIGKILL at once (work that cannot be interrupted from inside and
    writes nothing). The resource tracker is stopped when this process exits."""
    procs = [p for p in children if p.pid is not None]
    if kill:
        for p in procs:
            with contextlib.suppress(OSError, ValueError):
                p.kill()
    deadline = time.monotonic() + grace_s
    for p in procs:
        p.join(timeout=max(0.0, deadline - time.monotonic()))
    alive = [p for p in procs if p.is_alive()]
    for p in alive:
        with contextlib.suppress(OSError, ValueError):
            p.terminate()
    deadline = time.monotonic() + 2.0
    for p in alive:
        p.join(timeout=max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            with contextlib.suppress(OSError, ValueError):
                p.kill()
            p.join()
    if procs:
        stop_resource_tracker()  # else it outlives this process as a zombie


@dataclass
class _Worker:
    proc: BaseProcess
    conn: connection.Connection


def _serve(conn: connection.Connection) -> None:
    """A worker's loop (in the child): calls in, one at a time, answers out. An answer is
    ``(True, value)`` or ``(False, "Kind: message")``; an error does not end the worker."""
    while True:
        try:
            call = conn.recv()
        except EOFError:  # the pool went away
            return
        if call is None:
            return
        fn, args = call
        try:
            answer: tuple[bool, Any] = (True, fn(*args))
        except Exception as err:  # the call's failure is its caller's to report
            if interrupts.interrupt_in(err) is not None:
                raise  # (an interrupt that came out as another error: not the call's)
            answer = (False, describe(err))
        with interrupts.signals_deferred():  # an answer goes whole or not at all
            try:
                conn.send(answer)
            except OSError:  # the pool went away (it stopped listening): nobody to tell
                return
            except Exception as err:  # a value that does not pickle
                conn.send((False, describe(err)))


def describe(err: BaseException) -> str:
    """One line for a failed call, as a pool reports it: ``"Kind: message"``."""
    return f"{type(err).__name__}: {err}"


class Workers:
    """Up to ``jobs`` worker processes that run calls one after the other, answers as they
    come (:meth:`map`). Used as a context manager: leaving it ends the workers, at once
    when an exception (an interrupt) leaves it, as ``on_interrupt`` says.

    With ``jobs`` 1 the calls run in this process, one after the other: the same answers,
    no process to start. A worker that dies in a call (a crash, a kill) fails that call
    only; a new worker takes the next one. ``on_sigterm`` is the workers' (:func:`start`).
    The workers outlive a map: the next map's calls go to them, started once.
    """

    def __init__(self, jobs: int, *, name: str = "swarm-worker",
                 on_sigterm: OnSigterm = "raise",
                 on_interrupt: OnInterrupt = "terminate") -> None:
        if jobs < 1:
            raise ValueError(f"a pool needs at least one worker, got {jobs}")
        self.jobs, self.name = jobs, name
        self._on_sigterm, self._on_interrupt = on_sigterm, on_interrupt
        self._workers: list[_Worker] = []
        self._stale: list[_Worker] = []  # left in a call by a map that was not read out
        self._started = 0

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_exc: object) -> None:
        self.close(interrupted=kind is not None)

    def map(self, fn: Callable[..., Any], calls: Iterable[tuple[Any, Sequence[Any]]]
            ) -> Iterator[tuple[Any, Any, str | None]]:
        """Run ``fn(*args)`` for every ``(key, args)`` of ``calls``; yield ``(key, value,
        None)`` for each call that returned and ``(key, None, "Kind: message")`` for each
        that raised (or whose worker died), in the order they finish. ``fn`` and ``args``
        are pickled: a module-level function and plain values."""
        if self.jobs == 1:
            for key, args in calls:
                try:
                    value = fn(*args)
                except Exception as err:  # one bad call must not lose the others
                    yield key, None, describe(err)
                else:
                    yield key, value, None
            return
        todo = deque(calls)
        busy: dict[int, tuple[_Worker, Any]] = {}  # by worker pid
        # the workers an earlier map left (a pool lives across maps: every group of
        # ``swarm experiment all`` in the same workers)
        idle: list[_Worker] = [w for w in self._workers if w not in self._stale]
        try:
            yield from self._map(fn, todo, busy, idle)
        finally:
            # a map left before its calls came back (the caller stopped reading, or an
            # interrupt): a worker still in a call would answer a later map's call with
            # this one's answer, so no later map uses it (it is ended with the pool)
            self._stale.extend(w for w, _key in busy.values())

    def _map(self, fn: Callable[..., Any], todo: deque[tuple[Any, Sequence[Any]]],
             busy: dict[int, tuple[_Worker, Any]], idle: list[_Worker]
             ) -> Iterator[tuple[Any, Any, str | None]]:
        while todo or busy:
            while todo and len(busy) < self.jobs:
                w = idle.pop() if idle else self._start()
                key, args = todo.popleft()
                try:
                    w.conn.send((fn, tuple(args)))
                except (OSError, EOFError):  # it died while idle: the call goes to another
                    self._retire(w)
                    todo.appendleft((key, args))
                    continue
                busy[_pid(w)] = (w, key)
            ready = set(connection.wait([o for w, _ in busy.values()
                                         for o in (w.conn, w.proc.sentinel)]))
            for pid, (w, key) in list(busy.items()):
                if w.conn not in ready and w.proc.sentinel not in ready:
                    continue
                del busy[pid]
                try:
                    ok, value = w.conn.recv()
                except (EOFError, OSError):  # no answer, or a cut one: it died in the call
                    why = self._retire(w)
                    yield key, None, f"WorkerDied: the worker process {why}"
                    continue
                except Exception as err:  # an answer this process cannot read
                    ok, value = False, describe(err)
                idle.append(w)
                yield (key, value, None) if ok else (key, None, value)

    def _start(self) -> _Worker:
        mine, theirs = get_context("spawn").Pipe(duplex=True)
        self._started += 1
        procs: list[BaseProcess] = []
        try:
            start(_serve, (theirs,), name=f"{self.name}-{self._started}",
                  on_sigterm=self._on_sigterm, into=procs)
        finally:  # (an interrupt that came while it started: the pool knows it, and ends it)
            theirs.close()
            if procs:
                self._workers.append(_Worker(procs[0], mine))
            else:
                mine.close()
        return self._workers[-1]

    def _retire(self, w: _Worker) -> str:
        """A worker that died (or is dying): reaped now; how it ended."""
        with contextlib.suppress(OSError):
            w.conn.close()
        self._workers.remove(w)
        w.proc.join(timeout=2.0)
        why = _ended(w.proc)
        stop([w.proc], grace_s=0.0)
        return why

    def close(self, *, interrupted: bool = False) -> None:
        """End every worker: told to leave and given a grace, or, ``interrupted``, stopped
        as ``on_interrupt`` says. Every one is reaped."""
        workers, self._workers, self._stale = self._workers, [], []
        if not workers:
            return
        if interrupted and self._on_interrupt == "terminate":
            for w in workers:  # a call in progress unwinds (on_sigterm "raise")
                with contextlib.suppress(OSError, ValueError):
                    w.proc.terminate()
        elif not interrupted:
            for w in workers:
                with contextlib.suppress(OSError, ValueError):
                    w.conn.send(None)
        for w in workers:
            with contextlib.suppress(OSError):
                w.conn.close()
        stop([w.proc for w in workers], grace_s=10.0 if interrupted else 5.0,
             kill=interrupted and self._on_interrupt == "kill")


def _pid(w: _Worker) -> int:
    assert w.proc.pid is not None  # (started)
    return w.proc.pid


def _ended(proc: BaseProcess) -> str:
    code = proc.exitcode
    if code is None:
        return "stopped answering"
    if code is not None and code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"ended with exit code {code}"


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
    _collect_quietly()
    if _stop_at_exit is None:
        _stop_at_exit = util.Finalize(None, _stop_now, exitpriority=-100)


def _stop_now() -> None:
    # the interpreter is exiting (this runs last among its exit callbacks): a Ctrl-C or
    # SIGTERM now has nothing left to stop but this stop, so it is ignored, and the tracker
    # is stopped all the same (one that landed in the collection below, as a fast run
    # ended, came out as a KeyboardInterrupt traceback from this callback)
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    _collect_quietly()
    tracker = getattr(resource_tracker, "_resource_tracker", None)
    stop_tracker = getattr(tracker, "_stop", None)  # CPython >= 3.11.? has it; else nothing to do
    if stop_tracker is not None:
        with contextlib.suppress(Exception):  # already gone or reaped elsewhere
            stop_tracker()


_stop_at_exit: util.Finalize | None = None


def _collect_quietly() -> None:
    """A full collection, without the RuntimeWarning of a coroutine that was made but
    never awaited: what an interrupt leaves behind when it cancels a task between making
    a coroutine and awaiting it (``wait_for(event.wait(), ...)``). Collected here, at
    exit, it printed two lines after the interrupt's one (seen once in CI, SIGTERM to a
    run over two host processes)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"coroutine .* was never awaited",
                                category=RuntimeWarning)
        gc.collect()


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
