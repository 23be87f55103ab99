"""The agent host: the one loop that runs a set of agents, under every runtime.

A host owns everything an agent host does per epoch and phase: the epoch and phase
state, decoding each heard batch once, buffering frames that arrive before their
phase, the radio decision for every (sender, receiver, epoch, phase) pair (range,
partitions, failures, loss: drawn once, when the phase's plan is made), the senders
each agent waits for, calling the algorithms, encoding what they send, commits and
counters. Runtimes are thin drivers around it: they move bytes and keep time.

Per epoch a driver calls :meth:`AgentHost.begin_epoch` (who is on the air, from the
world, and the local agents' views) and :meth:`AgentHost.start` (phase 0: the
algorithms' ``on_epoch_start``); then,
until the epoch ends, it hands every batch it hears to :meth:`AgentHost.receive` and
calls :meth:`AgentHost.step` once the host is ready (:meth:`AgentHost.ready_at`) or the
phase has timed out. ``start`` and ``step`` return the frames to publish, grouped by
cell key. Time comes from the injectable ``clock`` (seconds); a lockstep driver may
ignore it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm.agent.actions import Action
from swarm.agent.algorithm import Algorithm, Params, Received, Step
from swarm.agent.messages import MessageCodec, MessageError
from swarm.agent.views import EpochView
from swarm.figures import merge
from swarm.radio import RadioModel, cell_of, radio_key
from swarm.runtime.base import Commit, HostCounters, OnAir
from transport.frame import Frame, decode_batch, encode_batch, encode_frame

log = logging.getLogger(__name__)

_NONE: tuple[Received, ...] = ()
_KEY = 1 << 32  # (receiver index, sender id) packed into one int64 for vectorized lookups

Clock = Callable[[], float]
#: ``(phase, logic, steps) -> steps``: a test driver's interposition point between the
#: algorithms' calls of a phase and the handling of their steps (fault injection); no
#: runtime sets it
StepHook = Callable[[int, Mapping[int, Algorithm], dict[int, Step]], dict[int, Step]]
#: ``(epoch, phase, agent, message)``: an observer of the negotiation (the viewer's
#: recorder). Called with a local agent's id and its message when it sends, and with
#: ``agent=None`` and the phase's radio plan, a tuple of ``(receiver, sender)`` id pairs
#: (the deliveries that happen if the sender speaks), when a phase's plan is drawn. It
#: sees, never changes: the schedule is the same with and without it.
TraceHook = Callable[[int, int, "int | None", object], None]


@dataclass
class _Plan:
    """The radio's verdict for the frames of one phase, drawn once when the phase begins.

    ``pairs`` are (receiver index into ``active``, sender id) of the deliveries that will
    happen if the sender speaks (in range, not lost, and the receiver waits for it);
    ``delay`` their emulated radio delay, seconds."""

    phase: int
    recv: NDArray[np.int64]
    send: NDArray[np.int64]
    delay: NDArray[np.float64]
    need: set[int]  # senders whose frame of this phase has not arrived yet
    heard: NDArray[np.int64]  # sender of every in-range pair (for the radio counters)
    lost: NDArray[np.bool_]  # and whether the radio drops it


class AgentHost:
    """The logic of the agents ``agent_ids`` with one algorithm, and their radio."""

    def __init__(self, algo_cls: type[Algorithm], params: Params, seed: int,
                 agent_ids: Iterable[int], radio: RadioModel, *, run: str = "local",
                 cell_km: float = 1.0, max_phases: int = 1000,
                 clock: Clock = time.perf_counter, step_hook: StepHook | None = None,
                 cpu_scale: float = 1.0, hop_s: float = 0.0, phase_timeout_s: float = 0.0,
                 cpu_meter: Clock = time.thread_time, trace: TraceHook | None = None) -> None:
        if max_phases < 1:
            raise ValueError(f"max_phases must be >= 1, got {max_phases}")
        self.algo_cls = algo_cls
        self._logic = {a: algo_cls(a, params, seed) for a in sorted(agent_ids)}
        self._codec = MessageCodec(algo_cls.messages)
        self.radio = radio
        self.run, self.cell_km, self.max_phases = run, cell_km, max_phases
        self._clock = clock
        self._hook = step_hook
        self.trace = trace
        if not (cpu_scale >= 0 and hop_s >= 0 and phase_timeout_s >= 0):
            raise ValueError("cpu_scale, hop_s and phase_timeout_s must be >= 0")
        self.cpu_scale, self.hop_s, self.phase_timeout_s = cpu_scale, hop_s, phase_timeout_s
        self._meter = cpu_meter
        self._vclock: dict[int, float] = {}  # each local agent's causal decision clock
        self.cpu_s = 0.0  # CPU time of every local agent's calls this epoch (unscaled)
        self._epoch = -1
        self._phase = 0
        self._active: list[int] = []
        self._views: list[EpochView] = []
        self._expect: dict[int, frozenset[int] | None] = {}
        self._commits: dict[int, Commit] = {}
        self._reported: set[int] = set()
        self.counters = HostCounters()
        self._t0 = 0.0
        self._keys: dict[int, str] = {}
        self._pairs: tuple[NDArray[np.int64], NDArray[np.int64]] = (
            np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
        self._active_rows = np.zeros(0, dtype=np.int64)
        self._audible: set[int] = set()  # senders in range of some local agent this epoch
        self._on_air: set[int] = set()  # every agent on the air this epoch
        # phase -> sender -> (body, arrival time, sender's causal clock at the send)
        self._buf: dict[int, dict[int, tuple[object, float, float]]] = {}
        self._own: dict[int, tuple[object, Received]] = {}  # what local agents sent this phase
        self._plan: _Plan | None = None
        self._dead: set[int] = set()
        self._expect_keys: dict[int, tuple[frozenset[int], NDArray[np.int64]]] = {}
        self._keys_cache: tuple[list[int], tuple[frozenset[int] | None, ...], NDArray[np.int64],
                                NDArray[np.bool_]] | None = None

    # ------------------------------------------------------------ read-only state
    @property
    def agents(self) -> tuple[int, ...]:
        return tuple(self._logic)

    @property
    def logic(self) -> Mapping[int, Algorithm]:
        """The agents' algorithm objects (for tests that check the state an epoch ended in)."""
        return self._logic

    @property
    def epoch(self) -> int:
        return self._epoch

    @property
    def phase(self) -> int:
        """The phase whose frames the host is collecting (frames sent by the last call)."""
        return self._phase

    @property
    def active(self) -> tuple[int, ...]:
        """Local agents online this epoch."""
        return tuple(self._active)

    @property
    def pending(self) -> list[int]:
        """Local online agents that have not committed yet."""
        return [a for a in self._active if a not in self._commits]

    @property
    def expects(self) -> Mapping[int, frozenset[int] | None]:
        """The senders each local agent waits for in the current phase (None: anyone)."""
        return self._expect

    @property
    def commits(self) -> Mapping[int, Commit]:
        return self._commits

    @property
    def capped(self) -> bool:
        """The epoch reached the phase cap: nothing more is stepped."""
        return self._phase >= self.max_phases

    @property
    def idle(self) -> bool:
        """Every local agent has decided, and none waits for anybody: stepping on would
        only spin through empty phases until the epoch ends."""
        return not self.pending and not any(
            self._expect.get(a) is None or self._expect.get(a) for a in self._active)

    def waiting_for(self) -> frozenset[int]:
        """Senders whose frame of the current phase some local agent will receive and has
        not yet arrived."""
        return frozenset(self._plan.need) if self._plan is not None else frozenset()

    def figures(self) -> dict[str, Any]:
        """The local online agents' own measurements this epoch, merged (swarm.figures)."""
        out: dict[str, Any] = {}
        for a in self._active:
            fig = self._logic[a].figures()
            if fig:
                merge(out, fig)
        return out

    def new_commits(self) -> list[tuple[int, Commit]]:
        """Commits not returned by an earlier call (what a networked host reports)."""
        new = [(a, c) for a, c in sorted(self._commits.items()) if a not in self._reported]
        self._reported.update(a for a, _ in new)
        return new

    # ------------------------------------------------------------------ epochs
    def begin_epoch(self, epoch: int, on_air: OnAir, views: Sequence[EpochView]) -> None:
        """Set the epoch, who is on the air (true positions, from the world) and the views
        of the local online agents (others in ``views`` are ignored). From here on the
        host buffers the epoch's frames; :meth:`start` runs phase 0."""
        self.radio.begin_epoch(epoch, on_air.ids, on_air.xy, on_air.radius)
        self._epoch, self._phase = epoch, 0
        self._views = sorted((v for v in views if v.me.id in self._logic), key=lambda v: v.me.id)
        self._active = [v.me.id for v in self._views]
        self._keys = {v.me.id: radio_key(self.run, cell_of(v.me.x, v.me.y, self.cell_km))
                      for v in self._views}
        act = np.array(self._active, dtype=np.int64)
        self._active_rows = self.radio.rows(act)
        self._pairs = self.radio.in_range_rows(act)
        self._audible = set(self.radio.ids[self._pairs[0]].tolist())
        self._on_air = set(on_air.ids.tolist())
        self._expect = {}
        self._commits = {}
        self._reported = set()
        self.counters = HostCounters()
        self._plan = None
        self._dead = set()
        self._buf = {}
        self._own = {}
        self._vclock = dict.fromkeys(self._active, 0.0)
        self.cpu_s = 0.0

    @property
    def send_keys(self) -> frozenset[str]:
        """The cell keys the local online agents send on this epoch."""
        return frozenset(self._keys.values())

    @property
    def positions(self) -> NDArray[np.float64]:
        """True positions of the local online agents (where their radios listen)."""
        rows = self._active_rows
        return self.radio.xy[rows[rows >= 0]]

    def start(self) -> dict[str, list[bytes]]:
        """Phase 0 for the local online agents; returns the frames to publish by key."""
        self._t0 = self._clock()
        out: list[tuple[int, bytes]] = []
        for v in self._views:
            step, cpu = self._call(v.me.id, partial(_epoch_start, v))
            self._tick(v.me.id, 0.0, cpu, step.wait_s)
            self._handle(v.me.id, step, out)
        self._plan_phase()
        return self._by_key(out)

    def mark_dead(self, agents: Iterable[int]) -> None:
        """These agents went offline with their host: nobody waits for them any more."""
        self._dead.update(agents)
        if self._plan is not None:
            self._plan.need -= self._dead

    # ----------------------------------------------------------------- frames
    def receive(self, data: bytes) -> None:
        """Take one heard batch: decode it once, keep the frames of this epoch's current
        and later phases from senders that some local agent can hear."""
        frames, bad = decode_batch(data)
        c = self.counters
        c.frames_invalid += bad
        now = self._clock()
        plan = self._plan
        for f in frames:
            if f.epoch != self._epoch:
                if f.epoch < self._epoch:
                    c.frames_stale += 1
                else:
                    c.frames_ahead += 1
                continue
            if f.phase < self._phase:
                c.frames_stale += 1
                continue
            if f.phase >= self.max_phases:
                c.frames_rejected += 1  # no valid frame has a phase beyond the cap
                continue
            if f.sender not in self._audible:
                if f.sender in self._on_air:
                    c.frames_unheard += 1  # in a heard cell, out of every local agent's range
                else:
                    c.frames_rejected += 1  # no such agent on the air this epoch
                continue
            if f.phase > self._phase:
                c.frames_early += 1
            self._buf.setdefault(f.phase, {})[f.sender] = (f.body, now, f.clock)
            if plan is not None and f.phase == plan.phase:
                plan.need.discard(f.sender)

    def ready_at(self) -> float | None:
        """When the current phase can be stepped: ``None`` while an expected frame is
        missing, else the clock time by which every frame has its emulated delay behind
        it (in the past when ready now)."""
        plan = self._plan
        if plan is None or plan.need:
            return None
        if not len(plan.delay):
            return 0.0
        got = self._buf.get(plan.phase, {})
        arrival = np.array([got[s][1] if s in got else -np.inf for s in plan.send.tolist()])
        return float(np.max(arrival + plan.delay, initial=0.0))

    def step(self, *, timed_out: bool = False) -> dict[str, list[bytes]]:
        """Deliver the current phase's frames and run the next phase; returns the frames
        to publish by key (empty once capped).

        ``timed_out``: the driver gave up waiting for the phase (counted); a frame whose
        emulated delay is not over by then is withheld from that receiver (counted as
        late). Otherwise every frame is due (the driver waited for :meth:`ready_at`, or
        keeps no time at all, as the lockstep driver).
        """
        plan = self._plan
        if plan is None or self.capped:
            return {}
        c = self.counters
        if timed_out:
            c.phase_timeouts += 1
        got = self._buf.pop(plan.phase, {})
        own, self._own = self._own, {}
        inbox: dict[int, list[Received]] = {}
        reach: dict[int, float] = {}  # receiver -> latest (send clock + link delay) it consumed
        floor: dict[int, float] = {}  # receiver -> its clock after waiting out the timeout
        if timed_out and len(plan.recv):
            # a receiver that waited for a frame that never came (or came too late) waited
            # the whole timeout: that wait is on its causal chain
            missing = ~np.isin(plan.send, np.fromiter(got, dtype=np.int64, count=len(got)))
            for ri in np.unique(plan.recv[missing]).tolist():
                a = self._active[ri]
                floor[a] = self._vclock[a] + self.phase_timeout_s
        if got:
            got_ids = np.fromiter(got, dtype=np.int64, count=len(got))
            if len(plan.heard):
                # radio deliveries and drops of the senders that spoke, before the expect filter
                heard = np.isin(plan.heard, got_ids)
                c.frames_delivered += int((heard & ~plan.lost).sum())
                c.frames_dropped += int((heard & plan.lost).sum())
            if len(plan.recv):
                spoke = np.isin(plan.send, got_ids)
                if timed_out and len(plan.delay):
                    now = self._clock()
                    arrived = np.array([got[s][1] if s in got else 0.0
                                        for s in plan.send.tolist()])
                    late = spoke & (arrived + plan.delay > now + 1e-9)
                    c.frames_late += int(late.sum())
                    spoke &= ~late
                    for ri in np.unique(plan.recv[late]).tolist():
                        a = self._active[ri]
                        floor[a] = self._vclock[a] + self.phase_timeout_s
                recv, send = plan.recv[spoke], plan.send[spoke]
                link = (plan.delay[spoke] if len(plan.delay) else 0.0) + self.hop_s
                msgs = {s: self._message(s, got[s][0], own.get(s))
                        for s in np.unique(send).tolist()}
                # deliveries are sorted by receiver, then sender: one slice per receiver
                cut = np.flatnonzero(np.diff(recv)) + 1
                starts = np.concatenate(([0], cut)).tolist() if len(recv) else []
                ends = [*cut.tolist(), len(recv)] if len(recv) else []
                send_l = send.tolist()
                recv_l = recv.tolist()
                active = self._active
                arrive = np.array([got[x][2] for x in send_l], dtype=np.float64) + link
                latest = np.maximum.reduceat(arrive, starts).tolist() if starts else []
                for a, b, t in zip(starts, ends, latest, strict=True):
                    box = [m for m in (msgs[x] for x in send_l[a:b]) if m is not None]
                    inbox[active[recv_l[a]]] = box
                    reach[active[recv_l[a]]] = t
        self._phase += 1
        out: list[tuple[int, bytes]] = []
        calls = {a: self._call(a, partial(_phase, inbox.get(a, _NONE))) for a in self._active}
        steps = {a: st for a, (st, _cpu) in calls.items()}
        if self._hook is not None:
            steps = self._hook(self._phase, self._logic, steps)
        for a in self._active:
            self._tick(a, max(reach.get(a, 0.0), floor.get(a, 0.0)), calls[a][1],
                       steps[a].wait_s)
            self._handle(a, steps[a], out)
        if self.capped:
            c.phase_timeouts += self.force_commit_pending()
            self._plan = None
            return {}
        self._plan_phase()
        return self._by_key(out)

    def force_commit_pending(self) -> int:
        """Agents still undecided when the epoch is given up stay; returns how many."""
        n = 0
        for a in self.pending:
            self._commits[a] = Commit(Action.stay(), self._clock() - self._t0, self._phase,
                                      int(getattr(self._logic[a], "rounds", 0)),
                                      self._vclock.get(a, 0.0))
            n += 1
        return n

    # ---------------------------------------------------------------- internals
    def _plan_phase(self) -> None:
        """Draw the fate of every in-range pair for the frames of the current phase,
        keep the deliveries to receivers that wait for the sender, and the senders still
        to hear from."""
        s_rows, r_idx = self._pairs
        radio = self.radio
        phase = self._phase
        s_ids = radio.ids[s_rows]
        if len(s_rows):
            lost = radio.fate_rows(s_rows, self._active_rows[r_idx], phase)
            sel = ~lost & self._wanted(r_idx, s_ids)
            recv, send = r_idx[sel], s_ids[sel]
            order = np.lexsort((send, recv))  # by receiver, then by sender: sorted inboxes
            recv, send = recv[order], send[order]
        else:
            lost = np.zeros(0, dtype=bool)
            recv = send = np.zeros(0, dtype=np.int64)
        cfg = radio.config
        if len(send) and (cfg.latency_ms > 0 or cfg.jitter_ms > 0):
            delay = radio.pair_delays_s(send, np.array(self._active, dtype=np.int64)[recv], phase)
        else:
            delay = np.zeros(0)
        if self.trace is not None:
            act = self._active
            self.trace(self._epoch, phase, None,
                       tuple((act[r], s) for r, s in zip(recv.tolist(), send.tolist(), strict=True)))
        got = self._buf.get(phase, {})
        need = set(send.tolist()) - self._dead - set(got)
        self._plan = _Plan(phase, recv, send, delay, need, s_ids, lost)

    def _message(self, sender: int, body: object,
                 own: tuple[object, Received] | None) -> Received | None:
        """The message of a heard frame body. A frame this host sent itself comes back
        with the very body it packed: the message it was packed from is reused (the
        schema check is for what others send); anything else is validated."""
        if own is not None and own[0] == body:
            return own[1]
        try:
            return Received(sender, self._codec.unpack(body))
        except MessageError:
            self.counters.frames_invalid += 1
            return None

    def _wanted(self, pr: NDArray[np.int64], senders: NDArray[np.int64]) -> NDArray[np.bool_]:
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

    def _wanted_keys(self) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Sorted (receiver row, sender) keys of the declared senders, and a mask of the
        receivers that take anyone; rebuilt only when an expect set changes (in most
        algorithms it is fixed for the epoch after the first phase)."""
        objs = tuple(self._expect.get(a) for a in self._active)
        c = self._keys_cache
        if (c is not None and c[0] == self._active and len(c[1]) == len(objs)
                and all(x is y for x, y in zip(c[1], objs, strict=True))):
            return c[2], c[3]
        keys: list[NDArray[np.int64]] = []
        open_rows = np.zeros(len(self._active), dtype=bool)
        for i, a in enumerate(self._active):
            e = self._expect.get(a)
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
        self._keys_cache = (list(self._active), objs, flat, mask)
        return flat, mask

    def _call(self, agent: int, fn: Callable[[Algorithm], Step]) -> tuple[Step, float]:
        """The agent's step and the CPU time (the calling thread's) it took."""
        meter = self._meter
        t0 = meter()
        try:
            step = fn(self._logic[agent])
        except Exception:
            self.counters.agent_errors += 1
            log.exception("agent %d (%s) raised in epoch %d phase %d", agent,
                          self.algo_cls.name, self._epoch, self._phase)
            step = Step(commit=Action.stay() if agent not in self._commits else None)
        cpu = max(meter() - t0, 0.0)
        self.cpu_s += cpu
        return step, cpu

    def _tick(self, agent: int, reach: float, cpu: float, wait: float = 0.0) -> None:
        """Lamport-style: the agent's clock after a call is the later of its own clock and
        the latest consumed frame's send clock + link delay, plus its own computation (CPU
        time, scaled, and the time it waited on an external service, ``Step.wait_s``)."""
        clk = self._vclock
        clk[agent] = (max(clk.get(agent, 0.0), reach) + cpu * self.cpu_scale
                      + max(float(wait), 0.0))

    def _handle(self, agent: int, step: Step, out: list[tuple[int, bytes]]) -> None:
        self._expect[agent] = step.expect
        if step.commit is not None and agent not in self._commits:
            rounds = getattr(self._logic[agent], "rounds", 0)
            self._commits[agent] = Commit(step.commit, self._clock() - self._t0, self._phase,
                                          int(rounds), self._vclock[agent])
        if step.send is not None:
            try:
                body = self._codec.pack(step.send)
            except MessageError:
                self.counters.agent_errors += 1
                log.error("agent %d sent an undeclared message %r", agent, step.send)
                return
            data = encode_frame(Frame(self._epoch, self._phase, agent, body,
                                      self._vclock[agent]))
            self._own[agent] = (body, Received(agent, step.send))
            if self.trace is not None:
                self.trace(self._epoch, self._phase, agent, step.send)
            self.counters.frames_sent += 1
            self.counters.bytes_sent += len(data)
            out.append((agent, data))

    def _by_key(self, out: list[tuple[int, bytes]]) -> dict[str, list[bytes]]:
        by: dict[str, list[bytes]] = {}
        for agent, data in out:
            by.setdefault(self._keys[agent], []).append(data)
        return by


def _epoch_start(view: EpochView, logic: Algorithm) -> Step:
    return logic.on_epoch_start(view)


def _phase(inbox: Sequence[Received], logic: Algorithm) -> Step:
    return logic.on_phase(inbox)


def batches(out: Mapping[str, list[bytes]]) -> list[tuple[str, bytes]]:
    """One batch per key, in key order: what a driver publishes."""
    return [(k, encode_batch(v)) for k, v in sorted(out.items())]
