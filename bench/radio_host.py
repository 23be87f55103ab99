"""An agent host whose every radio frame goes through the router, even to its own agents.

    python -m bench.radio_host --connect tcp/IP:PORT --run-id RUN --key-file K --name NAME

``swarm host`` runs one Zenoh session that does not echo its own publications: it hands a
batch of its own agents' frames to itself as it publishes it (``HostNode(...,
loopback=True)``), so a frame between two of its agents never touches the network, while
a frame to another host goes through the router. Over a delaying network that makes two
kinds of radio link (no delay inside a host, two crossings between hosts), which the
emulator's radio model (one delay for every link) does not have. This host is ``swarm
host`` with one difference: it publishes its radio frames on a second session that
subscribes to nothing, and its first session, which subscribes to the radio cells,
takes every frame the router delivers (``echo=True``, ``loopback=False``). So every radio
frame, to whichever agent, goes out to the router and comes back: two crossings of the
line, like a frame between hosts. Control messages, subscriptions and liveliness stay on
the first session. The host loop, the signing and the protocol are the package's own
(:class:`swarm.runtime.hostnode.HostNode` over the run's networked transport,
:func:`transport.networks.open_transport`); only the transport is composed here.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from collections.abc import Callable
from pathlib import Path

from swarm import limits
from swarm.radio.cells import radio_prefix
from swarm.runtime.backplane import check_name
from swarm.runtime.hostnode import HostNode
from swarm.runtime.security import read_key_file
from transport.base import (
    FrameHandler,
    LivelinessHandler,
    Subscription,
    Transport,
    TransportCounters,
)
from transport.networks import Link, open_transport


class RadioThroughRouter(Transport):
    """``main`` for everything but the publishing of radio keys, which goes to ``out`` (a
    session with no subscribers: the router hands the frame back to ``main``)."""

    def __init__(self, main: Transport, out: Transport, run: str) -> None:
        self.main, self.out = main, out
        self.prefix = radio_prefix(run).removesuffix("**")
        out.counters = main.counters  # one count for the host, whichever session put it
        self.counters: TransportCounters = main.counters

    def publish(self, key: str, data: bytes) -> None:
        (self.out if key.startswith(self.prefix) else self.main).publish(key, data)

    def forget_publisher(self, key: str) -> None:
        (self.out if key.startswith(self.prefix) else self.main).forget_publisher(key)

    def subscribe(self, key_expr: str, handler: FrameHandler) -> Subscription:
        return self.main.subscribe(key_expr, handler)

    def declare_token(self, key: str) -> Subscription:
        return self.main.declare_token(key)

    def subscribe_liveliness(self, key_expr: str, handler: LivelinessHandler) -> Subscription:
        return self.main.subscribe_liveliness(key_expr, handler)

    def alive_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        return self.main.alive_tokens(key_expr, timeout_s)

    def close(self) -> None:
        self.out.close()
        self.main.close()


async def run_host(endpoint: str, run: str, name: str, key: bytes,
                   join_timeout_s: float = limits.DEFAULT_JOIN_TIMEOUT_S,
                   on_join: Callable[[], None] | None = None) -> None:
    """Join the run at ``endpoint`` and serve it until the world says stop or leaves."""
    loop = asyncio.get_running_loop()
    link = Link("zenoh", "member", connect=(endpoint,))
    # the first session hears what the router brings, its own second session's frames too
    main = open_transport(link, loop, echo=True)
    try:
        out = open_transport(link, loop)  # (it subscribes to nothing: echo changes nothing)
    except BaseException:
        main.close()
        raise
    t = RadioThroughRouter(main, out, run)
    # not loopback: its own frames come back through the router, not from the host itself
    node = HostNode(t, loop, run, name, key, loopback=False)
    try:
        end = loop.time() + join_timeout_s
        while node.cfg is None and not node.stopped.is_set():
            if loop.time() > end:
                raise SystemExit(f"radio_host {name}: no world admitted it within "
                                 f"{join_timeout_s:g} s (run id {run!r} at {endpoint})")
            await asyncio.sleep(0.05)
        if on_join is not None:
            on_join()
        await node.stopped.wait()
    finally:
        node.close()
        t.close()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--connect", required=True, metavar="ENDPOINT")
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--key-file", type=Path, required=True)
    ap.add_argument("--name", required=True)
    ap.add_argument("--join-timeout", type=float, default=limits.DEFAULT_JOIN_TIMEOUT_S)
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING,
                        format=f"host {a.name}: %(levelname)s %(message)s")
    try:  # the checks of `swarm host`: bad input is one line and exit 2
        check_name("--name", a.name)
        check_name("--run-id", a.run_id)
        limits.check_join_timeout(a.join_timeout)
        key = read_key_file(a.key_file)
    except (ValueError, OSError) as err:
        print(f"radio_host {a.name}: {err}", file=sys.stderr)
        sys.exit(2)
    try:
        asyncio.run(run_host(a.connect, a.run_id, a.name, key, a.join_timeout))
    except KeyboardInterrupt:
        sys.exit(130)
    except Exception as err:  # one line, never a traceback
        sys.exit(f"radio_host {a.name}: {err}")


if __name__ == "__main__":
    main()
