"""Starting agent hosts: in spawned processes, or standalone on another machine
(``swarm host --connect``). Each process opens one session of the run's networked
transport (:mod:`transport.networks`) and runs one
:class:`~swarm.runtime.hostnode.HostNode` until the world says stop or goes away.

A spawned host gets the run's :class:`~swarm.runtime.security.Security` (its key) as an
argument of ``spawn``: pickled to the child over a pipe, so the key is never on a command
line, in the environment or in the process list."""

from __future__ import annotations

import asyncio
import logging
import os
from collections.abc import Sequence
from typing import Any

from swarm.infra import errorlog, processes
from swarm.infra.collector import few_collections
from swarm.runtime.hostnode import HostFailed, HostNode
from swarm.runtime.security import Security
from swarm.runtime.spec import HostSpec
from transport import zenoh_threads
from transport.base import TransportError
from transport.networks import Link, open_transport

log = logging.getLogger(__name__)

#: a folder: each host process writes its cProfile statistics there (for profiling runs)
PROFILE_ENV = "SWARM_PROFILE_DIR"


class NotAdmitted(RuntimeError):
    """A standalone host that no world admitted within its join timeout."""


async def _admitted(node: HostNode, timeout_s: float, where: str) -> None:
    """Wait until the world configured ``node`` (it admitted it), at most ``timeout_s``.
    A world token whose MAC does not verify with this host's key is named at once (a
    warning: it may be a stranger's) and in the diagnosis at the end."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    warned = False
    while node.cfg is None and not node.stopped.is_set():
        if node.foreign_worlds and not warned:
            warned = True
            log.warning("host %s: a world token of run %s at %s is not signed with this "
                        "--key-file: a world of another key (is it that run's key?), or "
                        "someone without the key; waiting for one signed with it",
                        node.name, node.run, where)
        if loop.time() >= end:
            raise NotAdmitted(_not_admitted(node, timeout_s, where))
        await asyncio.sleep(0.05)
    if node.cfg is None:  # the world went away without admitting this host
        raise NotAdmitted(f"host {node.name}: the world of run {node.run} at {where} went "
                          f"away before admitting it (its hello was refused: most likely a "
                          f"wrong --key-file, or the run had all its hosts)")


def _not_admitted(node: HostNode, timeout_s: float, where: str) -> str:
    if node.world_seen:
        return (f"host {node.name}: the world of run {node.run} at {where} did not admit it "
                f"within {timeout_s:g} s: its hello was refused, most likely a wrong "
                f"--key-file (not the key of that run)")
    if node.foreign_worlds:
        return (f"host {node.name}: a world runs run id {node.run!r} at {where}, but its "
                f"token is not signed with this --key-file: the key is not that run's (or "
                f"the token is a stranger's); no world of this key was seen within "
                f"{timeout_s:g} s")
    return (f"host {node.name}: no world runs run id {node.run!r} at {where} (none seen "
            f"within {timeout_s:g} s): check --run-id, and that the world was started")


async def _host_main(link: Link, run: str, name: str, sec: Security,
                     join_timeout_s: float | None = None) -> None:
    loop = asyncio.get_running_loop()
    # the session is this host's alone: it hands its own radio batches to itself instead
    # of having Zenoh route them back to it (the same bytes, the same counts)
    t = open_transport(link, loop, echo=False)
    node = HostNode(t, loop, run, name, sec.key, authenticate=sec.authenticate, loopback=True)
    try:
        if join_timeout_s is not None:
            await _admitted(node, join_timeout_s, ", ".join(link.connect))
        await node.stopped.wait()
        if node.failure is not None:  # (told the world, which ended the run)
            raise HostFailed(node.failure)
    finally:
        node.close()
        t.close()


def host_process_main(link: Link, run: str, name: str, sec: Security,
                      log_level: int = logging.WARNING,
                      join_timeout_s: float | None = None) -> None:
    """Entry point of a forked, spawned or standalone agent-host process: it joins its run as
    ``link`` says (a member of the world's meeting point). ``join_timeout_s`` (standalone
    hosts): fail with :class:`NotAdmitted` if no world admits it by then."""
    # before its one session opens: Zenoh's runtimes on one thread (transport.zenoh_threads)
    zenoh_threads.one_thread_unless_set()
    # (force: a forked host drops the handlers it inherited from its world)
    logging.basicConfig(level=log_level, format=f"host {name}: %(levelname)s %(message)s",
                        force=True)
    errorlog.install()  # agents' errors into the run's log file, when it names one
    main = _host_main(link, run, name, sec, join_timeout_s)
    prof_dir = os.environ.get(PROFILE_ENV)
    if not prof_dir:
        with few_collections():  # the host's life is the run's (swarm.infra.collector)
            asyncio.run(main)
        return
    import cProfile

    with cProfile.Profile() as prof, few_collections():
        asyncio.run(main)
    prof.dump_stats(os.path.join(prof_dir, f"host-{run}-{name}.prof"))


def _spawned_host_main(link: Link, run: str, name: str, sec: Security,
                       log_level: int = logging.WARNING) -> None:
    """A host the world started: :func:`host_process_main`, and a transport that cannot
    open is one line (``host NAME: ERROR ...``) and exit code 2, never multiprocessing's
    traceback (which the world's SIGTERM, after its own error, could also cut short)."""
    try:
        host_process_main(link, run, name, sec, log_level)
    except TransportError as err:
        log.error("%s", err)
        raise SystemExit(2) from None
    except HostFailed:  # the world reports it, as the run's one error line
        raise SystemExit(2) from None


def preload(spec: HostSpec) -> None:
    """The algorithm's :meth:`~swarm.agent.algorithm.Algorithm.preload`, where the hosts
    about to start will be forked from this process (spawned ones would load it again):
    loaded once here, each host inherits it. A failure is left to the hosts, which meet it
    making their agents and say so as they always do."""
    if not processes.can_fork():
        return
    try:
        spec.algorithm.preload(spec.params)
    except Exception as err:  # (an optimisation only: the hosts report the real error)
        log.debug("preloading %s failed: %s", spec.algorithm.name, err)


def spawn_hosts(names: Sequence[str], link: Link, run: str, sec: Security,
                procs: list[Any]) -> None:
    """Start one agent-host process per name, each joining as ``link`` says
    (:func:`swarm.infra.processes.start`: forked while the world still runs one thread,
    before it opens its session, so a host starts with the world's imports; spawned
    otherwise), into the caller's ``procs``: an interrupt that
    comes while they start is raised with every host started so far already there, for
    the caller's cleanup to stop and reap. Ctrl-C (SIGINT to the whole process group) is
    the world's to handle: it stops its hosts over the backplane and joins them, so a host
    prints nothing and leaves when told (or when the world's token goes away)."""
    for name in names:
        processes.start(_spawned_host_main, (link, run, name, sec, logging.getLogger().level),
                        name=f"swarm-host-{name}", into=procs, fork=True)


def stop_hosts(procs: Sequence[Any], grace_s: float = 5.0) -> None:
    """Wait for spawned hosts to leave (they were told to stop), ``grace_s`` in all (not
    per host), then end the rest."""
    processes.stop(procs, grace_s=grace_s)
