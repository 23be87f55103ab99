"""Networked runtimes: the world and agent hosts exchanging frames over Zenoh.

:class:`NetRuntime` is the world's side (it lives in the process that owns the
:class:`~swarm.world.World`); :class:`HostNode` runs a shard of agents (an
:class:`~swarm.runtime.host.AgentHost`) in the same process or in a spawned one
(:func:`host_process_main`), or on another machine (``swarm host --connect``).

No phase is a barrier across hosts. A host advances its agents from phase ``p``
to ``p + 1`` as soon as every local agent has the frames it will receive: from
the senders in its ``expect`` set (every on-air agent in range at the beacon
phase) that the radio model lets through (computed from the true positions the
world sent at the epoch start, so the wait is exact), each after its emulated
latency + jitter, or when the per-phase timeout fires (counted). Frames of a
later phase or epoch are buffered. Hosts keep stepping (committed agents keep
answering) until the world announces the epoch's end.

Radio frames go out as one batch per host, cell and phase on
``swarm/<run>/radio/<cx>/<cy>``; a host subscribes to the cells within the
largest radius of its agents and moves these subscriptions at each epoch start
(before ``go``, so no frame of the epoch is published before they are in place).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing as mp
import signal
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm.agent.actions import Action
from swarm.agent.algorithm import Knowledge
from swarm.agent.messages import MessageError
from swarm.agent.registry import make_params
from swarm.agent.views import EpochView
from swarm.algorithms import get_algorithm
from swarm.children import stop_resource_tracker
from swarm.radio import RadioConfig, RadioModel
from swarm.radio.cells import cell_of, cells_around, radio_key
from swarm.runtime.backplane import (
    BackplaneError,
    CommitRecord,
    EpochStart,
    HostConfig,
    commits_from_wire,
    commits_to_wire,
    ctl_key,
    host_token_key,
    small_from_wire,
    small_to_wire,
    world_token_key,
)
from swarm.runtime.base import EpochOutcome, OnAir, Runtime
from swarm.runtime.host import AgentHost, Commit, HostCounters, Outgoing
from transport.base import Subscription, Transport
from transport.frame import decode_batch, encode_batch
from transport.zenoh_transport import ZenohConfig, ZenohTransport, free_tcp_endpoint

log = logging.getLogger(__name__)

Cell = tuple[int, int]


@dataclass
class _PhaseWait:
    """What the host still waits for in its current phase."""

    need: set[int] = field(default_factory=set)
    delay: dict[int, float] = field(default_factory=dict)  # sender -> longest radio delay
    started: float = 0.0
    timer: asyncio.TimerHandle | None = None
    ready_timer: asyncio.TimerHandle | asyncio.Handle | None = None


class HostNode:
    """An agent host on the network: receives its config and epochs on the backplane."""

    def __init__(self, transport: Transport, loop: asyncio.AbstractEventLoop, run: str,
                 name: str) -> None:
        self.t, self.loop, self.run, self.name = transport, loop, run, name
        self.stopped = asyncio.Event()
        self.host: AgentHost | None = None
        self.cfg: HostConfig | None = None
        self.cell_km = 1.0
        self.global_range = False
        self._cells: dict[Cell, Subscription] = {}
        self._subs: list[Subscription] = []
        self.epoch = -1
        self.running = False  # between go and end
        self.views: tuple[EpochView, ...] = ()
        self.dead: set[int] = set()
        self._buf: dict[tuple[int, int], dict[int, Any]] = {}
        self._rt: dict[tuple[int, int], dict[int, float]] = {}
        self._wait = _PhaseWait()
        self._sent_commits: set[int] = set()
        self._keys: dict[int, str] = {}
        self.phase_timeouts = 0
        self.late_frames = 0
        self.early_frames = 0  # frames of a later phase or epoch, buffered
        self.idle_phases_skipped = 0
        self.transport_invalid = 0
        sub = self.t.subscribe
        self._subs += [
            sub(ctl_key(run, "config", name), self._on_config),
            sub(ctl_key(run, "start", name), self._on_start),
            sub(ctl_key(run, "go"), self._on_go),
            sub(ctl_key(run, "end"), self._on_end),
            sub(ctl_key(run, "dead"), self._on_dead),
            sub(ctl_key(run, "stop"), lambda _k, _d: self.stopped.set()),
            sub(ctl_key(run, "ping", name), self._on_ping),
        ]
        self._subs.append(self.t.subscribe_liveliness(world_token_key(run), self._on_world))
        # the token comes last: once the world sees it, the subscriptions above exist
        self._token = self.t.declare_token(host_token_key(run, name))

    # ------------------------------------------------------------ control
    def _send(self, what: str, data: bytes) -> None:
        self.t.publish(ctl_key(self.run, what), data)

    def _on_world(self, _key: str, alive: bool) -> None:
        if not alive:
            log.warning("host %s: the world went away; stopping", self.name)
            self.stopped.set()

    def _on_ping(self, _key: str, data: bytes) -> None:
        self.t.publish(ctl_key(self.run, "pong", self.name), data)

    def _on_config(self, _key: str, data: bytes) -> None:
        try:
            cfg = HostConfig.from_wire(data)
            algo = get_algorithm(cfg.algorithm)
            params = make_params(algo, cfg.params)
            radio = RadioConfig.model_validate(cfg.radio)
        except Exception as err:  # a bad config is the world's bug: say so, do not die
            log.error("host %s: bad config: %s", self.name, err)
            return
        self.cfg = cfg
        self.cell_km = cfg.cell_km
        self.global_range = algo.knowledge == Knowledge.GLOBAL
        self.host = AgentHost(algo, params, cfg.seed, cfg.agents,
                              RadioModel(radio, cfg.seed, global_range=self.global_range))
        self._send("ready", small_to_wire(self.name, -1))

    def _on_start(self, _key: str, data: bytes) -> None:
        if self.host is None:
            return
        try:
            st = EpochStart.from_wire(data)
        except BackplaneError as err:
            self.transport_invalid += 1
            log.error("host %s: %s", self.name, err)
            return
        self._finish_epoch()
        self.epoch, self.views, self.dead = st.epoch, st.views, set()
        self.host.radio.begin_epoch(st.epoch, st.ids, st.xy, st.radius)
        self.host.epoch, self.host.phase = st.epoch, 0
        self.host.active = []
        # drop buffers of earlier epochs (frames of this one may already be in)
        for k in [k for k in self._buf if k[0] < st.epoch]:
            self._buf.pop(k, None)
            self._rt.pop(k, None)
        mine = np.array([[v.me.x, v.me.y] for v in st.views]).reshape(-1, 2)
        self._keys = {v.me.id: radio_key(self.run, cell_of(v.me.x, v.me.y, self.cell_km))
                      for v in st.views}
        self._move_cells(mine)
        self._send("ready", small_to_wire(self.name, st.epoch))

    def _move_cells(self, xy: np.ndarray) -> None:
        if self.global_range:
            want = {(-1, -1)} if len(xy) else set()
        else:
            want = cells_around(xy, self.cell_km, self.cell_km)
        for c in [c for c in self._cells if c not in want]:
            self._cells.pop(c).close()
        for c in sorted(want - set(self._cells)):
            key = (f"swarm/{self.run}/radio/**" if self.global_range
                   else radio_key(self.run, c))
            self._cells[c] = self.t.subscribe(key, self._on_radio)

    def _on_go(self, _key: str, data: bytes) -> None:
        try:
            (epoch,) = small_from_wire(data, 1)
        except BackplaneError:
            self.transport_invalid += 1
            return
        host = self.host
        if host is None or epoch != self.epoch or self.running:
            return
        self.running = True
        self._sent_commits = set()
        self.phase_timeouts = self.late_frames = self.early_frames = 0
        out = host.start_epoch(epoch, self.views)
        self._after_step(out)

    def _on_dead(self, _key: str, data: bytes) -> None:
        try:
            epoch, agents = small_from_wire(data, 2)
            gone = {int(a) for a in agents}
        except (BackplaneError, TypeError, ValueError):
            self.transport_invalid += 1
            return
        if epoch == self.epoch:
            self.dead |= gone
            self._wait.need -= gone
            self._maybe_ready()

    def _on_end(self, _key: str, data: bytes) -> None:
        try:
            (epoch,) = small_from_wire(data, 1)
        except BackplaneError:
            self.transport_invalid += 1
            return
        if epoch != self.epoch or self.host is None:
            return
        phase = self.host.phase
        self._finish_epoch()
        c = self.host.log.counters
        tcount = self.t.counters
        self._send("report", small_to_wire(
            self.name, epoch, [getattr(c, k) for k in HostCounters.__dataclass_fields__],
            phase, self.phase_timeouts, self.late_frames,
            tcount.dropped, self.transport_invalid, self.early_frames))

    def _finish_epoch(self) -> None:
        self.running = False
        w = self._wait
        for h in (w.timer, w.ready_timer):
            if h is not None:
                h.cancel()
        self._wait = _PhaseWait()
        for k in [k for k in self._buf if k[0] <= self.epoch]:
            self._buf.pop(k, None)
            self._rt.pop(k, None)

    # -------------------------------------------------------------- radio
    def _on_radio(self, _key: str, data: bytes) -> None:
        host = self.host
        if host is None:
            return
        frames, bad = decode_batch(data)
        c = host.log.counters
        c.frames_invalid += bad
        now = time.perf_counter()
        cur = (self.epoch, host.phase)
        hit = False
        for f in frames:
            k = (f.epoch, f.phase)
            if k < cur:
                c.frames_stale += 1
                continue
            if k > cur:
                self.early_frames += 1
            self._buf.setdefault(k, {})[f.sender] = f.body
            self._rt.setdefault(k, {})[f.sender] = now
            if k == cur and self.running and f.sender in self._wait.need:
                self._wait.need.discard(f.sender)
                hit = True
        if hit:
            self._maybe_ready()

    def _publish(self, out: list[Outgoing]) -> None:
        by_key: dict[str, list[bytes]] = {}
        for o in out:
            by_key.setdefault(self._keys[o.sender], []).append(o.data)
        for key, frames in sorted(by_key.items()):
            self.t.publish(key, encode_batch(frames))

    def _after_step(self, out: list[Outgoing]) -> None:
        """Report new commits, publish the phase's frames, start waiting for the next."""
        host = self.host
        assert host is not None and self.cfg is not None
        capped = host.phase >= self.cfg.max_phases
        if capped and host.pending:
            # like the lockstep runtime at its phase cap, and counted like it: the epoch's
            # `timeouts` then mean the same in every runtime
            self.phase_timeouts += host.force_commit_pending()
        new = [CommitRecord(a, cm.action, cm.wall_s, cm.phase, cm.rounds)
               for a, cm in sorted(host.log.commits.items()) if a not in self._sent_commits]
        if new:
            self._sent_commits.update(n.agent for n in new)
            self._send("commit", commits_to_wire(self.name, self.epoch, new))
        if capped:
            return  # wait for the end
        if out:
            self._publish(out)
        elif not host.pending and not any(host.expect.get(a) is None or host.expect.get(a)
                                          for a in host.active):
            # every local agent has decided, sent nothing and waits for nobody (or there
            # is none): stepping on would only spin through empty phases until the end
            self.idle_phases_skipped += 1
            return
        self._begin_wait()

    def _begin_wait(self) -> None:
        host = self.host
        assert host is not None and self.cfg is not None
        radio = host.radio
        phase = host.phase
        w = _PhaseWait(started=time.perf_counter())
        s_all, r_all = host.expected()
        if len(s_all):
            cfg = radio.config
            if cfg.latency_ms > 0 or cfg.jitter_ms > 0:
                d = radio.pair_delays_s(s_all, r_all, phase)
                for s, dl in zip(s_all.tolist(), d.tolist(), strict=True):
                    if dl > w.delay.get(s, -1.0):
                        w.delay[s] = dl
            w.need = set(s_all.tolist()) - self.dead
        got = self._buf.get((self.epoch, phase), {})
        w.need -= set(got)
        self._wait = w
        w.timer = self.loop.call_later(self.cfg.phase_timeout_s, self._on_timeout,
                                       self.epoch, phase)
        # never step straight from here: a host whose agents wait for nobody would
        # recurse through its phases, and control messages (``end``) could not get in
        self._maybe_ready(soon=True)

    def _due(self, phase: int) -> float:
        """When the last needed frame of ``phase`` has its emulated radio delay behind it."""
        w = self._wait
        if not w.delay:
            return 0.0
        rt = self._rt.get((self.epoch, phase), {})
        return max((rt[s] + d for s, d in w.delay.items() if s in rt), default=0.0)

    def _maybe_ready(self, soon: bool = False) -> None:
        host = self.host
        w = self._wait
        if host is None or not self.running or w.need or w.ready_timer is not None:
            return
        due = self._due(host.phase)
        wait = due - time.perf_counter()
        if wait > 0:
            w.ready_timer = self.loop.call_later(wait, self._advance, self.epoch, host.phase,
                                                 False)
        elif soon:
            w.ready_timer = self.loop.call_soon(self._advance, self.epoch, host.phase, False)
        else:
            self._advance(self.epoch, host.phase, False)

    def _on_timeout(self, epoch: int, phase: int) -> None:
        host = self.host
        if host is None or not self.running or (epoch, phase) != (self.epoch, host.phase):
            return
        self.phase_timeouts += 1
        log.info("host %s: epoch %d phase %d timed out waiting for %s", self.name, epoch,
                 phase, sorted(self._wait.need)[:10])
        self._advance(epoch, phase, True)

    def _advance(self, epoch: int, phase: int, timed_out: bool) -> None:
        host = self.host
        if host is None or not self.running or (epoch, phase) != (self.epoch, host.phase):
            return
        w = self._wait
        for h in (w.timer, w.ready_timer):
            if h is not None:
                h.cancel()
        got = self._buf.pop((epoch, phase), {})
        rt = self._rt.pop((epoch, phase), {})
        now = time.perf_counter()
        msgs: list[tuple[int, object]] = []
        c = host.log.counters
        for s in sorted(got):
            if timed_out and rt.get(s, 0.0) + w.delay.get(s, 0.0) > now:
                self.late_frames += 1  # arrived, but its emulated delay is not over
                continue
            try:
                msgs.append((s, host.codec.unpack(got[s])))
            except MessageError:
                c.frames_invalid += 1
        out = host.step(msgs)
        self._after_step(out)

    def close(self) -> None:
        self._finish_epoch()
        for c in self._cells.values():
            c.close()
        self._cells.clear()
        for s in self._subs:
            s.close()
        self._token.close()


