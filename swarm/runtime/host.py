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

Standing frames (``Step.standing``): an agent that declares its message stands is not
called again this epoch; its frame crosses the transport once, marked standing, and
every host that hears it keeps it and hands its message (or its cycle of two) to the
receivers in each later phase through that phase's radio plan, as if the agent had
sent it again: the same range, partitions, failures and keyed loss draw. The radio's
counts (``frames_sent``, ``frames_delivered``, ``frames_dropped``, ``bytes_sent``) count
it in every phase; ``frames_wire`` once. Nobody waits for a new frame from a standing
sender, and the standing agent's clock stays at its value when it declared (it ignores
what it receives, so nothing it hears later is on its causal chain).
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
from swarm.agent.algorithm import Algorithm, Received, Step
from swarm.agent.messages import MessageCodec, MessageError
from swarm.agent.views import EpochView
from swarm.figures import merge
from swarm.radio import (
    Cell,
    CellListener,
    PhaseFrames,
    RadioModel,
    cell_of,
    cells_around,
    make_radio,
    radio_key,
)
from swarm.runtime.airstats import (
    BurstRuns,
    ChannelTally,
    LinkTally,
    MediumRecorder,
    PhaseAir,
    count_causes,
    distance_bins,
    medium_causes,
)
from swarm.runtime.base import Commit, EpochOutcome, HostCounters, OnAir
from swarm.runtime.spec import HostSpec
from transport.base import FrameHandler, Transport
from transport.frame import (
    MAX_STANDING_PERIOD,
    MESSAGE_CLOCK_BYTES,
    Frame,
    decode_batch,
    encode_batch,
    encode_frame,
)

log = logging.getLogger(__name__)

_NONE: tuple[Received, ...] = ()
_NOBODY: frozenset[int] = frozenset()
_PACKED_MAX = 4096  # bodies a host remembers, by message
_KEY = 1 << 32  # (receiver index, sender id) packed into one int64 for vectorized lookups

Clock = Callable[[], float]
#: ``(phase, logic, steps) -> steps``: a test driver's interposition point between the
#: algorithms' calls of a phase and the handling of their steps (fault injection); no
#: runtime sets it
StepHook = Callable[[int, Mapping[int, Algorithm], dict[int, Step]], dict[int, Step]]
#: ``(epoch, phase, agent, message)``: an observer of the negotiation (the viewer's
#: recorder). Called with a local agent's id and its message when it sends (a standing
#: agent's message in every phase the radio repeats it), and with ``agent=None`` and the
#: phase's radio plan, a tuple of ``(receiver, sender)`` id pairs (the deliveries that
#: happen if the sender speaks), when a phase's plan is drawn. It sees, never changes:
#: the schedule is the same with and without it.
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
    #: a shared medium: the senders of the context whose frame (or silence) of this phase
    #: is not known yet; the fates are drawn once it is empty (``None``: drawn)
    unknown: set[int] | None = None
    given_up: bool = False  # the phase timed out: what had not come is taken as absent
    #: of every in-range pair (aligned with ``heard``): its distance bin (airstats) and why
    #: the radio lost it (airstats' CAUSE_*; 0 where delivered)
    bins: NDArray[np.int64] | None = None
    cause: NDArray[np.int8] | None = None
    air: list[PhaseAir] | None = None  # a shared medium's air, queueing and bursts
    pidx: NDArray[np.int64] | None = None  # the pairs' indices in the epoch's (None: all)


@dataclass(frozen=True)
class _Standing:
    """A sender's standing frame: from ``phase`` on, in phase ``p`` it says
    ``cycle[(p - phase) % len(cycle)]`` (``None``: silent in that phase; a message that
    did not validate is ``(None,)``: it spoke, nothing reached an inbox)."""

    phase: int
    cycle: tuple[tuple[Received | None] | None, ...]
    clock: float  # the sender's causal clock when it declared
    arrival: float  # when the frame came in (the host clock)
    sizes: tuple[int, ...] = ()  # bytes of each cycle frame as if sent at ``phase`` (0: silent)
    mclock: float = 0.0  # the messaging part of ``clock``

    def at(self, phase: int) -> tuple[Received | None] | None:
        return self.cycle[(phase - self.phase) % len(self.cycle)]


