"""The Zenoh transport (eclipse-zenoh 1.x): the only module that imports ``zenoh``.

Every callback Zenoh runs on its own threads does one thing: copy the payload
out of the sample and hand ``handler(key, data)`` to the asyncio loop with
``call_soon_threadsafe``. Publishers use blocking congestion control, so the
transport never drops a frame silently: a put that fails is counted in
``counters.dropped`` and never raised. Their puts are not express: Zenoh may
batch them (express puts made the default run over four host processes slower
here, 7.1-8.4 s against 6.4-8.0 s in four alternating pairs, with more system
time).

Samples wait for the loop in an inbox with a bound (frames, and bytes of memory:
payload, key and the sample's own objects): a loop
stalled for so long that the inbox fills loses the samples that do not fit, counted
in ``counters.dropped`` and logged once, instead of growing without limit under a
flood.

Sessions are opened with multicast scouting off and explicit endpoints, so
runs on one machine never find each other by accident.
"""

from __future__ import annotations

import asyncio
import atexit
import collections
import contextlib
import json
import logging
import os
import re
import socket
import struct
import sys
import tempfile
import threading
import weakref
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh

from transport import zenoh_threads
from transport.base import (
    FrameHandler,
    LivelinessHandler,
    QueryHandler,
    Subscription,
    Transport,
    TransportCounters,
    TransportError,
)
from transport.networks import Link, LinkSecurity, Network

log = logging.getLogger(__name__)
_log_ready = False


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A loopback TCP endpoint on a port that was free a moment ago (bind to 0, release)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


#: a client's retries while its router is not up yet: 20 ms, then twice as long each time,
#: at most half a second apart
CLIENT_RETRY = {"period_init_ms": 20, "period_max_ms": 500, "period_increase_factor": 2}


@dataclass(frozen=True)
class ZenohConfig:
    """How a session joins: ``mode`` peer / client / router, and its endpoints."""

    mode: str = "peer"
    listen: Sequence[str] = ()
    connect: Sequence[str] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    def to_zenoh(self) -> Any:
        if self.mode not in ("peer", "client", "router"):
            raise ValueError(f"zenoh mode must be peer, client or router, got {self.mode!r}")
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/delay", "0")
        conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.mode == "client" and self.connect:
            # keep retrying while the router comes up instead of failing at once, and soon:
            # a run's hosts start before its world opens the router (Zenoh's first retry
            # comes after a second, which was most of a 4-host run's start-up)
            conf.insert_json5("connect/timeout_ms", "10000")
            conf.insert_json5("connect/retry", json.dumps(CLIENT_RETRY))
        for k, v in self.extra.items():
            conf.insert_json5(k, json.dumps(v))
        return conf


def _open(config: ZenohConfig) -> Any:
    """``zenoh.open`` of ``config``; any failure is a one-line :class:`TransportError`
    (what went wrong and where, never a Rust backtrace)."""
    _check_environment()
    try:
        return zenoh.open(config.to_zenoh())
    except zenoh.ZError as err:  # one line naming the endpoint
        raise _open_error(config, err) from None
    except BaseException as err:  # a panic in Zenoh (pyo3's PanicException)
        if type(err).__name__ != "PanicException":
            raise
        raise _panic_error(err) from None


def _check_environment() -> None:
    """A one-line :class:`TransportError` for a ``ZENOH_RUNTIME`` Zenoh cannot read (it
    would panic on it, with a backtrace)."""
    runtimes = zenoh_threads.problem()
    if runtimes is not None:
        raise TransportError(f"{runtimes}; unset it for Zenoh's defaults")


def _panic_error(err: BaseException) -> TransportError:
    """A one-line :class:`TransportError` for a panic inside ``zenoh.open`` (the one
    known, a ``ZENOH_RUNTIME`` Zenoh cannot read, is refused before it by
    :func:`transport.zenoh_threads.problem`; this names the variable if it is set)."""
    text = str(err).splitlines()[0] if str(err) else type(err).__name__
    runtime = os.environ.get(zenoh_threads.VARIABLE)
    named = f" ({zenoh_threads.VARIABLE}={runtime[:200]!r})" if runtime is not None else ""
    return TransportError(f"zenoh failed to open a session{named}: {text[:300]}")


