"""One world per run id: the claim a world makes before it starts, atomic on a router.

Nothing on a Zenoh router is atomic, so a "look, then take" check races: two worlds that
start together both look, find nothing and both run. The claim is ordered instead. A
world about to start draws a random nonce and

1. declares a queryable on ``swarm/RUN/ctl/claim`` (its claim, "pending");
2. asks that key (a query carrying its nonce) and collects the answers;
3. decides: it yields if an answer is "established", or "pending" with a smaller nonce,
   or if a query with a smaller nonce reached its own queryable while it was pending;
   otherwise it is established (and answers so from then on). A claim that yielded
   answers "yielded" until it is gone, and nobody yields to it.

Between two worlds A and B that claim at once, at least one sees the other: on one router
each session's declaration reaches it before that session's query, so if A's query
passed before B's queryable was known, B's query came after A's queryable was. Whoever
sees the other compares the nonces the same way, and a world that only *was seen* learns
of the other from the query that reached it (answering and recording happen under one
lock with the decision), so both decide the same: the smaller nonce holds the run id,
unless an established world already does. A world that yields starts nothing.

Every query and answer is signed with the run key (as the world signs everything), and
an answer carries the asker's nonce back, so it cannot be replayed to another claim. A
session without the run key can neither claim the run id nor make a world yield: what
does not verify is counted in :attr:`RunClaim.foreign` and ignored (a world of another
run that uses the same id with another key is such a stranger too).
"""

from __future__ import annotations

import secrets
import threading

import msgpack

from swarm.runtime.security import WORLD_SIGNER as WORLD
from transport.auth import SignedTransport, seal, signer_key
from transport.base import Subscription, Transport

PENDING, ESTABLISHED, YIELDED = "pending", "established", "yielded"


def claim_key(run: str) -> str:
    return f"swarm/{run}/ctl/claim"


class RunClaim:
    """A world's claim of ``run`` on ``transport`` (see the module's docstring)."""

    def __init__(self, transport: Transport, run: str, key: bytes, *,
                 authenticate: bool = True, nonce: bytes | None = None) -> None:
        self.t, self.run = transport, run
        self._open = SignedTransport(transport, run, key, WORLD, authenticate=authenticate)
        self._skey = signer_key(key, WORLD)
        self.authenticate = authenticate
        self.nonce = nonce if nonce is not None else secrets.token_bytes(16)
        self.state = PENDING
        self._rivals: set[bytes] = set()  # nonces of claims that asked while this was pending
        self._lock = threading.Lock()
        self.foreign = 0  # queries and answers that do not verify with the run key
        self._q: Subscription | None = None

    def _seal(self, body: list[object]) -> bytes:
        data = msgpack.packb(body, use_bin_type=True)
        if not self.authenticate:
            return msgpack.packb([data, WORLD, b""], use_bin_type=True)
        return seal(self._skey, claim_key(self.run), self.run, WORLD, data)

    def _unseal(self, wire: bytes) -> list[object] | None:
        got = self._open.open(claim_key(self.run), wire)
        if got is None or got[1] != WORLD:
            self.foreign += 1
            return None
        try:
            body = msgpack.unpackb(got[0], raw=False)
        except Exception:  # any malformed input: msgpack raises several types
            body = None
        if not isinstance(body, list) or not body:
            self.foreign += 1
            return None
        return body

    # ------------------------------------------------------------ the steps
    def declare(self) -> None:
        """Step 1: the claim is visible (pending) to every later query."""
        self._q = self.t.declare_queryable(claim_key(self.run), self._answer)

    def ask(self, timeout_s: float) -> list[tuple[bytes, str]]:
        """Step 2: ``(nonce, state)`` of every other claim that answered, verified."""
        replies = self.t.query(claim_key(self.run), self._seal(["ask", self.nonce]), timeout_s)
        seen = []
        for wire in replies:
            body = self._unseal(wire)
            if body is None:
                continue
            if (len(body) == 4 and body[0] == "answer" and isinstance(body[1], bytes)
                    and body[2] in (PENDING, ESTABLISHED, YIELDED) and body[3] == self.nonce):
                if body[1] != self.nonce and body[2] != YIELDED:  # (a yielded one is leaving)
                    seen.append((body[1], str(body[2])))
            else:
                self.foreign += 1
        return seen

    def decide(self, seen: list[tuple[bytes, str]]) -> bool:
        """Step 3: whether this claim holds the run id (then it is established)."""
        with self._lock:
            lose = any(st == ESTABLISHED or n < self.nonce for n, st in seen) or any(
                n < self.nonce for n in self._rivals)
            self.state = YIELDED if lose else ESTABLISHED
        return not lose

    def claim(self, timeout_s: float) -> bool:
        """The three steps: whether this world holds ``run`` now."""
        self.declare()
        return self.decide(self.ask(timeout_s))

    # ------------------------------------------------------------ answering
    def _answer(self, payload: bytes) -> bytes | None:
        """Another claim asks (on Zenoh's thread): record it while pending, say our state."""
        body = self._unseal(payload)
        if body is None:
            return None
        if len(body) != 2 or body[0] != "ask" or not isinstance(body[1], bytes) or len(
                body[1]) > 64:
            self.foreign += 1
            return None
        asker = body[1]
        if asker == self.nonce:  # our own query reaches our own queryable
            return None
        with self._lock:
            if self.state == PENDING and len(self._rivals) < 1024:
                self._rivals.add(asker)
            state = self.state
        return self._seal(["answer", self.nonce, state, asker])

    def close(self) -> None:
        if self._q is not None:
            self._q.close()
            self._q = None