class AgentHost:
    """The logic of the agents ``agent_ids`` with one algorithm, and their radio."""

    def __init__(self, spec: HostSpec, agent_ids: Iterable[int], radio: RadioModel, *,
                 run: str = "local", clock: Clock = time.perf_counter,
                 step_hook: StepHook | None = None,
                 cpu_meter: Clock = time.thread_time, trace: TraceHook | None = None) -> None:
        self.spec = spec  # validated when it was made: nothing here checks it again
        algo_cls = self.algo_cls = spec.algorithm
        self._logic = {a: algo_cls(a, spec.params, spec.seed) for a in sorted(agent_ids)}
        self._codec = MessageCodec(algo_cls.messages)
        self.radio = radio
        #: the fates depend on the frames on the air (a shared medium): a phase's plan waits
        #: until every frame (or silence) of the context is known, and silent agents say so
        self._medium = radio.needs_frames
        self.run, self.cell_km, self.max_phases = run, spec.cell_km, spec.max_phases
        self._clock = clock
        self._hook = step_hook
        self.trace = trace
        self.cpu_scale, self.hop_s = spec.cpu_scale, spec.hop
        self.phase_timeout_s = spec.phase_timeout_s
        self._meter = cpu_meter
        self.standing = spec.standing  # honour Step.standing (False: call every agent)
        self._stand: dict[int, _Standing] = {}  # sender -> its standing frame, this epoch
        self._local_stand: list[int] = []  # local agents that stand, in the order they declared
        self._last: dict[int, tuple[object, Received] | None] = {}  # what each sent last phase
        # per-phase bookkeeping that follows the work, not the swarm (see _standing_now,
        # _count_standing, _wanted_keys): caches rebuilt only when what they hold changes
        #: by phase parity, the standing senders that speak in such a phase (message,
        #: arrival, clock, messaging clock), and the senders whose standing frame came since
        #: the last phase
        self._said: tuple[dict[int, tuple[Received | None, float, float, float]], ...] = ({}, {})
        self._fresh: list[int] = []
        self._stand_sum: list[list[int]] = [[0, 0], [0, 0]]  # by phase parity: frames, bytes
        self._stand_new: list[int] = []  # local agents that stood up, not yet in the sums
        self._callers: list[int] | None = None  # active agents that do not stand
        self._keys_dirty = True
        self._packed: dict[tuple[type, object], object] = {}  # message -> body (bounded)
        self._vclock: dict[int, float] = {}  # each local agent's causal decision clock
        #: its messaging part: the emulated link delays (and timeouts) alone, no computation
        #: and no per-hop cost: what the decision deadline and the world's decision time
        #: follow, the same in every runtime
        self._mclock: dict[int, float] = {}
        self.deadline_s = spec.decision_deadline_s
        self.time_scale = spec.time_scale
        self.cpu_s = 0.0  # CPU time of every local agent's calls this epoch (unscaled)
        self._epoch = -1
        self._phase = 0
        self._active: list[int] = []
        self._views: list[EpochView] = []
        self._expect: dict[int, frozenset[int] | None] = {}
        self._commits: dict[int, Commit] = {}
        self._reported: set[int] = set()
        self.counters = HostCounters()
        #: what the radio did beyond the counts, this epoch (swarm.runtime.airstats)
        self.air = ChannelTally()
        self._bursts = BurstRuns()
        self._recorder = MediumRecorder.install(radio)
        self._pair_bin = np.zeros(0, dtype=np.int64)
        self._links = LinkTally()
        #: the trace's channel observer, if it has one: per delivered phase, its collisions
        #: by receiver and (a shared medium) its air and queueing (the viewer's recorder)
        self._channel_trace = getattr(trace, "channel", None)
        self._t0 = 0.0
        self._keys: dict[int, str] = {}
        self._pairs: tuple[NDArray[np.int64], NDArray[np.int64]] = (
            np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
        self._active_rows = np.zeros(0, dtype=np.int64)
        self._audible: set[int] = set()  # senders in range of some local agent this epoch
        self._context_rows = np.zeros(0, dtype=np.int64)  # and their rows
        self._counted: NDArray[np.bool_] | None = None  # pairs counted whatever their fate
        #: a shared medium: the agents of the context (_audible) on other hosts, and the
        #: bytes of each local agent's frame of the current phase
        self._remote: frozenset[int] = frozenset()
        self._sizes: dict[int, int] = {}
        self._on_air: set[int] = set()  # every agent on the air this epoch
        self._id_cap = 0  # the epoch's tables by agent id have this many rows (0: none)
        # phase -> sender -> (body, arrival time, sender's causal clock at the send, its
        # messaging part)
        self._buf: dict[int, dict[int, tuple[object, float, float, float]]] = {}
        self._own: dict[int, tuple[object, Received]] = {}  # what local agents sent this phase
        #: the frames the last start or step produced: (sender, body, clock, messaging clock,
        #: standing)
        self._mine: list[tuple[int, object, float, float, bool]] = []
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
    def decided(self) -> bool:
        """Every local online agent has committed (``not pending``, without the list)."""
        return len(self._commits) >= len(self._active)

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
        return self.decided and not any(
            self._expect.get(a) is None or self._expect.get(a) for a in self._active)

    def stands(self, sender: int) -> bool:
        """Whether ``sender``'s frame stands (this host has its standing frame) this epoch."""
        return sender in self._stand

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
        if self._recorder is not None:
            self._recorder.attach(self.radio)
        self._epoch, self._phase = epoch, 0
        self._views = sorted((v for v in views if v.me.id in self._logic), key=lambda v: v.me.id)
        self._active = [v.me.id for v in self._views]
        self._keys = {v.me.id: radio_key(self.run, cell_of(v.me.x, v.me.y, self.cell_km))
                      for v in self._views}
        act = np.array(self._active, dtype=np.int64)
        self._active_rows = self.radio.rows(act)
        aud = self.radio.audience(act)
        self._pairs = (aud.s_rows, aud.r_idx)
        self._counted = aud.counted
        self._pair_bin = distance_bins(self.radio, aud.s_rows, self._active_rows[aud.r_idx])
        self._links.begin(self.radio.ids[aud.s_rows], aud.r_idx, act)
        # the senders whose frames count here: in range (a disc), or every agent a shared
        # medium needs to know of to decide what the local agents hear
        self._audible = set(self.radio.ids[aud.context].tolist())
        self._context_rows = aud.context
        self._remote = (frozenset(self._audible.difference(self._active)) if self._medium
                        else frozenset())
        self._sizes = {}
        self._on_air = set(on_air.ids.tolist())
        top = int(on_air.ids.max()) + 1 if len(on_air.ids) else 0
        self._id_cap = top if top <= 8 * len(on_air.ids) + 4096 else 0  # 0: sparse ids
        self._expect = {}
        self._commits = {}
        self._reported = set()
        self.counters = HostCounters()
        self.air = ChannelTally()
        self._bursts = BurstRuns()
        self._plan = None
        self._dead = set()
        self._buf = {}
        self._own = {}
        self._mine = []
        self._stand = {}
        self._local_stand = []
        self._last = {}
        self._said = ({}, {})
        self._fresh = []
        self._stand_sum = [[0, 0], [0, 0]]
        self._stand_new = []
        self._callers = None
        self._keys_dirty = True
        self._vclock = dict.fromkeys(self._active, 0.0)
        self._mclock = dict.fromkeys(self._active, 0.0)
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

    def listen_cells(self) -> set[Cell] | None:
        """The radio cells the host must hear this epoch (``None``: every cell). For the
        disc, every cell within the largest radius of a local online agent; for a shared
        medium, the cells of the agents of the context (every agent within the medium's
        knowledge range of a local one: whatever they send can change what the local
        agents hear), or every cell when that is everyone on the air."""
        if not self._active:
            return set()
        radio = self.radio
        if not self._medium:
            reach = max(radio.listen_reach_km(), self.cell_km)
            return cells_around(self.positions, reach, self.cell_km)
        ctx = self._context_rows
        if len(ctx) == len(radio.ids):
            return None
        km = self.cell_km
        return {cell_of(x, y, km) for x, y in radio.xy[ctx].tolist()}

    def start(self) -> dict[str, list[bytes]]:
        """Phase 0 for the local online agents; returns the frames to publish by key."""
        self._t0 = self._clock()
        self._mine = []
        self._sizes = {}
        out: list[tuple[int, bytes]] = []
        ids = [v.me.id for v in self._views]
        calls = self._calls(ids, [partial(_epoch_start, v) for v in self._views])
        for a, (step, cpu) in zip(ids, calls, strict=True):
            self._tick(a, 0.0, cpu, step.wait_s)
            self._handle(a, step, out)
        self._plan_phase()
        return self._by_key(out)

    def mark_dead(self, agents: Iterable[int]) -> None:
        """These agents went offline with their host: nobody waits for them any more."""
        self._dead.update(agents)
        for said in self._said:
            for a in self._dead.intersection(said):
                del said[a]
        if self._plan is not None:
            self._plan.need -= self._dead
            if self._plan.unknown is not None:
                self._plan.unknown -= self._dead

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
            if f.standing is not None:
                self._take_standing(f, now)
                continue
            if f.phase < self._phase:
                c.frames_stale += 1
                continue
            if not self._admissible(f):
                continue
            if f.phase > self._phase:
                c.frames_early += 1
            # (a shared medium: a body of nil says the sender is silent in that phase)
            self._buf.setdefault(f.phase, {})[f.sender] = (f.body, now, f.clock, f.mclock)
            if plan is not None and f.phase == plan.phase:
                plan.need.discard(f.sender)
                if plan.unknown is not None:
                    plan.unknown.discard(f.sender)

    def hear_own(self) -> None:
        """Take the frames the last :meth:`start` or :meth:`step` produced as if they had
        come back over the transport (:meth:`receive` of the same batches: the same
        buffering and counts), without encoding or decoding anything: a driver whose
        transport does not bring a host's own frames back to it calls this instead."""
        mine, self._mine = self._mine, []
        if not mine:
            return
        c, audible, plan = self.counters, self._audible, self._plan
        now = self._clock()
        buf = self._buf.setdefault(self._phase, {})
        for sender, body, clock, mclock, standing in mine:
            if sender not in audible:  # a local agent is on the air: unheard, not rejected
                c.frames_unheard += 1
            elif not standing:  # (a standing frame is kept since its agent declared it)
                buf[sender] = (body, now, clock, mclock)
                if plan is not None and plan.phase == self._phase:
                    plan.need.discard(sender)

    def _admissible(self, f: Frame) -> bool:
        """A frame of this epoch some local agent can hear; the others are counted: a phase
        beyond the cap or a sender not on the air is rejected (no valid frame has either),
        a sender on the air but out of every local agent's range is unheard (benign)."""
        c = self.counters
        if f.phase >= self.max_phases:
            c.frames_rejected += 1
            return False
        if f.sender not in self._audible:
            if f.sender in self._on_air:
                c.frames_unheard += 1
            else:
                c.frames_rejected += 1
            return False
        return True

    def _take_standing(self, f: Frame, now: float) -> None:
        """Keep a standing frame for the rest of the epoch (the first one of its sender: a
        repeat, or this host's own frame coming back, changes nothing)."""
        c = self.counters
        if not self._admissible(f):
            return
        if f.sender in self._stand:
            return
        if f.phase > self._phase:
            c.frames_early += 1
        bodies = (f.body, *(f.standing or ()))
        cycle = tuple(None if b is None else (self._message(f.sender, b, None),)
                      for b in bodies)
        sizes = (tuple(0 if b is None else _frame_size(f.epoch, f.phase, f.sender, b, f.clock)
                       for b in bodies) if self._medium else ())
        self._stand[f.sender] = _Standing(f.phase, cycle, f.clock, now, sizes, f.mclock)
        self._fresh.append(f.sender)
        plan = self._plan
        if plan is not None and f.phase <= plan.phase:
            plan.need.discard(f.sender)
            if plan.unknown is not None:
                plan.unknown.discard(f.sender)

    def _standing_now(self, phase: int) -> dict[int, tuple[Received | None, float, float,
                                                          float]]:
        """The standing senders that speak in ``phase``: (message, arrival, clock, messaging
        clock). Cycles are at most two long, so this depends on the phase's parity and on
        which standing frames have begun by then: each sender is added once, when its
        frame's phase comes (never removed, but for a sender that died)."""
        fresh = self._fresh
        if fresh:
            stand, dead, keep = self._stand, self._dead, []
            for s in fresh:
                st = stand[s]
                if st.phase > phase:  # it begins later
                    keep.append(s)
                    continue
                if s in dead:
                    continue
                for q in (0, 1):
                    said = st.cycle[(q - st.phase) % len(st.cycle)]
                    if said is not None:
                        self._said[q][s] = (said[0], st.arrival, st.clock, st.mclock)
            self._fresh = keep
        return self._said[phase & 1]

    def ready_at(self) -> float | None:
        """When the current phase can be stepped: ``None`` while an expected frame is
        missing, else the clock time by which every frame has its emulated delay, times
        the time scale, behind it (in the past when ready now; at time scale 0 every frame
        is due as it arrives, its delay counting on the causal clock only)."""
        plan = self._plan
        if plan is None:
            return None
        if plan.unknown is not None:
            if plan.unknown:
                return None
            self._resolve()
        if plan.need:
            return None
        if not len(plan.delay) or self.time_scale == 0:
            return 0.0
        got = self._buf.get(plan.phase, {})
        stand = self._stand
        arrival = np.array([got[s][1] if s in got else
                            stand[s].arrival if s in stand and stand[s].phase <= plan.phase
                            else -np.inf for s in plan.send.tolist()])
        return float(np.max(arrival + self.time_scale * plan.delay, initial=0.0))

    def give_up(self) -> float | None:
        """The driver's phase timeout: what has not come by now is taken as absent (for a
        shared medium, a sender of the context not heard from is taken as silent). Returns
        :meth:`ready_at` of what did come: the frames that arrived are still waited out to
        their emulated delay, then :meth:`step` runs with ``timed_out`` (``None``: no phase
        to give up)."""
        plan = self._plan
        if plan is None:
            return None
        if plan.unknown is not None:
            self._resolve()
        plan.need = set()
        plan.given_up = True
        return self.ready_at()

    def step(self, *, timed_out: bool = False) -> dict[str, list[bytes]]:
        """Deliver the current phase's frames and run the next phase; returns the frames
        to publish by key (empty once capped).

        ``timed_out``: the driver gave up waiting for the phase (counted); a frame whose
        emulated delay (times the time scale) is not over by then is withheld from that
        receiver (counted as late). Otherwise every frame is due (the driver waited for
        :meth:`ready_at`, or keeps no time at all, as the lockstep driver).

        Before the calls, an agent that has not committed and whose messaging clock would
        pass the decision deadline with this phase's inbox commits at the deadline
        (:meth:`_cut`) and is then called as a committed agent.
        """
        plan = self._plan
        if plan is None or self.capped:
            return {}
        if plan.unknown is not None:  # a lockstep driver, or the timeout: draw it now
            self._resolve()
        c = self.counters
        timed_out = timed_out or plan.given_up
        if timed_out:
            c.phase_timeouts += 1
        got = self._buf.pop(plan.phase, {})
        if self._medium:  # the silences of the phase: nothing to deliver
            got = {s: v for s, v in got.items() if v[0] is not None}
        # standing senders speak in this phase without a frame of it: their message, the
        # time their frame came in and their clock then
        said = self._standing_now(plan.phase) if self._stand else {}
        own, self._own = self._own, {}
        inbox: dict[int, list[Received]] = {}
        reach: dict[int, float] = {}  # receiver -> latest (send clock + link delay) it consumed
        floor: dict[int, float] = {}  # receiver -> its clock after waiting out the timeout
        mreach: dict[int, float] = {}  # the same on the messaging clock
        if timed_out and len(plan.recv):
            # a receiver that waited for a frame that never came (or came too late) waited
            # the whole timeout: that wait is on its causal chain
            have = [*got, *said]
            missing = ~np.isin(plan.send, np.fromiter(have, dtype=np.int64, count=len(have)))
            for ri in np.unique(plan.recv[missing]).tolist():
                self._wait_out(self._active[ri], floor, mreach)
        if got or said:
            spoke_ids = np.fromiter([*got, *said], dtype=np.int64, count=len(got) + len(said))
            member = self._member(spoke_ids)
            if len(plan.heard):
                # radio deliveries and drops of the senders that spoke, before the expect filter
                heard = member(plan.heard)
                n_heard = int(np.count_nonzero(heard))
                n_lost = int(np.count_nonzero(heard & plan.lost)) if n_heard else 0
                c.frames_delivered += n_heard - n_lost
                c.frames_dropped += n_lost
                count_causes(c, self.air, plan, heard)
                hit = self._links.phase(plan.pidx, heard, plan.lost, plan.bins, plan.cause)
                if self._channel_trace is not None:
                    seen: dict[str, Any] = {"collisions": hit}
                    for pa in plan.air or ():
                        seen |= pa.said()
                    self._channel_trace(self._epoch, plan.phase, seen)
            for pa in plan.air or ():
                pa.tally(self.air, self._bursts)
            if len(plan.recv):
                spoke = member(plan.send)
                if timed_out and len(plan.delay):
                    now = self._clock()
                    arrived = np.array([got[s][1] if s in got else
                                        said[s][1] if s in said else 0.0
                                        for s in plan.send.tolist()])
                    late = spoke & (arrived + self.time_scale * plan.delay > now + 1e-9)
                    c.frames_late += int(late.sum())
                    spoke &= ~late
                    for ri in np.unique(plan.recv[late]).tolist():
                        self._wait_out(self._active[ri], floor, mreach)
                recv, send = plan.recv[spoke], plan.send[spoke]
                delay = plan.delay[spoke] if len(plan.delay) else 0.0
                link = delay + self.hop_s
                senders = self._unique(send)
                msgs = {s: said[s][0] if s in said else self._message(s, got[s][0], own.get(s))
                        for s in senders}
                # deliveries are sorted by receiver, then sender: one slice per receiver
                cut = np.flatnonzero(np.diff(recv)) + 1
                starts = np.concatenate(([0], cut)).tolist() if len(recv) else []
                ends = [*cut.tolist(), len(recv)] if len(recv) else []
                send_l = send.tolist()
                recv_l = recv.tolist()
                active = self._active
                # each sender's clock once, spread over its deliveries
                sent = [said[x] if x in said else got[x] for x in senders]
                arrive = self._spread(senders, [x[2] for x in sent], send) + link
                latest = np.maximum.reduceat(arrive, starts).tolist() if starts else []
                mclocks = self._spread(senders, [x[3] for x in sent], send)
                mlatest = (np.maximum.reduceat(mclocks + delay, starts).tolist()
                           if starts else [])
                clean = None not in msgs.values()
                get = msgs.__getitem__
                n_box = 0
                for a, b, t, m in zip(starts, ends, latest, mlatest, strict=True):
                    box = (list(map(get, send_l[a:b])) if clean else
                           [x for x in map(get, send_l[a:b]) if x is not None])
                    r = active[recv_l[a]]
                    inbox[r] = box  # type: ignore[assignment]
                    reach[r] = t
                    mreach[r] = max(m, mreach.get(r, 0.0))
                    n_box += len(box)
                c.deliveries += n_box
        self._phase += 1
        self._mine = []
        self._sizes = {}
        out: list[tuple[int, bytes]] = []
        callers = self._callers
        if callers is None:
            stand = self._stand
            callers = self._callers = [a for a in self._active if a not in stand]
        if self.deadline_s is not None and mreach:
            mclk, commits, deadline = self._mclock, self._commits, self.deadline_s
            for a in callers:
                if a not in commits and max(mclk[a], mreach.get(a, 0.0)) > deadline:
                    self._cut(a)
        calls = self._calls(callers, [partial(_phase, inbox.get(a, _NONE)) for a in callers])
        steps = {a: st for a, (st, _cpu) in zip(callers, calls, strict=True)}
        if self._hook is not None:
            steps = self._hook(self._phase, self._logic, steps)
        for a, (_st, cpu) in zip(callers, calls, strict=True):
            self._tick(a, max(reach.get(a, 0.0), floor.get(a, 0.0)), cpu, steps[a].wait_s,
                       mreach.get(a, 0.0))
            self._handle(a, steps[a], out)
        if self._local_stand:
            self._count_standing()
        if self.capped:
            c.phase_timeouts += self.force_commit_pending()
            self._plan = None
            self._mine = []  # (never published)
            return {}
        self._plan_phase()
        return self._by_key(out)

    def outcome(self) -> EpochOutcome:
        """The epoch as this host saw it: its commits, counters, phases and CPU time."""
        commits = dict(self._commits)
        wall = max((c.wall_s for c in commits.values()), default=0.0)
        return EpochOutcome(commits, self.counters, self._phase, wall, cpu_s=self.cpu_s,
                            figures=self.figures(), channel=self.channel())

    def channel(self) -> ChannelTally:
        """This epoch's channel tally (the links' open burst runs closed into it, and its
        links and collisions)."""
        self.air.add_bursts(self._bursts.close_all())
        self.air.links, self.air.collisions = self._links.epoch()
        return self.air

    def force_commit_pending(self) -> int:
        """Agents still undecided when the epoch is given up stay; returns how many."""
        n = 0
        for a in self.pending:
            self._commits[a] = Commit(Action.stay(), self._clock() - self._t0, self._phase,
                                      int(getattr(self._logic[a], "rounds", 0)),
                                      self._vclock.get(a, 0.0), self._mclock.get(a, 0.0))
            n += 1
        return n

    def _wait_out(self, agent: int, floor: dict[int, float], mreach: dict[int, float]) -> None:
        """``agent`` waited the whole phase timeout: that wait is on both its clocks."""
        floor[agent] = self._vclock[agent] + self.phase_timeout_s
        mreach[agent] = max(mreach.get(agent, 0.0),
                            self._mclock[agent] + self.phase_timeout_s)

    def _cut(self, agent: int) -> None:
        """The decision deadline: ``agent``'s messaging clock passes it with what it is
        about to consume. It commits, at the deadline, what its algorithm commits when its
        time runs out (:meth:`Algorithm.on_deadline`: what it would commit at its round
        cap; stay if the algorithm does not say), on what it knew before this phase."""
        deadline = self.deadline_s
        assert deadline is not None
        logic = self._logic[agent]
        act = self._deadline_action(agent, logic)
        self.counters.deadline_cuts += 1
        self._commits[agent] = Commit(act, self._clock() - self._t0, self._phase,
                                      int(getattr(logic, "rounds", 0)),
                                      max(self._vclock[agent], deadline), deadline)

    def _deadline_action(self, agent: int, logic: Algorithm) -> Action:
        """:meth:`Algorithm.on_deadline`, guarded like every call (an exception is an agent
        error, and the agent stays)."""
        try:
            act = logic.on_deadline()
        except Exception:
            self.counters.agent_errors += 1
            log.exception("agent %d (%s) raised in on_deadline in epoch %d phase %d", agent,
                          self.algo_cls.name, self._epoch, self._phase)
            act = None
        return act if isinstance(act, Action) else Action.stay()

    # ---------------------------------------------------------------- internals
    def _count_standing(self) -> None:
        """Count what the radio transmits for the local standing agents in this phase
        (their frames do not cross the transport again): sums by phase parity, so the
        cost does not grow with the agents that stand."""
        phase, sums = self._phase, self._stand_sum
        keep = []
        for a in self._stand_new:  # stood up in an earlier phase: into the sums
            st = self._stand[a]
            if st.phase == phase:  # in this very phase: counted when it was sent
                keep.append(a)
                continue
            for q in (0, 1):
                said = st.cycle[(q - st.phase) % len(st.cycle)]
                if said is not None:
                    k = (q - st.phase) % len(st.cycle)
                    sums[q][0] += 1
                    sums[q][1] += st.sizes[k] - _uint_size(st.phase)
        self._stand_new = keep
        n, base = sums[phase & 1]
        self.counters.frames_sent += n
        self.counters.bytes_sent += base + n * _uint_size(phase)
        if self.trace is not None:  # what the radio repeats, as if the agents said it again
            for a in self._local_stand:
                st = self._stand[a]
                said = st.at(phase)
                if st.phase < phase and said is not None and said[0] is not None:
                    self.trace(self._epoch, phase, a, said[0].msg)

    def _plan_phase(self) -> None:
        """Draw the fate of every in-range pair for the frames of the current phase,
        keep the deliveries to receivers that wait for the sender, and the senders still
        to hear from. A shared medium's fates depend on every frame of the phase in the
        context: they are drawn (:meth:`_resolve`) once the last of those is known."""
        phase = self._phase
        if self._medium:
            empty = np.zeros(0, dtype=np.int64)
            got, stand, dead = self._buf.get(phase, {}), self._stand, self._dead
            unknown = {s for s in self._remote if s not in got and s not in dead
                       and not (s in stand and stand[s].phase <= phase)}
            self._plan = _Plan(phase, empty, empty, np.zeros(0), set(), empty,
                               np.zeros(0, dtype=bool), unknown)
            if not unknown:
                self._resolve()
            return
        s_rows, r_idx = self._pairs
        radio = self.radio
        s_ids = radio.ids[s_rows]
        delay = np.zeros(0)
        if len(s_rows):
            fate = radio.fate(phase, s_rows, self._active_rows[r_idx])
            lost = fate.lost
            sel = ~lost & self._wanted(r_idx, s_ids)
            recv, send = r_idx[sel], s_ids[sel]
            order = np.lexsort((send, recv))  # by receiver, then by sender: sorted inboxes
            recv, send = recv[order], send[order]
            if fate.delay_s is not None and len(send):
                delay = fate.delay_s[sel][order]
        else:
            lost = np.zeros(0, dtype=bool)
            recv = send = np.zeros(0, dtype=np.int64)
        self._plan = _Plan(phase, recv, send, delay, self._need(phase, send), s_ids, lost,
                           bins=self._pair_bin, cause=None)
        self._trace_plan(recv, send)

    def _need(self, phase: int, send: NDArray[np.int64]) -> set[int]:
        """The senders of planned deliveries whose frame of ``phase`` is still to come."""
        got = self._buf.get(phase, {})
        need = set(send.tolist()) - self._dead - set(got)
        stand = self._stand
        if stand and need:
            need = {s for s in need if s not in stand or stand[s].phase > phase}
        return need

    def _trace_plan(self, recv: NDArray[np.int64], send: NDArray[np.int64]) -> None:
        if self.trace is not None:
            act = self._active
            self.trace(self._epoch, self._phase, None,
                       tuple((act[r], s) for r, s in zip(recv.tolist(), send.tolist(), strict=True)))

    def _resolve(self) -> None:
        """A shared medium's plan of the current phase, once every frame of the context is
        known (or the phase was given up: a sender not heard from is taken as silent): the
        medium decides every pair whose sender speaks, then as for the disc."""
        plan = self._plan
        assert plan is not None and plan.unknown is not None
        plan.unknown = None
        phase, radio = plan.phase, self.radio
        frames = self._phase_frames(phase)
        s_rows, r_idx = self._pairs
        speaks = np.zeros(len(radio.ids), dtype=bool)
        speaks[frames.rows] = True
        keep = speaks[s_rows]
        counted = self._counted[keep] if self._counted is not None else None
        s_rows, r_idx = s_rows[keep], r_idx[keep]
        pidx = np.flatnonzero(keep)  # the pairs' indices among the epoch's
        s_ids = radio.ids[s_rows]
        wanted = self._wanted(r_idx, s_ids)
        if counted is not None:  # the medium decides only the pairs that matter here
            ask = wanted | counted
            s_rows, r_idx, s_ids, wanted = s_rows[ask], r_idx[ask], s_ids[ask], wanted[ask]
            pidx = pidx[ask]
        fate = radio.fate(phase, s_rows, self._active_rows[r_idx], frames)
        lost = fate.lost
        bins = self._pair_bin[pidx]
        cause, air = medium_causes(self._recorder, phase, s_ids,
                                   radio.ids[self._active_rows[r_idx]], lost)
        sel = ~lost & wanted
        recv, send = r_idx[sel], s_ids[sel]
        order = np.lexsort((send, recv))
        recv, send = recv[order], send[order]
        delay = (fate.delay_s[sel][order] if fate.delay_s is not None and len(send)
                 else np.zeros(0))
        if fate.counted is not None:
            s_ids, lost = s_ids[fate.counted], lost[fate.counted]
            bins, cause = bins[fate.counted], cause[fate.counted]
            pidx = pidx[fate.counted]
        plan.recv, plan.send, plan.delay, plan.heard, plan.lost = recv, send, delay, s_ids, lost
        plan.bins, plan.cause, plan.air, plan.pidx = bins, cause, air, pidx
        plan.need = self._need(phase, send)
        self._trace_plan(recv, send)

    def _phase_frames(self, phase: int) -> PhaseFrames:
        """Every frame of ``phase`` on the air in the context, as far as this host knows:
        the local agents' (just sent), the standing ones, and the frames that came in;
        the senders, by row, and each frame's bytes as ``bytes_sent`` counts it."""
        senders: list[int] = []
        sizes: list[int] = []
        epoch, got, stand, dead = self._epoch, self._buf.get(phase, {}), self._stand, self._dead
        local = self._sizes
        for s in self._audible:
            if s in dead:
                continue
            st = stand.get(s)
            if st is not None and st.phase <= phase:
                k = (phase - st.phase) % len(st.cycle)
                if st.cycle[k] is None:
                    continue
                n = st.sizes[k] - _uint_size(st.phase) + _uint_size(phase)
            elif s in local:
                n = local[s]
            elif s in got and got[s][0] is not None and s not in self._logic:
                body, _t, clock, _m = got[s]
                n = _frame_size(epoch, phase, s, body, clock)
            else:
                continue
            senders.append(s)
            sizes.append(n)
        ids = np.array(senders, dtype=np.int64)
        return PhaseFrames(self.radio.rows(ids), np.array(sizes, dtype=np.int64))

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
        c = self._keys_cache
        if c is not None and not self._keys_dirty:
            return c[2], c[3]
        objs = tuple(self._expect.get(a) for a in self._active)
        if (c is not None and c[0] == self._active and len(c[1]) == len(objs)
                and all(x is y for x, y in zip(c[1], objs, strict=True))):
            self._keys_dirty = False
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
        self._keys_dirty = False
        return flat, mask

    # the phase's bookkeeping by agent id: a table indexed by id where the epoch's ids are
    # dense enough (they are 0..n-1 in every shipped scenario), numpy's set routines else
    def _member(self, ids: NDArray[np.int64]) -> Callable[[NDArray[np.int64]], NDArray[np.bool_]]:
        """``f(values)``: which of ``values`` (ids on the air) are among ``ids``."""
        cap = self._id_cap
        if not cap:
            return lambda values: np.isin(values, ids)
        table = np.zeros(cap, dtype=bool)
        table[ids] = True
        return lambda values: table[values]

    def _unique(self, ids: NDArray[np.int64]) -> list[int]:
        """The distinct ``ids`` (on the air), ascending."""
        cap = self._id_cap
        if not cap:
            return np.unique(ids).tolist()
        table = np.zeros(cap, dtype=bool)
        table[ids] = True
        return np.flatnonzero(table).tolist()

    def _spread(self, keys: list[int], values: list[float],
                ids: NDArray[np.int64]) -> NDArray[np.float64]:
        """``values[keys.index(i)]`` for each of ``ids`` (every one among ``keys``, which
        are distinct and ascending)."""
        cap = self._id_cap
        if not cap:
            return np.asarray(values, dtype=np.float64)[np.searchsorted(keys, ids)]
        table = np.zeros(cap, dtype=np.float64)
        table[keys] = values
        return table[ids]

    def _calls(self, agents: Sequence[int],
               fns: Sequence[Callable[[Algorithm], Step]]) -> list[tuple[Step, float]]:
        """Each agent's step (``fns[k]`` called with the logic of ``agents[k]``) and the CPU
        time (the calling thread's) it took. The meter is read once between two calls, so
        a call's time runs from the read before it to the read after it (a thread's CPU
        clock is a system call: one read per call, not two)."""
        meter, logic, commits = self._meter, self._logic, self._commits
        self.counters.agent_calls += len(agents)
        out: list[tuple[Step, float]] = []
        t0 = meter()
        for agent, fn in zip(agents, fns, strict=True):
            try:
                step = fn(logic[agent])
            except Exception:
                self.counters.agent_errors += 1
                log.exception("agent %d (%s) raised in epoch %d phase %d", agent,
                              self.algo_cls.name, self._epoch, self._phase)
                step = Step(commit=Action.stay() if agent not in commits else None)
            t1 = meter()
            out.append((step, max(t1 - t0, 0.0)))
            t0 = t1
        self.cpu_s += sum(cpu for _, cpu in out)
        return out

    def _tick(self, agent: int, reach: float, cpu: float, wait: float = 0.0,
              mreach: float = 0.0) -> None:
        """Lamport-style: the agent's clock after a call is the later of its own clock and
        the latest consumed frame's send clock + link delay, plus its own computation (CPU
        time, scaled, and the time it waited on an external service, ``Step.wait_s``). Its
        messaging clock is the later of its own and the latest consumed frame's messaging
        clock + emulated link delay (``mreach``): no computation, no per-hop cost."""
        clk = self._vclock
        clk[agent] = (max(clk.get(agent, 0.0), reach) + cpu * self.cpu_scale
                      + max(float(wait), 0.0))
        mclk = self._mclock
        mclk[agent] = max(mclk.get(agent, 0.0), mreach)

    def _handle(self, agent: int, step: Step, out: list[tuple[int, bytes]]) -> None:
        if self._expect.get(agent, _NOBODY) is not step.expect:
            self._keys_dirty = True
        self._expect[agent] = step.expect
        if step.commit is not None and agent not in self._commits:
            rounds = getattr(self._logic[agent], "rounds", 0)
            self._commits[agent] = Commit(step.commit, self._clock() - self._t0, self._phase,
                                          int(rounds), self._vclock[agent],
                                          self._mclock[agent])
        sent: tuple[object, Received] | None = None
        if step.send is not None:
            try:
                sent = (self._pack(step.send), Received(agent, step.send))
            except MessageError:
                self.counters.agent_errors += 1
                log.error("agent %d sent an undeclared message %r", agent, step.send)
                if self._medium:
                    self._silent(agent, out)
                return
        if step.standing and self.standing and self._stand_local(agent, step.standing, sent,
                                                                 out):
            return
        if (self.standing and sent is None and step.expect is not None and not step.expect
                and agent in self._commits):
            # decided, silent and deaf: it stays silent (what it says can depend on nothing
            # it hears), so it is not called again this epoch, in every runtime; a shared
            # medium's hosts learn it from one frame instead of one a phase (on any other
            # radio nothing crosses: a silence is nobody's to wait for), and a networked
            # host whose agents are all so steps no more
            self._stand_local(agent, 1, None, out)
            return
        last = self._last
        if self.standing:
            last[agent] = sent
        if sent is not None:
            clock, mclock = self._vclock[agent], self._mclock[agent]
            data = encode_frame(Frame(self._epoch, self._phase, agent, sent[0], clock, None,
                                      mclock))
            # the radio's bytes: the frame without its messaging clock (MESSAGE_CLOCK_BYTES)
            n = len(data) - (MESSAGE_CLOCK_BYTES if mclock != clock else 0)
            self._own[agent] = sent
            if self.trace is not None:
                self.trace(self._epoch, self._phase, agent, step.send)
            self.counters.frames_sent += 1
            self.counters.bytes_sent += n
            self.counters.frames_wire += 1
            self._sizes[agent] = n
            out.append((agent, data))
            self._mine.append((agent, sent[0], clock, mclock, False))
        elif self._medium:
            self._silent(agent, out)

    def _silent(self, agent: int, out: list[tuple[int, bytes]]) -> None:
        """A shared medium: tell the context's hosts that ``agent`` is silent in this phase
        (a frame with a nil body; nothing goes on the air, so the radio counts nothing)."""
        self.counters.frames_wire += 1
        out.append((agent, encode_frame(Frame(self._epoch, self._phase, agent, None,
                                              self._vclock[agent], None,
                                              self._mclock[agent]))))

    def _pack(self, msg: object) -> object:
        """The validated body of a message; the same message (type and fields) is checked
        and packed once per host (agents repeat theirs: proposals, S = 1, claims)."""
        try:
            key = (type(msg), msg)
            body = self._packed.get(key)
        except TypeError:  # an unhashable message: no memo
            return self._codec.pack(msg)
        if body is None:
            body = self._codec.pack(msg)
            if len(self._packed) >= _PACKED_MAX:
                self._packed.clear()
            self._packed[key] = body
        return body

    def _stand_local(self, agent: int, period: int, sent: tuple[object, Received] | None,
                     out: list[tuple[int, bytes]]) -> bool:
        """A local agent declared its message stands: keep it, send it once (marked).
        False (an agent error, the step taken as an ordinary one) for a bad period."""
        if period not in range(1, MAX_STANDING_PERIOD + 1) or type(period) is not int:
            self.counters.agent_errors += 1
            log.error("agent %d declared a standing period of %r (valid: 1 to %d)", agent,
                      period, MAX_STANDING_PERIOD)
            return False
        cycle = [sent] if period == 1 else [sent, self._last.get(agent)]
        epoch, phase, clock = self._epoch, self._phase, self._vclock[agent]
        mclock = self._mclock[agent]
        sizes = tuple(0 if x is None else len(encode_frame(Frame(epoch, phase, agent, x[0],
                                                                 clock)))
                      for x in cycle)
        self._stand[agent] = _Standing(phase, tuple(None if x is None else (x[1],)
                                                    for x in cycle),
                                       clock, self._clock(), sizes, mclock)
        self._local_stand.append(agent)
        self._stand_new.append(agent)
        self._fresh.append(agent)
        self._callers = None
        self._keys_dirty = True
        self._expect[agent] = _NOBODY  # it ignores its inbox from here on
        if sent is not None:
            if self.trace is not None:
                self.trace(epoch, phase, agent, sent[1].msg)
            self.counters.frames_sent += 1
            self.counters.bytes_sent += sizes[0]
        if self._medium or any(x is not None for x in cycle):  # (a medium: even a silence)
            data = encode_frame(Frame(epoch, phase, agent, None if sent is None else sent[0],
                                      clock, tuple(None if x is None else x[0]
                                                   for x in cycle[1:]), mclock))
            self.counters.frames_wire += 1
            out.append((agent, data))
            self._mine.append((agent, None, clock, mclock, True))
        return True

    def _by_key(self, out: list[tuple[int, bytes]]) -> dict[str, list[bytes]]:
        by: dict[str, list[bytes]] = {}
        for agent, data in out:
            by.setdefault(self._keys[agent], []).append(data)
        return by


def _frame_size(epoch: int, phase: int, sender: int, body: object, clock: float) -> int:
    """The bytes ``bytes_sent`` counts for a frame of ``phase`` with ``body``."""
    return len(encode_frame(Frame(epoch, phase, sender, body, clock)))


def _uint_size(v: int) -> int:
    """Bytes of a non-negative int in msgpack (a frame header's phase)."""
    return 1 if v < 128 else 2 if v < 256 else 3 if v < 65536 else 5 if v < 2**32 else 9


def _epoch_start(view: EpochView, logic: Algorithm) -> Step:
    return logic.on_epoch_start(view)


def _phase(inbox: Sequence[Received], logic: Algorithm) -> Step:
    return logic.on_phase(inbox)


def batches(out: Mapping[str, list[bytes]]) -> list[tuple[str, bytes]]:
    """One batch per key, in key order: what a driver publishes."""
    return [(k, encode_batch(v)) for k, v in sorted(out.items())]


# ------------------------------------------------------------ the one factory
def make_host(spec: HostSpec, agent_ids: Iterable[int], transport: Transport | None = None, *,
              run: str = "local", clock: Clock = time.perf_counter,
              on_batch: FrameHandler | None = None, step_hook: StepHook | None = None,
              hear_everyone: bool | None = None,
              trace: TraceHook | None = None) -> tuple[AgentHost, CellListener | None]:
    """The host of ``agent_ids`` and, given a transport, the cell listener that feeds it
    (``on_batch``, default :meth:`AgentHost.receive`). The one place where a method's
    global knowledge becomes "hear everyone", for the radio's range rule and for the
    cells listened to (``hear_everyone`` overrides it: a test driver's choice)."""
    everyone = spec.global_knowledge if hear_everyone is None else hear_everyone
    host = AgentHost(spec, agent_ids, make_radio(spec.radio, spec.seed, global_range=everyone),
                     run=run, clock=clock, step_hook=step_hook, trace=trace)
    if transport is None:
        return host, None
    cells = CellListener(transport, run, spec.cell_km,
                         on_batch if on_batch is not None else lambda _k, d: host.receive(d),
                         everything=everyone)
    return host, cells


# ------------------------------------------------------------ the one lockstep driver
#: ``(host, out)``: the frames one phase produced (``out`` by cell key, after
#: :meth:`AgentHost.start` and after every :meth:`AgentHost.step`), seen before they are
#: delivered; the last call of an epoch (no agent pending, or the cap reached) is never
#: delivered
PhaseObserver = Callable[[AgentHost, Mapping[str, list[bytes]]], None]


def lockstep_epoch(host: AgentHost, epoch: int, on_air: OnAir, views: Sequence[EpochView],
                   deliver: Callable[[Mapping[str, list[bytes]]], None], *,
                   on_phase: PhaseObserver | None = None) -> EpochOutcome:
    """One epoch with phases as barriers: every frame a phase produced is handed to
    ``deliver`` (which must bring each back to the host that hears it) before the next
    phase is stepped, until every local agent has committed or the cap is reached."""
    host.begin_epoch(epoch, on_air, views)
    out = host.start()
    while True:
        if on_phase is not None:
            on_phase(host, out)
        if host.decided or host.capped:
            return host.outcome()
        deliver(out)
        out = host.step()
