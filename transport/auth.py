"""Authenticated frames: a :class:`Transport` wrapper that signs every payload it publishes
and drops, before any handler runs, every payload it cannot verify.

A run has one secret key (32 random bytes). Each signer (an agent host, the world) signs
with a key of its own derived from it, ``BLAKE2b(name, key=run_key)``, so a receiver that
knows the run key can derive any signer's key, check the tag, and learn *who* signed: the
world uses that to accept a commit for an agent only from the host that owns it, a host to
accept a control message only from the world. Someone without the run key can neither
produce a valid tag nor pass for another signer.

On the wire a payload is the msgpack array ``[payload_bytes, signer, tag]``; the tag is a
keyed BLAKE2b-128 over the key expression, the run id, the signer's name and the payload
(each length-prefixed, so no two different tuples hash the same bytes). Verification uses
:func:`hmac.compare_digest` (constant time). Counted in :attr:`SignedTransport.rejected`:
anything that is not such an array, names an unknown or empty signer, or fails the tag.

Liveliness tokens are signed too, in their key expression (a token carries no payload):
:meth:`SignedTransport.declare_token` declares ``KEY/TAG``, where the signer is ``KEY``'s
last chunk (a host's token ``.../alive/host/NAME``, the world's ``.../alive/world``) and
``TAG`` the hex of its MAC over ``KEY``; a subscriber (:meth:`~SignedTransport.
subscribe_liveliness`, :meth:`~SignedTransport.alive_tokens`) sees ``KEY`` only for a
token whose tag verifies, and counts the rest in :attr:`SignedTransport.tokens_rejected`.
So a session without the run key can declare no token a run counts. (It can repeat a
genuine token's key expression it has seen; a token held twice ends when the last holder
closes it, so a repeat can only keep a token up, never take one down.)

The wrapper knows keys, bytes and signer names only. Replays of genuine payloads are the
receiver's business (the swarm rejects frames outside their epoch/phase window).
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from collections.abc import Callable
from typing import Any

import msgpack

from transport.base import (
    FrameHandler,
    LivelinessHandler,
    QueryHandler,
    Subscription,
    Transport,
    TransportCounters,
)

KEY_BYTES = 32
TAG_BYTES = 16
MAX_SIGNER = 64  # bytes of a signer's name (a host name)
_PERSON = b"swarm-signer-key"  # 16 bytes: BLAKE2b's personalisation field
_MAC_PERSON = b"swarm-frame-mac0"
_TOKEN = b"\x00liveliness-token"  # what a token's tag covers besides its key (no payload)

SignedHandler = Callable[[str, bytes, str], None]


class AuthError(ValueError):
    """A key that is not usable (wrong length, unreadable file)."""


def new_key() -> bytes:
    """A fresh run key: 32 bytes from :mod:`secrets`."""
    return secrets.token_bytes(KEY_BYTES)


def check_key(key: bytes) -> bytes:
    if not isinstance(key, bytes) or len(key) != KEY_BYTES:
        raise AuthError(f"a run key is {KEY_BYTES} bytes, got "
                        f"{len(key) if isinstance(key, bytes) else type(key).__name__}")
    return key


def signer_key(run_key: bytes, signer: str) -> bytes:
    """The key ``signer`` signs with, derived from the run key."""
    return hashlib.blake2b(signer.encode(), key=run_key, digest_size=32,
                           person=_PERSON).digest()


def _lp(b: bytes) -> bytes:
    return len(b).to_bytes(4, "little") + b


def mac(skey: bytes, key_expr: str, run: str, signer: str, payload: bytes) -> bytes:
    """The tag of ``payload`` published on ``key_expr`` by ``signer`` in ``run``."""
    h = _mac_head(skey, key_expr, run, signer)
    h.update(payload)
    return h.digest()


def _mac_head(skey: bytes, key_expr: str, run: str, signer: str) -> Any:
    """The MAC's state after everything but the payload (a hasher to ``copy``)."""
    h = hashlib.blake2b(key=skey, digest_size=TAG_BYTES, person=_MAC_PERSON)
    h.update(_lp(key_expr.encode()) + _lp(run.encode()) + _lp(signer.encode()))
    return h


def seal(skey: bytes, key_expr: str, run: str, signer: str, payload: bytes) -> bytes:
    """The wire form of a signed payload."""
    return msgpack.packb([payload, signer, mac(skey, key_expr, run, signer, payload)],
                         use_bin_type=True)


def payload_of(wire: bytes) -> bytes:
    """The payload inside a signed wire payload, *unverified* (for tests and observers)."""
    obj = msgpack.unpackb(wire, raw=False)
    if not isinstance(obj, list) or len(obj) != 3 or not isinstance(obj[0], bytes):
        raise ValueError("not a signed payload")
    return obj[0]


