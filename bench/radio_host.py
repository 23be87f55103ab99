"""An agent host whose every radio frame goes through the router, even to its own agents.

    python -m bench.radio_host --connect tcp/IP:PORT --run-id RUN --key-file K --name NAME

``swarm host`` runs one Zenoh session: a frame between two of its own agents is delivered
inside that session and never touches the network, while a frame to another host goes
through the router. Over a delaying network that makes two kinds of radio link (no
delay inside a host, two crossings between hosts), which the emulator's radio model (one
delay for every link) does not have. This host is ``swarm host`` with one difference: it
publishes its radio frames on a second session that subscribes to nothing, so every
radio frame, to whichever agent, goes out to the router and comes back (two crossings of
the line, like a frame between hosts). Control messages, subscriptions and liveliness
stay on the first session. The host loop, the signing and the protocol are the
package's own (:class:`swarm.runtime.hostnode.HostNode` over
:class:`transport.zenoh_transport.ZenohTransport`); only the transport is composed here.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from collections.abc import Callable
from pathlib import Path

from swarm.radio.cells import radio_prefix
from swarm.runtime.hostnode import HostNode
from swarm.runtime.security import read_key_file
from transport.base import (
    FrameHandler,
    LivelinessHandler,
    Subscription,
    Transport,
    TransportCounters,
)
from transport.zenoh_transport import ZenohConfig, ZenohTransport


class RadioThroughRouter(Transport):
    """``main`` for everything but the publishing of radio keys, which goes to ``out`` (a
    session with no subscribers: the router hands the frame back to ``main``)."""

    def __init__(self, main: ZenohTransport, out: ZenohTransport, run: str) -> None:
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
                   join_timeout_s: float = 60.0,
                   on_join: Callable[[], None] | None = None) -> None:
    """Join the run at ``endpoint`` and serve it until the world says stop or leaves."""
    loop = asyncio.get_running_loop()
    conf = ZenohConfig(mode="client", connect=(endpoint,))
    main = ZenohTransport(conf, loop)
    try:
        out = ZenohTransport(conf, loop)
    except BaseException:
        main.close()
        raise
    t = RadioThroughRouter(main, out, run)
    node = HostNode(t, loop, run, name, key)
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
    ap.add_argument("--join-timeout", type=float, default=60.0)
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING,
                        format=f"host {a.name}: %(levelname)s %(message)s")
    try:
        key = read_key_file(a.key_file)
        asyncio.run(run_host(a.connect, a.run_id, a.name, key, a.join_timeout))
    except KeyboardInterrupt:
        sys.exit(130)
    except Exception as err:  # one line, never a traceback
        sys.exit(f"radio_host {a.name}: {err}")


if __name__ == "__main__":
    main()