def _open_error(config: ZenohConfig, err: Exception) -> TransportError:
    """A one-line :class:`TransportError` for a session that failed to open: what went
    wrong and at which endpoint, without zenoh's source locations."""
    text = str(err)
    m = re.search(r'msg: "(.*?)"', text)  # a JSON5 config error wraps the real message
    if m:
        text = m.group(1)
    text = re.sub(r" at /\S+\.rs:\d+\.?", "", text).replace("\n", " ").strip(" .]")
    text = text.replace("[", "", 1) if text.count("[") > text.count("]") else text
    for ep in (*config.listen, *config.connect):
        if ep.count("/") < 1 or ep.split("/", 1)[1] == "":
            return TransportError(f"zenoh endpoint {ep!r} is not of the form "
                                  f"<protocol>/<address>, e.g. tcp/127.0.0.1:7447")
    if "Address already in use" in text:
        return TransportError(f"cannot listen on {', '.join(config.listen)}: the address is "
                              f"already in use")
    if "Unable to connect" in text:
        ca = config.extra.get("transport/link/tls/root_ca_certificate")
        for ep in config.connect:
            problem = tls_problem(ep, ca) if ep.startswith("tls/") else None
            if problem:  # zenoh says only "timeout" for a certificate it refused
                return TransportError(f"cannot connect to {ep}: {problem}")
        return TransportError(f"cannot connect to {', '.join(config.connect)}: no Zenoh "
                              f"router answered ({text.rsplit('.', 1)[-1].strip() or 'timeout'})")
    where = ", ".join([*(f"listen {e}" for e in config.listen),
                       *(f"connect {e}" for e in config.connect)]) or "no endpoint"
    return TransportError(f"zenoh {config.mode} session ({where}) failed to open: {text}")


def tls_problem(endpoint: str, ca: str | None, timeout_s: float = 3.0) -> str | None:
    """Why a TLS handshake with ``endpoint`` fails certificate checks against ``ca`` (the
    certificate expired, names another host, or is not signed by that CA), or None if
    the certificate is fine or the endpoint cannot be reached at all. Zenoh reports such
    a failure as a connect timeout; this names it."""
    import socket
    import ssl

    rest = endpoint.split("/", 1)[1]
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    try:
        ctx = ssl.create_default_context(cafile=ca) if ca else ssl.create_default_context()
    except (OSError, ssl.SSLError) as err:
        return f"TLS CA certificate {ca}: unreadable ({err})"
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s) as sock, \
                ctx.wrap_socket(sock, server_hostname=host):
            return None
    except ssl.SSLCertVerificationError as err:
        return (f"TLS certificate error: {err.verify_message} (the server's certificate, "
                f"checked against --tls-ca {ca})")
    except (OSError, ValueError, ssl.SSLError):
        return None


class _ZSub(Subscription):
    def __init__(self, inner: Any) -> None:
        self._inner: Any = inner

    def close(self) -> None:
        if self._inner is not None:
            with contextlib.suppress(Exception):  # the session may already be closed
                self._inner.undeclare()
            self._inner = None


#: the inbox bound: samples received but not yet handed to the loop. A run drains it
#: every loop iteration (a few hundred frames); a hostile flood of 10^5 frames kept
#: about 22 MB of payload queued at its peak
MAX_INBOX_FRAMES = 200_000
MAX_INBOX_BYTES = 64 * 1024 * 1024
#: what a queued sample costs beyond its payload and key, counted against the byte bound
#: so that it bounds the memory the inbox holds, not only the payload: the bytes and str
#: objects' headers, the (handler, key, payload) tuple and its deque slot (154 bytes on
#: CPython 3.11; a flood of 180-byte frames holds twice its payload)
SAMPLE_OVERHEAD = (sys.getsizeof(b"") + sys.getsizeof("") + sys.getsizeof((None, None, None))
                   + struct.calcsize("P"))


