"""Zenoh's runtimes on one thread in an agent host's process.

Zenoh runs its work on five Tokio runtimes of its own, each with its worker threads:
``app`` (1), ``acc`` (1, accepting links), ``tx`` (1), ``rx`` (2) and ``net`` (1). A
process of a run has one session with a few links and a few hundred small batches a
second; on a 2-core machine a run over four host processes then has about 30 such
threads besides its five Python ones, and each batch wakes several of them on its way
(the sender's ``tx``, the router's ``rx`` and ``tx``, each receiver's ``rx``): the kernel's
context switches were a fifth of such a run's CPU. Zenoh can hand any of its runtimes
over to another (its ``ZENOH_RUNTIME`` variable, read once, when the process first uses
Zenoh); handing ``rx``, ``tx``, ``acc`` and ``net`` over to ``app`` leaves one worker
thread per session.

Only an agent host's process does it (:func:`swarm.runtime.launch.host_process_main`
calls :func:`one_thread_unless_set` before it opens its session): a host has one link,
to its router, and if that link stalls the host is cut off anyway. A router must not:
with one thread, a router one of whose links was cut (its cable pulled, in a network
namespace test) stalled every other link too, and the world declared the healthy host
gone with the cut one. So the world (the router of a ``--processes N`` run), ``swarm
router`` and the viewer keep Zenoh's defaults. Measured on a 2-core machine, the default
run over four host processes, 6 alternating pairs: wall 6.09 -> 5.65 s, CPU 10.2 -> 9.3 s
(user and system), the same schedule digest; in ``bench.runtimes --targets`` three
times 0.87x, 0.87x and 0.93x of the wall. (The world on one thread as well gained about
as much, 6.42 -> 5.81 s in another set of six.) At 1,000 agents over four hosts (250 a
host, far more traffic a thread) it is probably a little slower: the epoch p50 1.06x,
1.13x and 1.17x in the bench's single pairs, 1.01x and 1.15x as medians of 5 and 4
alternating pairs (0.21-0.37 s, under the 0.5 s target either way).

A value someone set is kept (a host started with ``ZENOH_RUNTIME`` in its environment
runs as it says), and checked (:func:`problem`) before a session opens: Zenoh parses it
with an ``unwrap``, so a value it cannot read is a Rust panic and its backtrace. This
module imports nothing of Zenoh.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Mapping, MutableMapping

#: the variable Zenoh reads (in RON) for its runtimes' parameters
VARIABLE = "ZENOH_RUNTIME"

#: every runtime of Zenoh's handed over to ``app``, which has one worker thread
ONE_THREAD = "(rx: (handover: app), acc: (handover: app), tx: (handover: app), " \
             "net: (handover: app))"


def one_thread_unless_set(environ: MutableMapping[str, str] = os.environ) -> None:
    """Zenoh's runtimes on one worker thread for this process (if it has not used Zenoh
    yet), unless ``environ`` already configures them."""
    environ.setdefault(VARIABLE, ONE_THREAD)


#: Zenoh's runtimes and the parameters each takes (zenoh-runtime's ``RuntimeParam``)
RUNTIMES = ("app", "acc", "tx", "rx", "net")
_COUNTS = ("worker_threads", "max_blocking_threads")
#: the most threads a count may ask for (a typo of a few digits is not a thread pool)
MAX_THREADS = 4096
_TOKEN = re.compile(r"\s*(?:([A-Za-z_][A-Za-z0-9_]*)|(\d+)|([():,]))")


def problem(environ: Mapping[str, str] = os.environ) -> str | None:
    """What is wrong with ``ZENOH_RUNTIME`` in ``environ`` (None: unset, or of the form
    ``(rx: (handover: app), app: (worker_threads: 2), ...)``: each of Zenoh's runtimes at
    most once, with ``worker_threads`` and ``max_blocking_threads`` in [1,
    :data:`MAX_THREADS`] and ``handover`` a runtime, no parameter twice; RON's optional
    struct names ``AbstractRuntimeParam`` and ``RuntimeParamHelper`` as Zenoh reads them)."""
    value = environ.get(VARIABLE)
    if value is None:
        return None
    where = f"{VARIABLE}={value[:120]!r}"
    tokens: list[str] = []
    pos = 0
    text = value.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            return f"{where}: unexpected {text[pos:pos + 10].strip()!r}"
        tokens.append(m.group(m.lastindex or 0))
        pos = m.end()

    def take(i: int, want: str) -> int:
        if i >= len(tokens) or tokens[i] != want:
            raise ValueError(f"expected {want!r} at {' '.join(tokens[i:i + 3]) or 'the end'}")
        return i + 1

    def items(i: int, one: Callable[[int], int], name: str) -> int:
        """``[name] '(' [one (',' one)* [',']] ')'`` from token ``i`` on (a RON struct,
        its name optional): the index after it."""
        if i < len(tokens) and tokens[i] == name:
            i += 1
        i = take(i, "(")
        while i < len(tokens) and tokens[i] != ")":
            i = one(i)
            if i < len(tokens) and tokens[i] != ")":
                i = take(i, ",")
        return take(i, ")")

    seen: set[str] = set()

    def runtime(i: int) -> int:
        name = tokens[i] if i < len(tokens) else ""
        if name not in RUNTIMES:
            raise ValueError(f"{name or 'the end'!r} is not one of Zenoh's runtimes "
                             f"({', '.join(RUNTIMES)})")
        if name in seen:
            raise ValueError(f"{name} is given twice")
        seen.add(name)
        given.clear()
        return items(take(i + 1, ":"), param, "RuntimeParamHelper")

    given: set[str] = set()

    def param(i: int) -> int:
        name = tokens[i] if i < len(tokens) else ""
        if name in given:
            raise ValueError(f"{name} is given twice")
        given.add(name)
        i = take(i + 1, ":")
        got = tokens[i] if i < len(tokens) else ""
        if name in _COUNTS:
            if not got.isdigit() or not 1 <= int(got) <= MAX_THREADS:
                raise ValueError(f"{name} is a whole number in [1, {MAX_THREADS}], got "
                                 f"{got[:20] or 'nothing'!r}")
        elif name == "handover":
            if got not in RUNTIMES:
                raise ValueError(f"handover names one of {', '.join(RUNTIMES)}, got "
                                 f"{got or 'nothing'!r}")
        else:
            raise ValueError(f"{name or 'the end'!r} is not a runtime parameter "
                             f"({', '.join((*_COUNTS, 'handover'))})")
        return i + 1

    try:
        end = items(0, runtime, "AbstractRuntimeParam")
    except ValueError as err:
        return f"{where}: {err}"
    if end != len(tokens):
        return f"{where}: unexpected {' '.join(tokens[end:end + 3])!r} after the closing ')'"
    return None
