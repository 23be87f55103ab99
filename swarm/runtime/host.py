"""An agent host: runs the logic of a set of agents and turns frames into inboxes.

A host is what one process (or one asyncio task group) runs: it calls each
local agent's algorithm, encodes what they send as frames, and for the frames
it hears decodes each one once, asks the radio model which local agents it
reaches (one vectorized call per batch), and hands every agent its inbox,
sorted by sender id. Garbled or foreign frames and bodies are counted and
dropped; an algorithm that raises is counted and its agent stays.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm.agent.actions import Action
from swarm.agent.algorithm import Algorithm, Params, Received, Step
from swarm.agent.messages import MessageCodec, MessageError
from swarm.agent.views import EpochView
from swarm.radio import RadioModel
from transport.frame import Frame, FrameError, decode_frame, encode_frame

log = logging.getLogger(__name__)

_KEY = 1 << 32  # (receiver index, sender id) packed into one int64 for vectorized lookups


@dataclass
class HostCounters:
    frames_sent: int = 0
    bytes_sent: int = 0
    frames_delivered: int = 0  # (frame, receiver) pairs handed to an inbox
    frames_dropped: int = 0  # heard in range but dropped by loss / partition / failure
    frames_invalid: int = 0  # undecodable frames or bodies
    frames_stale: int = 0  # frames of another epoch or phase
    agent_errors: int = 0

    def add(self, other: HostCounters) -> None:
        for k in self.__dataclass_fields__:
            setattr(self, k, getattr(self, k) + getattr(other, k))


@dataclass
class Commit:
    action: Action
    wall_s: float  # wall time from the epoch start to the commit
    phase: int
    rounds: int


@dataclass
class Outgoing:
    sender: int
    data: bytes


@dataclass
class EpochLog:
    commits: dict[int, Commit] = field(default_factory=dict)
    counters: HostCounters = field(default_factory=HostCounters)


class AgentHost:
    """The logic of the agents ``agent_ids`` with one algorithm."""

    def __init__(self, algo_cls: type[Algorithm], params: Params, seed: int,
                 agent_ids: Iterable[int], radio: RadioModel) -> None:
        self.algo_cls = algo_cls
        self.logic = {a: algo_cls(a, params, seed) for a in sorted(agent_ids)}
        self.codec = MessageCodec(algo_cls.messages)
        self.radio = radio
        self.epoch = -1
        self.phase = 0
        self.active: list[int] = []
        self.expect: dict[int, frozenset[int] | None] = {}
        self.log = EpochLog()
        self._t0 = 0.0
        self._pairs: tuple[np.ndarray, np.ndarray] | None = None
        self._pairs_epoch = -1
        self._active_rows = np.zeros(0, dtype=np.int64)
        self._expect_keys: dict[int, tuple[frozenset[int], np.ndarray]] = {}
        self._keys_cache: tuple[list[int], tuple[frozenset[int] | None, ...], np.ndarray,
                                np.ndarray] | None = None

    # --------------------------------------------------------------- epochs
    def start_epoch(self, epoch: int, views: Sequence[EpochView],
                    t0: float | None = None) -> list[Outgoing]:
        """Phase 0 for the local online agents in ``views``; returns their frames."""
        self.epoch, self.phase = epoch, 0
        self._t0 = time.perf_counter() if t0 is None else t0
        self.log = EpochLog()
        self.active = sorted(v.me.id for v in views if v.me.id in self.logic)
        self._pairs = None
        self.expect = {}
        out: list[Outgoing] = []
        for v in sorted(views, key=lambda v: v.me.id):
            if v.me.id in self.logic:
                self._handle(v.me.id, self._call(v.me.id, lambda lg, v=v: lg.on_epoch_start(v)),
                             out)
        return out

    @property
    def pending(self) -> list[int]:
        """Local online agents that have not committed yet."""
        return [a for a in self.active if a not in self.log.commits]

    def decode(self, frames: Iterable[bytes]) -> list[tuple[int, object]]:
        """Decode frames of the current epoch and phase into (sender, message), sorted by sender."""
        got: dict[int, object] = {}
        c = self.log.counters
        for data in frames:
            try:
                f = decode_frame(data)
            except FrameError:
                c.frames_invalid += 1
                continue
            if f.epoch != self.epoch or f.phase != self.phase:
                c.frames_stale += 1
                continue
            try:
                got[f.sender] = self.codec.unpack(f.body)
            except MessageError:
                c.frames_invalid += 1
        return sorted(got.items())

    def step(self, messages: Sequence[tuple[int, object]]) -> list[Outgoing]:
        """Deliver the phase's messages through the radio model and run the next phase.

        Sparse: the pairs in range are found once per epoch (a k-d tree), and each phase
        only draws the fate of the pairs whose sender spoke, so the cost grows with the
        frames heard, not with all (sender, receiver) pairs.
        """
        c = self.log.counters
        inbox: dict[int, list[Received]] = {a: [] for a in self.active}
        if messages and self.active:
            radio = self.radio
            s_rows, r_idx = self._in_range()
            # which message (if any) each on-air sender row sent this phase
            msg_of = np.full(len(radio.ids), -1, dtype=np.int64)
            sender_rows = radio.rows(np.array([s for s, _ in messages], dtype=np.int64))
            on_air = sender_rows >= 0
            msg_of[sender_rows[on_air]] = np.flatnonzero(on_air)
            k = msg_of[s_rows]
            spoke = k >= 0
            ps, pr, pk = s_rows[spoke], r_idx[spoke], k[spoke]
            lost = radio.fate_rows(ps, self._active_rows[pr], self.phase)
            c.frames_delivered += int((~lost).sum())  # radio deliveries, before the expect filter
            c.frames_dropped += int(lost.sum())
            pr, pk = pr[~lost], pk[~lost]
            senders = np.array([s for s, _ in messages], dtype=np.int64)
            want = self._wanted(pr, senders[pk])
            pr, pk = pr[want], pk[want]
            order = np.lexsort((pk, pr))  # by receiver, then by sender (messages are sorted)
            received = [Received(s, m) for s, m in messages]
            active = self.active
            for ri, ki in zip(pr[order].tolist(), pk[order].tolist(), strict=True):
                inbox[active[ri]].append(received[ki])
        self.phase += 1
        out: list[Outgoing] = []
        for a in self.active:
            box = inbox[a]
            self._handle(a, self._call(a, lambda lg, box=box: lg.on_phase(box)), out)
        return out

    def _in_range(self) -> tuple[np.ndarray, np.ndarray]:
        """(sender row, index into ``active``) of the pairs in range, once per epoch."""
        if self._pairs is None or self._pairs_epoch != self.epoch:
            act = np.array(self.active, dtype=np.int64)
            self._pairs = self.radio.in_range_rows(act)
            self._pairs_epoch = self.epoch
            self._active_rows = self.radio.rows(act)
        return self._pairs

    def expected(self) -> tuple[np.ndarray, np.ndarray]:
        """(sender ids, receiver ids): the frames of the current phase that will reach a
        local agent waiting for them (the radio lets them through and the agent's
        ``expect`` names the sender; everyone in range at the beacon phase), if every
        on-air agent speaks. What an asynchronous runtime waits for."""
        if not self.active:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        s_rows, r_idx = self._in_range()
        lost = self.radio.fate_rows(s_rows, self._active_rows[r_idx], self.phase)
        s_rows, r_idx = s_rows[~lost], r_idx[~lost]
        s_ids = self.radio.ids[s_rows]
        want = self._wanted(r_idx, s_ids)
        return s_ids[want], np.array(self.active, dtype=np.int64)[r_idx[want]]

    def _wanted(self, pr: np.ndarray, senders: np.ndarray) -> np.ndarray:
        """An agent hears only the senders it declared (its neighbour table), so every
        runtime hands it the same inbox whatever else reached it."""
        if not len(pr):
            return np.zeros(0, dtype=bool)
        keys, open_rows = self._wanted_keys()
        q = pr * _KEY + senders
        if len(keys):
            pos = np.minimum(np.searchsorted(keys, q), len(keys) - 1)
            want = keys[pos] == q
        else:
            want = np.zeros(len(pr), dtype=bool)
        if len(open_rows):
            want |= open_rows[pr]
        return want

    def _wanted_keys(self) -> tuple[np.ndarray, np.ndarray]:
        """Sorted (receiver row, sender) keys of the declared senders, and a mask of the
        receivers that take anyone; rebuilt only when an expect set changes (in most
        algorithms it is fixed for the epoch after the first phase)."""
        objs = tuple(self.expect.get(a) for a in self.active)
        c = self._keys_cache
        if (c is not None and c[0] == self.active and len(c[1]) == len(objs)
                and all(x is y for x, y in zip(c[1], objs, strict=True))):
            return c[2], c[3]
        keys: list[np.ndarray] = []
        open_rows = np.zeros(len(self.active), dtype=bool)
        for i, a in enumerate(self.active):
            e = self.expect.get(a)
            if e is None:
                open_rows[i] = True
                continue
            cached = self._expect_keys.get(a)
            if cached is None or cached[0] is not e:
                arr = np.fromiter(e, dtype=np.int64, count=len(e))
                cached = self._expect_keys[a] = (e, arr)
            if len(cached[1]):
                keys.append(i * _KEY + cached[1])
        flat = np.sort(np.concatenate(keys)) if keys else np.zeros(0, dtype=np.int64)
        mask = open_rows if open_rows.any() else np.zeros(0, dtype=bool)
        # the cache holds the expect objects themselves, so identity cannot be recycled
        self._keys_cache = (list(self.active), objs, flat, mask)
        return flat, mask

    # -------------------------------------------------------------- helpers
    def _call(self, agent: int, fn: object) -> Step:
        try:
            return fn(self.logic[agent])  # type: ignore[operator]
        except Exception:
            self.log.counters.agent_errors += 1
            log.exception("agent %d (%s) raised in epoch %d phase %d", agent,
                          self.algo_cls.name, self.epoch, self.phase)
            return Step(commit=Action.stay() if agent not in self.log.commits else None)

    def _handle(self, agent: int, step: Step, out: list[Outgoing]) -> None:
        self.expect[agent] = step.expect
        if step.commit is not None and agent not in self.log.commits:
            rounds = getattr(self.logic[agent], "rounds", 0)
            self.log.commits[agent] = Commit(step.commit, time.perf_counter() - self._t0,
                                             self.phase, int(rounds))
        if step.send is not None:
            try:
                body = self.codec.pack(step.send)
            except MessageError:
                self.log.counters.agent_errors += 1
                log.error("agent %d sent an undeclared message %r", agent, step.send)
                return
            data = encode_frame(Frame(self.epoch, self.phase, agent, body))
            self.log.counters.frames_sent += 1
            self.log.counters.bytes_sent += len(data)
            out.append(Outgoing(agent, data))

    def force_commit_pending(self) -> int:
        """Agents still undecided when the runtime gives up the epoch stay; returns how many."""
        n = 0
        for a in self.pending:
            self.log.commits[a] = Commit(Action.stay(), time.perf_counter() - self._t0,
                                         self.phase, int(getattr(self.logic[a], "rounds", 0)))
            n += 1
        return n