class ZenohTransport(Transport):
    """One Zenoh session (one per process); handlers run on ``loop``."""

    def __init__(self, config: ZenohConfig, loop: asyncio.AbstractEventLoop, *,
                 max_inbox_frames: int = MAX_INBOX_FRAMES,
                 max_inbox_bytes: int = MAX_INBOX_BYTES, echo: bool = True) -> None:
        if max_inbox_frames < 1 or max_inbox_bytes < 1:
            raise ValueError(f"inbox bounds must be >= 1, got {max_inbox_frames} frames, "
                             f"{max_inbox_bytes} bytes")
        global _log_ready
        if not _log_ready:
            zenoh.init_log_from_env_or("error")
            _log_ready = True
        self.config = config
        self.loop = loop
        #: whether what this session publishes reaches its own subscribers too (False: only
        #: other sessions'; for a session whose one user hands its own data to itself)
        self.echo = echo
        self.counters = TransportCounters()
        self.session: Any = _open(config)
        self._pubs: dict[str, Any] = {}
        self._inbox: collections.deque[tuple[FrameHandler, str, bytes]] = collections.deque()
        self._inbox_bytes = 0
        self._overflow = 0  # samples the full inbox refused since the last drain
        self._max_frames, self._max_bytes = max_inbox_frames, max_inbox_bytes
        self._warned_overflow = False
        self._lock = threading.Lock()
        self._subs: list[_ZSub] = []
        self._closed = False
        _still_open.add(self)

    # ------------------------------------------------------------ publishing
    def publish(self, key: str, data: bytes) -> None:
        pub = self._pubs.get(key)
        try:
            if pub is None:
                pub = self._pubs[key] = self.session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.BLOCK, express=False,
                    allowed_destination=None if self.echo else zenoh.Locality.REMOTE)
            pub.put(data)
        except Exception as err:  # a closed session or a refused put: count, never raise
            self.counters.dropped += 1
            # a put after this transport (or its session, at an interrupt) was closed is
            # the run ending, not news: counted, not said
            closing = self._closed or "session closed" in str(err).lower()
            (log.debug if closing else log.warning)("zenoh put on %s failed: %s", key, err)
            return
        self.counters.published += 1
        self.counters.bytes_published += len(data)

    def forget_publisher(self, key: str) -> None:
        """Undeclare the cached publisher of ``key`` (a cell nobody local sends on any more)."""
        pub = self._pubs.pop(key, None)
        if pub is not None:
            pub.undeclare()

    # ----------------------------------------------------------- subscribing
    def subscribe(self, key_expr: str, handler: FrameHandler) -> Subscription:
        inbox, lock = self._inbox, self._lock

        def on_sample(sample: Any) -> None:  # Zenoh thread: copy out, queue, return
            try:
                item = (handler, str(sample.key_expr), sample.payload.to_bytes())
                size = len(item[1]) + len(item[2]) + SAMPLE_OVERHEAD
                with lock:
                    wake = not inbox and not self._overflow
                    if (len(inbox) >= self._max_frames
                            or self._inbox_bytes + size > self._max_bytes):
                        self._overflow += 1  # counted on the loop (see _drain)
                    else:
                        inbox.append(item)
                        self._inbox_bytes += size
                if wake:  # one loop wake-up per burst of samples, not one per sample
                    with contextlib.suppress(RuntimeError):  # loop closed: shutting down
                        self.loop.call_soon_threadsafe(self._drain)
            except KeyboardInterrupt as interrupt:
                # Ctrl-C / SIGTERM landed here: a put of this process delivers to its own
                # subscribers on the main thread, and Zenoh would swallow the exception
                _reraise_on(self.loop, interrupt)

        sub = _ZSub(self.session.declare_subscriber(key_expr, on_sample))
        self._subs.append(sub)
        return sub

    def _drain(self) -> None:
        """On the loop: run the handlers of everything queued since the last drain."""
        if self._closed:  # samples still queued at close go nowhere
            return
        with self._lock:
            items = list(self._inbox)
            self._inbox.clear()
            self._inbox_bytes = 0
            overflow, self._overflow = self._overflow, 0
        if overflow:
            self.counters.dropped += overflow
            if not self._warned_overflow:
                self._warned_overflow = True
                log.warning("zenoh inbox full (%d frames / %d bytes): %d sample(s) dropped; "
                            "later drops are counted only", self._max_frames,
                            self._max_bytes, overflow)
        self.counters.received += len(items)
        for handler, key, data in items:
            try:
                handler(key, data)
            except Exception:  # a handler bug must not stop delivery to the others
                log.exception("handler for %s raised", key)

    # ------------------------------------------------------------ liveliness
    def declare_token(self, key: str) -> Subscription:
        tok = _ZSub(self.session.liveliness().declare_token(key))
        self._subs.append(tok)
        return tok

    def subscribe_liveliness(self, key_expr: str, handler: LivelinessHandler) -> Subscription:
        loop = self.loop

        def on_sample(sample: Any) -> None:
            try:
                alive = sample.kind == zenoh.SampleKind.PUT
                with contextlib.suppress(RuntimeError):
                    loop.call_soon_threadsafe(handler, str(sample.key_expr), alive)
            except KeyboardInterrupt as interrupt:  # as in subscribe()
                _reraise_on(loop, interrupt)

        sub = _ZSub(self.session.liveliness().declare_subscriber(key_expr, on_sample,
                                                                 history=True))
        self._subs.append(sub)
        return sub

    def declare_queryable(self, key: str, answer: QueryHandler) -> Subscription:
        """Answer every query (``get``) on ``key`` with ``answer(its payload)`` (no reply
        when that is None). It is called on a Zenoh thread: it must be quick and safe to
        call from another thread."""
        def on_query(query: Any) -> None:
            try:
                asked = query.payload
                reply = answer(asked.to_bytes() if asked is not None else b"")
                if reply is not None:
                    query.reply(key, reply)
            except KeyboardInterrupt as interrupt:  # as in subscribe()
                _reraise_on(self.loop, interrupt)
            except Exception as err:  # a closed session: nobody to answer
                log.warning("zenoh reply on %s failed: %s", key, err)

        q = _ZSub(self.session.declare_queryable(key, on_query))
        self._subs.append(q)
        return q

    def query(self, key_expr: str, payload: bytes = b"", timeout_s: float = 1.0) -> list[bytes]:
        """A ``get`` on ``key_expr`` with ``payload``: the payloads of the replies within
        ``timeout_s`` (blocks; it returns as soon as every queryable has answered)."""
        got = self.session.get(key_expr, payload=payload or None, timeout=timeout_s)
        return [ok.payload.to_bytes() for reply in got
                if (ok := getattr(reply, "ok", None)) is not None]

    def alive_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """A liveliness query: blocks (at most ``timeout_s``) until the network answered."""
        keys = set()
        for reply in self.session.liveliness().get(key_expr, timeout=timeout_s):
            ok = getattr(reply, "ok", None)
            if ok is not None:
                keys.add(str(ok.key_expr))
        return sorted(keys)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        _still_open.discard(self)
        for s in reversed(self._subs):
            s.close()
        self._subs.clear()
        for p in self._pubs.values():
            with contextlib.suppress(Exception):
                p.undeclare()
        self._pubs.clear()
        self.session.close()