class SignedTransport(Transport):
    """Sign what is published as ``signer``; deliver only what verifies.

    ``authenticate=False`` keeps the wire shape but writes an empty tag and checks none
    (for measuring what the MAC costs: never for a run someone else can reach).
    """

    def __init__(self, inner: Transport, run: str, key: bytes, signer: str, *,
                 authenticate: bool = True) -> None:
        if not signer or len(signer.encode()) > MAX_SIGNER:
            raise AuthError(f"a signer name is 1..{MAX_SIGNER} bytes, got {signer!r}")
        self.inner, self.run, self.signer = inner, run, signer
        self.counters: TransportCounters = inner.counters  # the same object: one count
        self._run_key = check_key(key)
        self.authenticate = authenticate
        self._my_key = signer_key(self._run_key, signer)
        self._keys: dict[str, bytes] = {signer: self._my_key}
        #: (signer, key expression) -> the MAC's state before the payload: a tag is then
        #: one copy and one update (a run has a few signers on a few keys each)
        self._heads: dict[tuple[str, str], Any] = {}
        self.rejected = 0  # payloads dropped: not signed, unknown signer, bad tag
        self.tokens_rejected = 0  # liveliness tokens seen whose key holds no valid tag

    def _key_of(self, signer: str) -> bytes:
        k = self._keys.get(signer)
        if k is None:
            if len(self._keys) > 4096:  # names come from the network: keep the cache bounded
                self._keys = {self.signer: self._my_key}
            k = self._keys[signer] = signer_key(self._run_key, signer)
        return k

    def _tag(self, signer: str, key: str, payload: bytes) -> bytes:
        """:func:`mac` of ``payload`` on ``key`` by ``signer``, from the cached head."""
        head = self._heads.get((signer, key))
        if head is None:
            if len(self._heads) > 4096:  # signers and keys come from the network: bounded
                self._heads = {}
            head = self._heads[(signer, key)] = _mac_head(self._key_of(signer), key, self.run,
                                                           signer)
        h = head.copy()
        h.update(payload)
        return h.digest()

    # ------------------------------------------------------------ frames
    def publish(self, key: str, data: bytes) -> None:
        tag = self._tag(self.signer, key, data) if self.authenticate else b""
        self.inner.publish(key, msgpack.packb([data, self.signer, tag], use_bin_type=True))

    def open(self, key: str, wire: bytes) -> tuple[bytes, str] | None:
        """``(payload, signer)`` of a wire payload that verifies, else ``None`` (counted)."""
        try:
            obj = msgpack.unpackb(wire, raw=False)
        except Exception:  # any malformed input: msgpack raises several types
            obj = None
        if (not isinstance(obj, list) or len(obj) != 3 or not isinstance(obj[0], bytes)
                or not isinstance(obj[1], str) or not isinstance(obj[2], bytes)
                or not 0 < len(obj[1]) <= MAX_SIGNER):
            self.rejected += 1
            return None
        payload, signer, tag = obj
        if self.authenticate and not hmac.compare_digest(tag, self._tag(signer, key, payload)):
            self.rejected += 1
            return None
        return payload, signer

    def subscribe_signed(self, key_expr: str, handler: SignedHandler) -> Subscription:
        """Call ``handler(key, payload, signer)`` for every payload that verifies."""
        def on_wire(key: str, wire: bytes) -> None:
            got = self.open(key, wire)
            if got is not None:
                handler(key, got[0], got[1])

        return self.inner.subscribe(key_expr, on_wire)

    def subscribe_from(self, key_expr: str, signer: str, handler: FrameHandler) -> Subscription:
        """Deliver only what ``signer`` signed; anything signed by someone else is rejected."""
        def on_signed(key: str, data: bytes, who: str) -> None:
            if who == signer:
                handler(key, data)
            else:
                self.rejected += 1

        return self.subscribe_signed(key_expr, on_signed)

    def subscribe(self, key_expr: str, handler: FrameHandler) -> Subscription:
        return self.subscribe_signed(key_expr, lambda k, d, _s: handler(k, d))

    # ------------------------------------------------------- liveliness
    def _token_tag(self, key: str, signer: str) -> str:
        if not self.authenticate:
            return "0"
        return mac(self._key_of(signer), key, self.run, signer, _TOKEN).hex()

    def token_key(self, key: str) -> str:
        """The key expression of the signed token ``key`` (``KEY/TAG``)."""
        return f"{key}/{self._token_tag(key, key.rsplit('/', 1)[-1])}"

    def declare_token(self, key: str) -> Subscription:
        """Declare the token ``key``, signed: its last chunk must be this signer's name."""
        if key.rsplit("/", 1)[-1] != self.signer:
            raise AuthError(f"a token is signed by the name its key ends in: {key!r} is not "
                            f"{self.signer!r}'s")
        return self.inner.declare_token(self.token_key(key))

    def open_token(self, wire_key: str) -> str | None:
        """``KEY`` of a token ``KEY/TAG`` whose tag verifies, else ``None`` (counted)."""
        key, _, tag = wire_key.rpartition("/")
        signer = key.rsplit("/", 1)[-1]
        if (key and signer and len(signer.encode()) <= MAX_SIGNER and len(tag) <= 64
                and hmac.compare_digest(tag.encode(), self._token_tag(key, signer).encode())):
            return key
        self.tokens_rejected += 1
        return None

    def subscribe_liveliness(self, key_expr: str, handler: LivelinessHandler) -> Subscription:
        """``handler(key, alive)`` for the signed tokens matching ``key_expr`` (unsigned
        ones, or ones signed with another key, are counted and not shown)."""
        def on_token(wire_key: str, alive: bool) -> None:
            key = self.open_token(wire_key)
            if key is not None:
                handler(key, alive)

        return self.inner.subscribe_liveliness(f"{key_expr}/*", on_token)

    def alive_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """The signed tokens matching ``key_expr`` alive now."""
        return sorted({k for w in self.inner.alive_tokens(f"{key_expr}/*", timeout_s)
                       if (k := self.open_token(w)) is not None})

    # ------------------------------------------------------- pass-through
    def forget_publisher(self, key: str) -> None:
        self.inner.forget_publisher(key)

    def declare_queryable(self, key: str, answer: QueryHandler) -> Subscription:
        return self.inner.declare_queryable(key, answer)

    def query(self, key_expr: str, payload: bytes = b"", timeout_s: float = 1.0) -> list[bytes]:
        return self.inner.query(key_expr, payload, timeout_s)

    def close(self) -> None:
        self.inner.close()
