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
(user and system), the same schedule digest. (The world on one thread as well gained
about as much, 6.42 -> 5.81 s in another set of six, and 1,000 agents over four hosts
kept their epoch time, 0.22-0.23 s: the router's threads are not what costs.)

A value someone set is kept (a host started with ``ZENOH_RUNTIME`` in its environment
runs as it says). This module imports nothing of Zenoh.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

#: the variable Zenoh reads (in RON) for its runtimes' parameters
VARIABLE = "ZENOH_RUNTIME"

#: every runtime of Zenoh's handed over to ``app``, which has one worker thread
ONE_THREAD = "(rx: (handover: app), acc: (handover: app), tx: (handover: app), " \
             "net: (handover: app))"


def one_thread_unless_set(environ: MutableMapping[str, str] = os.environ) -> None:
    """Zenoh's runtimes on one worker thread for this process (if it has not used Zenoh
    yet), unless ``environ`` already configures them."""
    environ.setdefault(VARIABLE, ONE_THREAD)