#: every session not closed yet. An interrupt can land between the end of a run and the
#: ``finally`` that closes its runtime (a signal handler runs at any bytecode); a session
#: left open keeps Zenoh's callback threads, which are not daemons, and the interpreter
#: would wait for them forever at exit. So whatever is still open is closed just before
#: the exit joins the threads.
_still_open: weakref.WeakSet[ZenohTransport] = weakref.WeakSet()


def _close_still_open() -> None:
    for t in list(_still_open):
        with contextlib.suppress(Exception):
            t.close()


# threading's own hook runs before the exit joins the non-daemon threads (atexit runs
# after, too late); where it is missing, atexit is the best there is
getattr(threading, "_register_atexit", atexit.register)(_close_still_open)


def _reraise_on(loop: asyncio.AbstractEventLoop, interrupt: BaseException) -> None:
    """Raise ``interrupt`` from ``loop`` (asyncio lets KeyboardInterrupt out of the loop)."""

    def again() -> None:
        raise interrupt

    with contextlib.suppress(RuntimeError):  # the loop is closed: nothing left to stop
        loop.call_soon_threadsafe(again)


def link_extra(security: LinkSecurity, *, listening: bool,
               dictionary_file: str | None = None) -> dict[str, Any]:
    """Zenoh 1.x configuration entries for the links' security: TLS certificates for a
    listener (its own certificate and key) and for connecting (the CA to check the server
    with), and user/password authentication (a listener checks against
    ``dictionary_file``, :func:`_dictionary`)."""
    extra: dict[str, Any] = {}
    # without --tls-ca, a self-signed --tls-cert is its own CA (spawned hosts trust it)
    ca = security.tls_ca or security.tls_cert
    if ca is not None:
        extra["transport/link/tls/root_ca_certificate"] = ca
    if listening and security.tls_cert is not None:
        extra["transport/link/tls/listen_certificate"] = security.tls_cert
        extra["transport/link/tls/listen_private_key"] = security.tls_key
    if security.auth_user is not None:
        extra["transport/auth/usrpwd/user"] = security.auth_user
        extra["transport/auth/usrpwd/password"] = security.auth_password
        if listening and dictionary_file is not None:
            extra["transport/auth/usrpwd/dictionary_file"] = dictionary_file
    return extra