# ------------------------------------------------------------------ host processes
async def _host_main(config: ZenohConfig, run: str, name: str) -> None:
    loop = asyncio.get_running_loop()
    t = ZenohTransport(config, loop)
    node = HostNode(t, loop, run, name)
    try:
        await node.stopped.wait()
    finally:
        node.close()
        t.close()


def host_process_main(mode: str, connect: Sequence[str], run: str, name: str,
                      log_level: int = logging.WARNING) -> None:
    """Entry point of a spawned (or standalone) agent-host process."""
    logging.basicConfig(level=log_level, format=f"host {name}: %(levelname)s %(message)s")
    asyncio.run(_host_main(ZenohConfig(mode=mode, connect=tuple(connect)), run, name))


def _spawned_host_main(*args: Any) -> None:
    """A host spawned by the world: Ctrl-C (SIGINT to the whole process group) is the
    world's to handle: it stops its hosts over the backplane and joins them, so the host
    prints nothing and leaves when told (or when the world's token goes away)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    host_process_main(*args)


# ------------------------------------------------------------------ the world's side
@dataclass
class _EpochState:
    epoch: int
    t0: float
    waiting_ready: set[str]
    pending: set[int]  # online agents of live hosts that have not committed
    commits: dict[int, Commit] = field(default_factory=dict)
    commit_t: dict[int, float] = field(default_factory=dict)
    reports: dict[str, list[Any]] = field(default_factory=dict)
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    all_committed: asyncio.Event = field(default_factory=asyncio.Event)
    reported: asyncio.Event = field(default_factory=asyncio.Event)
    ending: bool = False


class NetRuntime(Runtime):
    """The world's side of a networked run: hosts in this process, in spawned processes,
    or on other machines (joined through this process's router).

    ``processes`` = 0 runs ``local_hosts`` hosts as objects on this process's event loop
    over its one Zenoh session; otherwise ``processes`` hosts are spawned, each with its
    own client session, and this process's session is their router (or, with
    ``connect``, everyone is a client of an external router). ``remote_hosts`` more
    hosts may join from elsewhere (``swarm host --connect ENDPOINT --run RUN``).
    """

    def __init__(self, algorithm: str, params: dict[str, Any], seed: int,
                 agent_ids: Sequence[int], radio: RadioConfig, *, cell_km: float,
                 processes: int = 0, local_hosts: int = 1, remote_hosts: int = 0,
                 listen: str | None = None, connect: str | None = None,
                 run_id: str | None = None, phase_timeout_s: float = 2.0,
                 max_phases: int = 1000, join_timeout_s: float = 60.0,
                 floor_samples: int = 200) -> None:
        algo = get_algorithm(algorithm)
        make_params(algo, params)  # validate here, where errors reach the user
        if processes < 0 or remote_hosts < 0 or local_hosts < 0:
            raise ValueError("processes, local_hosts and remote_hosts must be >= 0")
        if phase_timeout_s <= 0:
            raise ValueError(f"phase_timeout_s must be > 0, got {phase_timeout_s}")
        self.global_knowledge = algo.knowledge == Knowledge.GLOBAL
        self.run = run_id or uuid.uuid4().hex[:10]
        self.loop = asyncio.new_event_loop()
        networked = processes > 0 or remote_hosts > 0 or listen is not None
        if connect is not None:
            zc = ZenohConfig(mode="client", connect=(connect,))
            host_conf = ZenohConfig(mode="client", connect=(connect,))
        elif networked:
            endpoint = listen or free_tcp_endpoint()
            zc = ZenohConfig(mode="router", listen=(endpoint,))
            host_conf = ZenohConfig(mode="client", connect=(endpoint,))
        else:
            zc = ZenohConfig(mode="peer")
            host_conf = zc
        self.endpoint = (connect or listen or
                         (zc.listen[0] if zc.listen else None))
        self.t = ZenohTransport(zc, self.loop)
        self.t_timeout = join_timeout_s
        self._world_token = self.t.declare_token(world_token_key(self.run))
        self.hosts_alive: set[str] = set()
        self.hosts_lost: set[str] = set()
        self._joined = asyncio.Event()
        self._state: _EpochState | None = None
        self._ready0: set[str] = set()
        self._ready0_ev = asyncio.Event()
        self.invalid = 0
        self.agents_of: dict[str, tuple[int, ...]] = {}
        self.dead_agents: set[int] = set()
        self._pongs: asyncio.Queue[bytes] = asyncio.Queue()
        sub = self.t.subscribe
        self._subs = [
            sub(ctl_key(self.run, "ready"), self._on_ready),
            sub(ctl_key(self.run, "commit"), self._on_commit),
            sub(ctl_key(self.run, "report"), self._on_report),
            sub(ctl_key(self.run, "pong", "*"), lambda _k, d: self._pongs.put_nowait(d)),
            self.t.subscribe_liveliness(host_token_key(self.run, "*"), self._on_host),
        ]
        self._closing = False
        self.local: list[HostNode] = []
        self.procs: list[Any] = []
        names: list[str] = []
        if processes == 0 and remote_hosts == 0:
            for k in range(max(local_hosts, 1)):
                name = f"h{k}"
                names.append(name)
                self.local.append(HostNode(self.t, self.loop, self.run, name))
        else:
            ctx = mp.get_context("spawn")
            for k in range(processes):
                name = f"h{k}"
                names.append(name)
                p = ctx.Process(target=_spawned_host_main,
                                args=(host_conf.mode, tuple(host_conf.connect), self.run, name,
                                      logging.getLogger().level),
                                name=f"swarm-host-{name}", daemon=True)
                p.start()
                self.procs.append(p)
        self.expected_hosts = len(names) + remote_hosts
        try:
            self._arun(self._join(names, remote_hosts))
            ids = sorted(agent_ids)
            hosts = sorted(self.hosts_alive, key=_host_order)
            for k, h in enumerate(hosts):
                self.agents_of[h] = tuple(ids[k::len(hosts)])
                cfg = HostConfig(algorithm, dict(params), seed, radio.model_dump(mode="json"),
                                 cell_km, self.agents_of[h], phase_timeout_s, max_phases)
                self.t.publish(ctl_key(self.run, "config", h), cfg.to_wire())
            self._arun(self._wait_event(self._ready0_ev, "hosts to configure"))
            self.floor_one_way_s = self._arun(self._measure_floor(hosts[0], floor_samples))
        except BaseException:
            self.close()
            raise
        self.phase_timeout_s = phase_timeout_s
        self.max_phases = max_phases

    # ------------------------------------------------------------- helpers
    def _arun(self, coro: Any) -> Any:
        return self.loop.run_until_complete(coro)

    async def _wait_event(self, ev: asyncio.Event, what: str,
                          timeout: float | None = None) -> None:
        try:
            await asyncio.wait_for(ev.wait(), timeout or self.t_timeout)
        except TimeoutError:
            raise RuntimeError(f"timed out after {timeout or self.t_timeout:.0f} s waiting "
                               f"for {what}") from None

    async def _join(self, names: list[str], remote: int) -> None:
        exited: list[str] = []

        def on_exit(proc: Any) -> None:  # a spawned host died before joining: fail fast
            self.loop.remove_reader(proc.sentinel)
            exited.append(f"{proc.name} (exit code {proc.exitcode})")
            self._joined.set()

        for proc in self.procs:
            self.loop.add_reader(proc.sentinel, on_exit, proc)

        async def joined() -> None:
            while len(self.hosts_alive) < self.expected_hosts:
                self._joined.clear()
                await self._joined.wait()
                if exited:
                    raise RuntimeError(f"agent host process {exited[0]} ended before joining "
                                       f"run {self.run}; see its error above")
        try:
            await asyncio.wait_for(joined(), self.t_timeout)
        except TimeoutError:
            raise RuntimeError(
                f"only {len(self.hosts_alive)} of {self.expected_hosts} agent hosts joined run "
                f"{self.run} within {self.t_timeout:.0f} s (endpoint {self.endpoint})") from None
        finally:
            for proc in self.procs:
                self.loop.remove_reader(proc.sentinel)

    async def _measure_floor(self, host: str, n: int) -> float:
        """One-way latency world <-> ``host`` (round trip / 2, median of ``n``), seconds."""
        if n <= 0:
            return 0.0
        key = ctl_key(self.run, "ping", host)
        rtts = []
        for i in range(n):
            t = time.perf_counter()
            self.t.publish(key, small_to_wire(i))
            await asyncio.wait_for(self._pongs.get(), 10.0)
            rtts.append(time.perf_counter() - t)
        return float(np.median(rtts)) / 2

    def _on_host(self, key: str, alive: bool) -> None:
        name = key.rsplit("/", 1)[-1]
        if alive:
            if name not in self.hosts_lost:
                self.hosts_alive.add(name)
                self._joined.set()
            return
        if name not in self.hosts_alive or self._closing:
            return
        self.hosts_alive.discard(name)
        self.hosts_lost.add(name)
        gone = set(self.agents_of.get(name, ()))
        self.dead_agents |= gone
        log.warning("agent host %s is gone: its %d agents are offline from now on", name,
                    len(gone))
        st = self._state
        if st is not None:
            st.pending -= gone
            st.waiting_ready.discard(name)
            self.t.publish(ctl_key(self.run, "dead"), small_to_wire(st.epoch, sorted(gone)))
            self._check(st)
        if self._ready0 >= self.hosts_alive:
            self._ready0_ev.set()

    def _on_ready(self, _key: str, data: bytes) -> None:
        try:
            name, epoch = small_from_wire(data, 2)
        except BackplaneError:
            self.invalid += 1
            return
        if epoch == -1:
            self._ready0.add(str(name))
            if self._ready0 >= self.hosts_alive:
                self._ready0_ev.set()
            return
        st = self._state
        if st is not None and epoch == st.epoch:
            st.waiting_ready.discard(str(name))
            if not st.waiting_ready:
                st.ready.set()

    def _on_commit(self, _key: str, data: bytes) -> None:
        try:
            _host, epoch, rows = commits_from_wire(data)
        except BackplaneError:
            self.invalid += 1
            return
        st = self._state
        if st is None or epoch != st.epoch:
            return
        now = time.perf_counter()
        for r in rows:
            if r.agent in st.pending:
                st.pending.discard(r.agent)
                st.commits[r.agent] = Commit(r.action, r.wall_s, r.phase, r.rounds)
                st.commit_t[r.agent] = now
        self._check(st)

    def _on_report(self, _key: str, data: bytes) -> None:
        try:
            rep = small_from_wire(data, 9)
        except BackplaneError:
            self.invalid += 1
            return
        st = self._state
        if st is None or rep[1] != st.epoch:
            return
        st.reports[str(rep[0])] = rep
        self._check(st)

    def _check(self, st: _EpochState) -> None:
        if not st.pending:
            st.all_committed.set()
        if not st.waiting_ready:
            st.ready.set()
        if st.ending and set(st.reports) >= self.hosts_alive:
            st.reported.set()

    # ------------------------------------------------------------- epochs
    def run_epoch(self, epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome:
        outcome: EpochOutcome = self._arun(self._epoch(epoch, views, on_air))
        return outcome

    async def _epoch(self, epoch: int, views: Sequence[EpochView], on_air: OnAir) -> EpochOutcome:
        dead = self.dead_agents
        keep = np.array([int(a) not in dead for a in on_air.ids], dtype=bool)
        ids, xy, radius = on_air.ids[keep], on_air.xy[keep], on_air.radius[keep]
        views = [v for v in views if v.me.id not in dead]
        hosts = sorted(self.hosts_alive, key=_host_order)
        owner = {a: h for h in hosts for a in self.agents_of[h]}
        st = _EpochState(epoch, time.perf_counter(), set(hosts),
                         {v.me.id for v in views if v.me.id in owner})
        self._state = st
        by_host: dict[str, list[EpochView]] = {h: [] for h in hosts}
        for v in views:
            if v.me.id in owner:
                by_host[owner[v.me.id]].append(v)
        for h in hosts:
            self.t.publish(ctl_key(self.run, "start", h),
                           EpochStart(epoch, ids, xy, radius, tuple(by_host[h])).to_wire())
        self._check(st)
        await self._wait_event(st.ready, f"hosts to be ready for epoch {epoch}")
        self.t.publish(ctl_key(self.run, "go"), small_to_wire(epoch))
        cap = self.phase_timeout_s * (self.max_phases + 2) + self.t_timeout
        try:
            await asyncio.wait_for(st.all_committed.wait(), cap)
        except TimeoutError:
            log.error("epoch %d: %d agents never committed; they stay", epoch, len(st.pending))
        wall = max(st.commit_t.values(), default=st.t0) - st.t0
        st.ending = True
        self.t.publish(ctl_key(self.run, "end"), small_to_wire(epoch))
        self._check(st)
        await self._wait_event(st.reported, f"host reports of epoch {epoch}")
        self._state = None
        counters = HostCounters()
        fields = list(HostCounters.__dataclass_fields__)
        phase_to = late = tdrop = tinv = early = 0
        for rep in st.reports.values():
            for k, v in zip(fields, rep[2], strict=True):
                setattr(counters, k, getattr(counters, k) + int(v))
            phase_to += int(rep[4])
            late += int(rep[5])
            tdrop = max(tdrop, int(rep[6]))
            tinv += int(rep[7])
            early += int(rep[8])
        forced = 0
        for a in sorted(st.pending):  # never committed (the safety cap): they stay
            st.commits[a] = Commit(Action.stay(), wall, 0, 0)
            forced += 1
        phases = max((c.phase for c in st.commits.values()), default=0)
        lost = len(dead & {int(a) for a in on_air.ids})
        return EpochOutcome(
            st.commits, counters, phases, wall, timeouts=forced + phase_to,
            extra={"phase_timeouts": phase_to, "late_frames": late, "early_frames": early,
                   "transport_dropped": tdrop + self.t.counters.dropped,
                   "control_invalid": tinv + self.invalid,
                   "hosts_alive": len(self.hosts_alive), "agents_lost_with_host": lost})

    def close(self) -> None:
        loop = self.loop
        if loop.is_closed():
            return
        self._closing = True
        with contextlib.suppress(Exception):
            self.t.publish(ctl_key(self.run, "stop"), small_to_wire())
        for p in self.procs:
            p.join(timeout=5.0)
            if p.is_alive():
                p.terminate()
                p.join(timeout=2.0)
            if p.is_alive():
                p.kill()
                p.join()
        if self.procs:
            stop_resource_tracker()  # else it outlives this process as a zombie
        for n in self.local:
            n.close()
        for s in self._subs:
            s.close()
        self._world_token.close()
        self.t.close()
        # an interrupt leaves the epoch's task pending: cancel it rather than have the
        # closed loop report "Task was destroyed but it is pending!"
        loop.run_until_complete(_cancel_pending())
        loop.close()


async def _cancel_pending() -> None:
    tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)


def _host_order(name: str) -> tuple[int, str]:
    """Spawned hosts h0, h1, ... in numeric order, then any other names."""
    digits = name[1:] if name.startswith("h") else ""
    return (int(digits) if digits.isdigit() else 1 << 30, name)