@contextlib.contextmanager
def _dictionary(security: LinkSecurity) -> Iterator[str | None]:
    """For a listener with user/password authentication: a private (0600) temporary file
    of ``user:password`` lines, as Zenoh reads it when the session opens; removed after."""
    if security.auth_user is None:
        yield None
        return
    fd, path = tempfile.mkstemp(prefix="swarm-usrpwd-", suffix=".txt")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(f"{security.auth_user}:{security.auth_password}\n")
        yield path
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)


#: a link's role as Zenoh's session mode: alone, a peer with no endpoint; the hub, the
#: router the others join; a member, a client of it
_MODES = {"alone": "peer", "hub": "router", "member": "client"}


def link_config(link: Link, dictionary_file: str | None = None) -> ZenohConfig:
    """The session configuration of ``link``."""
    if link.role == "alone":
        return ZenohConfig(mode="peer")
    return ZenohConfig(mode=_MODES[link.role], listen=link.listen, connect=link.connect,
                       extra=link_extra(link.security, listening=link.role == "hub",
                                        dictionary_file=dictionary_file))


class ZenohNetwork(Network):
    """Zenoh as a run's networked transport (:mod:`transport.networks`)."""

    def open(self, link: Link, loop: asyncio.AbstractEventLoop, *,
             echo: bool = True) -> Transport:
        with _dictionary(link.security if link.role == "hub" else LinkSecurity()) as words:
            return ZenohTransport(link_config(link, words), loop, echo=echo)

    def free_endpoint(self) -> str:
        return free_tcp_endpoint()

    def check(self) -> None:
        _check_environment()


def run_router(listen: Sequence[str], stop: threading.Event,
               security: LinkSecurity | None = None,
               on_open: Callable[[], None] | None = None) -> None:
    """Run a plain Zenoh router (no swarm code) until ``stop`` is set: a meeting point
    for ``swarm run --connect`` and ``swarm host --connect`` on several machines, with
    the links' ``security`` (TLS, user/password). ``on_open`` is called once it listens
    (not before: an endpoint that cannot be opened is the error alone)."""
    zenoh.init_log_from_env_or("error")
    security = security or LinkSecurity()
    with _dictionary(security) as words:
        config = ZenohConfig(mode="router", listen=tuple(listen),
                             extra=link_extra(security, listening=True, dictionary_file=words))
        session = _open(config)
    with session:
        if on_open is not None:
            on_open()
        stop.wait()
