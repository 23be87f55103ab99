"""The world's side of a networked run: the process that owns the world talks to its agent
hosts over the backplane (:mod:`swarm.runtime.backplane`) and collects their commits.

Hosts run as objects on this process's event loop over its one session, in spawned
processes (:mod:`swarm.runtime.launch`; this process's session is then their router), or
on other machines (``swarm host --connect``). Per epoch the world sends each host its
agents' views and the true positions of everyone on the air, waits until every host has
moved its cell subscriptions (``ready``), says ``go``, collects ``commit`` batches until
every online agent has committed, says ``end`` and sums the hosts' typed reports.

A transport and an event loop may be injected: over the in-memory transport on a
virtual-time loop (:mod:`swarm.testing.clock`) the whole protocol, its timeouts and its
emulated latencies run deterministically, with no network and no wall clock.

Security (:mod:`swarm.runtime.security`): the world holds the run key, signs everything
it sends as ``world`` and verifies everything it receives. A host joins by a signed
``hello`` (a liveliness token alone does not make a host); a ``ready``, ``commit``,
``report`` or ``pong`` counts only from the host it names, and a commit only for that
host's own agents; liveliness tokens count only when their key holds a valid MAC
(:mod:`transport.auth`), so a session without the key can neither fill the joining
hosts' names nor pass for a host. Before anything else the world claims the run id
(:mod:`swarm.runtime.claim`: atomic on a router, signed) and refuses to start when
another world of this key holds it. Nothing fed from the network grows without bound:
per epoch the world keeps at most one commit per pending agent and one report per live
host, and it keeps no pong but the one it waits for.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm import limits
from swarm.agent.actions import Action
from swarm.agent.views import EpochView
from swarm.figures import merge
from swarm.runtime.airstats import ChannelTally
from swarm.runtime.backplane import (
    BackplaneError,
    EpochStart,
    HostReport,
    check_name,
    commits_from_wire,
    ctl_key,
    host_config_to_wire,
    host_token_key,
    pack,
    small_from_wire,
    small_to_wire,
    world_token_key,
)
from swarm.runtime.base import Commit, EpochOutcome, HostCounters, OnAir, Runtime
from swarm.runtime.claim import RunClaim
from swarm.runtime.hostnode import MAX_FAILURE_CHARS, HostNode
from swarm.runtime.security import WORLD_SIGNER, Security, is_loopback
from swarm.runtime.spec import HostSpec
from transport.auth import SignedTransport, mac, new_key, signer_key
from transport.base import Transport
from transport.networks import Link, network_of, open_transport

log = logging.getLogger(__name__)

#: an epoch's figures in its live summary (as in ``result.json``'s ``epochs``)
VIEW_FIELDS = ("epoch", "t_min", "rounds", "phases", "agents", "frames_sent",
               "frames_delivered", "wall_s", "critical_s", "tasks_done")
#: epoch summaries kept for late joiners (a run has at most limits' epochs; this bounds it)
MAX_VIEW_EPOCHS = 100_000


def view_key(run: str, what: str) -> str:
    """The live view's keys of a run: ``swarm/RUN/view/epoch`` (one summary per finished
    epoch) and ``swarm/RUN/view/state`` (the queryable of every epoch so far)."""
    return f"swarm/{run}/view/{what}"


@dataclass
class _EpochState:
    epoch: int
    t0: float
    waiting_ready: set[str]
    pending: set[int]  # online agents of live hosts that have not committed
    commits: dict[int, Commit] = field(default_factory=dict)
    commit_t: dict[int, float] = field(default_factory=dict)
    reports: dict[str, HostReport] = field(default_factory=dict)
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    all_committed: asyncio.Event = field(default_factory=asyncio.Event)
    reported: asyncio.Event = field(default_factory=asyncio.Event)
    ending: bool = False
    hold_end: float = 0.0  # the latest end of a hold a host announced (world clock)
    holds: set[tuple[str, int]] = field(default_factory=set)  # (host, phase) taken


class NetRuntime(Runtime):
    """The world's side of a networked run: hosts in this process, in spawned processes,
    or on other machines (joined through this process's router).

    ``processes`` = 0 runs ``local_hosts`` hosts as objects on this process's event loop
    over its one session; otherwise ``processes`` hosts are spawned, each with its own
    session, and this process is the hub they join (or, with ``connect``, everyone is a
    member of a meeting point elsewhere). ``remote_hosts`` more hosts may join from
    elsewhere (``swarm host --connect ENDPOINT --run RUN``). The session is the networked
    transport ``network``'s (:mod:`transport.networks`), or the injected ``transport``
    (hosts in this process only).
    """

    def __init__(self, spec: HostSpec, agent_ids: Sequence[int], *,
                 processes: int = 0, local_hosts: int = 1, remote_hosts: int = 0,
                 listen: str | None = None, connect: str | None = None,
                 run_id: str | None = None,
                 join_timeout_s: float = limits.DEFAULT_JOIN_TIMEOUT_S,
                 floor_samples: int = 200, network: str = "zenoh",
                 transport: Transport | None = None,
                 positions: Mapping[int, tuple[float, float]] | None = None,
                 loop: asyncio.AbstractEventLoop | None = None,
                 security: Security | None = None) -> None:
        if processes < 0 or remote_hosts < 0 or local_hosts < 0:
            raise ValueError("processes, local_hosts and remote_hosts must be >= 0")
        limits.check_join_timeout(join_timeout_s)
        self.global_knowledge = spec.global_knowledge
        self.max_phases = spec.max_phases
        self.run = check_name("--run-id", run_id) if run_id is not None else uuid.uuid4().hex[:10]
        self._own_loop = loop is None
        self.loop = loop or asyncio.new_event_loop()
        self._clock = self.loop.time
        networked = processes > 0 or remote_hosts > 0 or listen is not None
        if transport is not None and networked:
            raise ValueError("an injected transport runs hosts in this process only")
        self.security = security or Security(new_key())
        sec = self.security
        if listen is not None and not is_loopback(listen):
            if security is None:
                raise ValueError(f"--listen {listen} is not a loopback address: anyone who "
                                 f"reaches it joins the run; give --key-file FILE (and "
                                 f"--tls-cert/--tls-key for a tls/ endpoint)")
            sec.check_listen(listen)
        # how this process and its hosts meet: alone (hosts here), the hub they join, or a
        # member of a meeting point elsewhere (transport.networks)
        links = sec.link_security()
        if connect is not None:
            link = Link(network, "member", connect=(connect,), security=links)
        elif networked:
            link = Link(network, "hub", listen=(listen or network_of(network).free_endpoint(),),
                        security=links)
        else:
            link = Link(network)
        self.link = link
        self.endpoint = link.endpoint
        self.procs: list[Any] = []
        self.local: list[HostNode] = []
        names: list[str] = [f"h{k}" for k in range(processes)]
        if processes:
            # the hosts first, while this process runs one thread (no session yet): they
            # are forked, with everything imported (swarm.infra.processes), and retry
            # their router until this process opens it, just below. What would keep that
            # session from opening is said first, before any host starts (a host would
            # fail on it too, as the world stopped it)
            network_of(network).check()
            from swarm.runtime.launch import preload, spawn_hosts

            preload(spec)  # what every host would load anyway, loaded once, inherited

            try:
                spawn_hosts(names, link.member(), self.run, sec, self.procs)
            except BaseException:  # (an interrupt among the starts: reap those started)
                self._stop_early_hosts()
                raise
        try:
            self._open(spec, link, transport, sec, processes, local_hosts, remote_hosts,
                       listen, connect, join_timeout_s)
        except BaseException:
            self._stop_early_hosts()
            raise
        if processes == 0 and remote_hosts == 0:
            for k in range(max(local_hosts, 1)):
                name = f"h{k}"
                names.append(name)
                self.local.append(HostNode(self.raw, self.loop, self.run, name, sec.key,
                                           authenticate=sec.authenticate))
        try:
            self._arun(self._join(names, remote_hosts))
            self._joining = False  # the hosts are fixed from here: later hellos do nothing
            hosts = sorted(self.hosts_alive, key=_host_order)
            # the floor first: by default it is the per-hop cost of the causal clock
            self.floor_one_way_s = self._arun(self._measure_floor(hosts[0], floor_samples))
            self.hop_s = self.floor_one_way_s if spec.hop_s is None else spec.hop_s
            self.spec = spec.with_hop(self.hop_s)  # what every host runs, the floor resolved
            for h, shard in zip(hosts, shards(agent_ids, positions, len(hosts)), strict=True):
                self.agents_of[h] = shard
                self.t.publish(ctl_key(self.run, "config", h),
                               host_config_to_wire(self.spec, shard))
            self._arun(self._wait_event(self._ready0_ev, "hosts to configure"))
            if self._config_failure is not None:  # (the algorithm's own error: no run)
                raise RuntimeError(self._config_failure)
        except BaseException:
            self.close()
            raise
        self.phase_timeout_s = spec.phase_timeout_s

    def _stop_early_hosts(self) -> None:
        """End the hosts started before the world's session was up (it failed to open, or
        the run id is taken): none has joined, so none is told; each is ended and reaped."""
        if self.procs:
            from swarm.runtime.launch import stop_hosts

            stop_hosts(self.procs, grace_s=0.0)

    def _open(self, spec: HostSpec, link: Link, transport: Transport | None, sec: Security,
              processes: int, local_hosts: int, remote_hosts: int, listen: str | None,
              connect: str | None, join_timeout_s: float) -> None:
        """The world's session and its run id: opened (or ``transport``, injected),
        claimed, subscribed to the hosts' words and announced by the world's token."""
        own_transport = transport is None
        if transport is None:
            transport = open_transport(link, self.loop)
        self.raw = transport
        self.t = SignedTransport(transport, self.run, sec.key, WORLD_SIGNER,
                                 authenticate=sec.authenticate)
        self.t_timeout = join_timeout_s
        self.hosts_alive: set[str] = set()
        self._hellos: set[str] = set()  # hosts that said hello (signed) while joining
        self._tokens: set[str] = set()  # hosts whose liveliness token is up
        self._joining = True
        self.expected_hosts = ((max(local_hosts, 1) if processes == 0 and remote_hosts == 0
                                else processes) + remote_hosts)
        self.hosts_lost: set[str] = set()
        self._joined = asyncio.Event()
        self._state: _EpochState | None = None
        self._ready0: set[str] = set()
        self._ready0_ev = asyncio.Event()
        self._config_failure: str | None = None  # a host could not make its agents
        self.invalid = 0
        self.forged = 0  # signed by a host of the run, but for someone else's agents
        self.agents_of: dict[str, tuple[int, ...]] = {}
        self.dead_agents: set[int] = set()
        self._pong: tuple[str, int, asyncio.Future[None]] | None = None
        self._rejected_reported = 0  # of self.t.rejected, already in an epoch's outcome
        # one world per run id: claimed (atomically, signed) before anything is declared
        self._claim = RunClaim(transport, self.run, sec.key, authenticate=sec.authenticate)
        try:
            held = self._claim.claim(min(2.0, join_timeout_s))
        except BaseException:
            self._claim.close()
            self.t.close()
            raise
        if self._claim.foreign:
            log.warning("run id %s: %d claim message(s) that do not verify with this run's "
                        "key (a run of another key on the same id, or someone without the "
                        "key): ignored", self.run, self._claim.foreign)
        if not held:
            self._claim.close()
            if own_transport:  # an injected one is shared with the world that holds the id
                self.t.close()
            if self._own_loop:
                self.loop.close()
            raise ValueError(f"run id {self.run!r} is in use: another world is running it on "
                             f"{connect or listen or 'this session'}; pick another --run-id")
        sub = self.t.subscribe_signed
        self._subs = [
            sub(ctl_key(self.run, "hello"), self._on_hello),
            sub(ctl_key(self.run, "ready"), self._on_ready),
            sub(ctl_key(self.run, "commit"), self._on_commit),
            sub(ctl_key(self.run, "report"), self._on_report),
            sub(ctl_key(self.run, "pong", "*"), self._on_pong),
            sub(ctl_key(self.run, "hold"), self._on_hold),
            sub(ctl_key(self.run, "failed"), self._on_failed),
            self.t.subscribe_liveliness(host_token_key(self.run, "*"), self._on_host),
        ]
        # the live view (docs/viewer.md): each finished epoch's summary, signed as the
        # world, on view_key(run, "epoch"); every epoch so far answers view_key(run, "state")
        self._view_meta: dict[str, Any] | None = None
        self._view_run = {"algorithm": spec.algorithm.name, "seed": spec.seed, "run": self.run}
        self._view_epochs: list[dict[str, Any]] = []
        self._view_done = 0  # task completions already in an epoch summary
        self._view_channel: dict[str, Any] = {"links": [], "collisions": []}
        answer = getattr(self.raw, "declare_queryable", None)
        self._view_q = (answer(view_key(self.run, "state"), self._view_state)
                        if answer is not None else None)
        # the token comes after the subscriptions: a host says hello when it sees it
        self._world_token = self.t.declare_token(world_token_key(self.run))
        self._closing = False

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
            code = proc.exitcode
            why = (f"killed by signal {-code}; it printed nothing" if code is not None
                   and code < 0 else f"exit code {code}; see its error above")
            exited.append(f"{proc.name} ({why})")
            self._joined.set()

        for proc in self.procs:
            self.loop.add_reader(proc.sentinel, on_exit, proc)

        async def joined() -> None:
            while len(self.hosts_alive) < self.expected_hosts:
                self._joined.clear()
                await self._joined.wait()
                if exited:
                    raise RuntimeError(f"agent host process {exited[0]} ended before joining "
                                       f"run {self.run}")
        try:
            await asyncio.wait_for(joined(), self.t_timeout)
        except TimeoutError:
            strangers = self.t.tokens_rejected
            why = (f"; {strangers} host token(s) not signed with this run's key were seen "
                   f"(a host started with another --key-file?)" if strangers else "")
            raise RuntimeError(
                f"only {len(self.hosts_alive)} of {self.expected_hosts} agent hosts joined run "
                f"{self.run} within {self.t_timeout:.0f} s (endpoint {self.endpoint}){why}"
            ) from None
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
            fut = self.loop.create_future()
            self._pong = (host, i, fut)
            t = self._clock()
            self.t.publish(key, small_to_wire(i))
            try:
                await asyncio.wait_for(fut, 10.0)
            finally:
                self._pong = None
            rtts.append(self._clock() - t)
        return float(np.median(rtts)) / 2

    def _on_pong(self, key: str, data: bytes, signer: str) -> None:
        """Only the answer awaited, from the host pinged: nothing is queued."""
        want = self._pong
        if want is None or key.rsplit("/", 1)[-1] != signer or signer != want[0]:
            return
        try:
            (i,) = small_from_wire(data, 1)
        except BackplaneError:
            self.invalid += 1
            return
        if i == want[1] and not want[2].done():
            want[2].set_result(None)

    def _on_hello(self, _key: str, data: bytes, signer: str) -> None:
        try:
            (name,) = small_from_wire(data, 1)
        except BackplaneError:
            self.invalid += 1
            return
        if name != signer or not self._joining:
            return
        if len(self._hellos) < 4 * self.expected_hosts + 16:  # names from the network
            self._hellos.add(signer)
        self._admit(signer)

    def _admit(self, name: str) -> None:
        """A host joins once it said hello (signed) and its liveliness token is up."""
        if (self._joining and name in self._hellos and name in self._tokens
                and name not in self.hosts_lost):
            self.hosts_alive.add(name)
            self._joined.set()

    def _on_host(self, key: str, alive: bool) -> None:
        """A host's token (signed: :meth:`SignedTransport.subscribe_liveliness` shows only
        tokens whose key holds a valid MAC) came up or went away."""
        name = key.rsplit("/", 1)[-1]
        if alive:
            if self._joining and len(self._tokens) < 4 * self.expected_hosts + 16:
                self._tokens.add(name)
                self._admit(name)
            return
        self._tokens.discard(name)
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

    def _on_hold(self, _key: str, data: bytes, signer: str) -> None:
        """A host holds a phase's deliveries for their emulated delay: the epoch's safety
        cap counts from the end of the latest hold (hosts: ``HostNode._on_hold``)."""
        try:
            epoch, phase, wait = small_from_wire(data, 3)
            wait = float(wait)
            if (type(epoch) is not int or type(phase) is not int or not 0 <= wait <= 1e5
                    or not 0 <= phase < self.max_phases):
                raise BackplaneError("not an epoch, a phase and a wait")
        except (BackplaneError, TypeError, ValueError):
            self.invalid += 1
            return
        st = self._state
        # once per host and phase (a replay changes nothing; the set is bounded by the
        # live hosts times the phase cap)
        if (st is not None and epoch == st.epoch and signer in self.hosts_alive
                and (signer, phase) not in st.holds):
            st.holds.add((signer, phase))
            st.hold_end = max(st.hold_end, self._clock() + wait)

    def _on_failed(self, _key: str, data: bytes, signer: str) -> None:
        """A host could not make its agents (the algorithm raised): the run ends at once,
        with its reason, instead of waiting the join timeout for its ``ready``."""
        try:
            name, why = small_from_wire(data, 2)
        except BackplaneError:
            self.invalid += 1
            return
        if name != signer or signer not in self.hosts_alive or not isinstance(why, str):
            return
        if self._config_failure is None:
            shown = "".join(c if c.isprintable() else "?" for c in why[:MAX_FAILURE_CHARS])
            self._config_failure = f"agent host {name} could not make its agents: {shown}"
        self._ready0_ev.set()

    def _on_ready(self, _key: str, data: bytes, signer: str) -> None:
        try:
            name, epoch = small_from_wire(data, 2)
        except BackplaneError:
            self.invalid += 1
            return
        if name != signer or signer not in self.hosts_alive:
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

    def _on_commit(self, _key: str, data: bytes, signer: str) -> None:
        try:
            host, epoch, rows = commits_from_wire(data)
        except BackplaneError:
            self.invalid += 1
            return
        st = self._state
        if st is None or epoch != st.epoch:
            return
        own = self.agents_of.get(signer, ())
        if host != signer or not own:
            self.forged += 1
            return
        now = self._clock()
        for r in rows:
            if r.agent not in own:  # a host speaks for its own agents only
                self.forged += 1
            elif r.agent in st.pending:
                st.pending.discard(r.agent)
                st.commits[r.agent] = Commit(r.action, r.wall_s, r.phase, r.rounds, r.critical_s,
                                             r.message_s)
                st.commit_t[r.agent] = now
        self._check(st)

    def _on_report(self, _key: str, data: bytes, signer: str) -> None:
        try:
            rep = HostReport.from_wire(data)
        except BackplaneError:
            self.invalid += 1
            return
        st = self._state
        if st is None or rep.epoch != st.epoch or rep.host != signer:
            return
        if signer not in self.hosts_alive:
            return
        st.reports[rep.host] = rep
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
        if not self.hosts_alive and self.hosts_lost:  # nobody is left to decide: the run
            # stops here (its epochs done are kept) rather than run on without a swarm
            names = ", ".join(sorted(self.hosts_lost, key=_host_order))
            raise RuntimeError(f"every agent host was lost ({names}) before epoch {epoch + 1}: "
                               f"no agent is left to decide")
        dead = self.dead_agents
        keep = np.array([int(a) not in dead for a in on_air.ids], dtype=bool)
        ids, xy, radius = on_air.ids[keep], on_air.xy[keep], on_air.radius[keep]
        views = [v for v in views if v.me.id not in dead]
        hosts = sorted(self.hosts_alive, key=_host_order)
        owner = {a: h for h in hosts for a in self.agents_of[h]}
        st = _EpochState(epoch, self._clock(), set(hosts),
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
        # a safety cap: every phase timed out, and the join timeout; counted from the end
        # of the latest hold a host announced (emulated delays are waited out in real time)
        cap = self.phase_timeout_s * (self.max_phases + 2) + self.t_timeout
        while True:
            left = max(st.t0, st.hold_end) + cap - self._clock()
            try:
                await asyncio.wait_for(st.all_committed.wait(), max(left, 0.0))
                break
            except TimeoutError:
                if max(st.t0, st.hold_end) + cap <= self._clock():
                    log.error("epoch %d: %d agents never committed; they stay", epoch,
                              len(st.pending))
                    break
        wall = max(st.commit_t.values(), default=st.t0) - st.t0
        st.ending = True
        self.t.publish(ctl_key(self.run, "end"), small_to_wire(epoch))
        self._check(st)
        await self._wait_event(st.reported, f"host reports of epoch {epoch}")
        self._state = None
        counters = HostCounters()
        tdrop = tinv = 0
        cpu = 0.0
        figs: dict[str, Any] = {}
        air = ChannelTally()
        for rep in st.reports.values():
            counters += rep.counters
            cpu += rep.cpu_s
            merge(figs, rep.figures)
            air.merge(rep.channel)
            tdrop = max(tdrop, rep.transport_dropped)
            tinv += rep.control_invalid
        # what the world's own signed transport refused counts as rejected frames too
        counters.frames_rejected += self.t.rejected - self._rejected_reported
        self._rejected_reported = self.t.rejected
        forced = 0
        for a in sorted(st.pending):  # never committed (the safety cap): they stay
            st.commits[a] = Commit(Action.stay(), wall, 0, 0)
            forced += 1
        counters.phase_timeouts += forced
        phases = max((c.phase for c in st.commits.values()), default=0)
        self._view_channel = air.epoch_links()
        lost = len(dead & {int(a) for a in on_air.ids})
        return EpochOutcome(
            st.commits, counters, phases, wall, cpu_s=cpu, figures=figs, channel=air,
            extra={"transport_dropped": tdrop + self.t.counters.dropped,
                   "control_invalid": tinv + self.invalid,
                   "control_forged": self.forged, "agents_forced": forced,
                   "hosts_alive": len(self.hosts_alive), "agents_lost_with_host": lost})

    # ------------------------------------------------------------- live view
    def epoch_finished(self, entry: dict[str, Any], world: Any) -> None:
        """Publish the epoch's summary for live viewers and keep it for late joiners."""
        if self._view_meta is None:
            setup = world.setup
            self._view_meta = {
                "area": {"w": setup.width, "h": setup.height},
                "agents": [{"id": a.id, "kind": a.kind.name.lower(), "radius": a.radius}
                           for a in setup.agents],
                "tasks": [[t.id, t.x, t.y, t.weight] for t in setup.tasks],
                "charges": [[c.id, c.x, c.y] for c in setup.charges],
                "limit_time": world.limit_time, "tasks_total": len(setup.tasks),
                **self._view_run}
        done = world.counters.completions
        summary = {"epoch": entry["epoch"], "t_min": entry["t_min"],
                   "agents": [[aid, round(x, 4), round(y, 4), round(e, 3), bool(on), st]
                              for aid, _k, x, y, e, on, st in world.snapshot()],
                   "completed": [[t, tid] for t, tid in sorted(done[self._view_done:])],
                   "row": {k: entry.get(k) for k in VIEW_FIELDS},
                   # the epoch's links by delivery and collisions at the receivers
                   "channel": self._view_channel}
        self._view_done = len(done)
        if len(self._view_epochs) < MAX_VIEW_EPOCHS:
            self._view_epochs.append(summary)
        with contextlib.suppress(Exception):  # a viewer is never a reason to fail a run
            self.t.publish(view_key(self.run, "epoch"), pack(summary))

    def _view_state(self, _asked: bytes = b"") -> bytes:
        """The reply to a late joiner: the run's static part and every epoch so far,
        sealed as the world (called on a Zenoh thread: a copy of the list, then packing)."""
        doc = pack({"meta": self._view_meta, "epochs": list(self._view_epochs)})
        key = view_key(self.run, "state")
        sec = self.security
        tag = (mac(signer_key(sec.key, WORLD_SIGNER), key, self.run, WORLD_SIGNER, doc)
               if sec.authenticate else b"")
        return pack([doc, WORLD_SIGNER, tag])  # as SignedTransport.publish wraps a payload

    def close(self) -> None:
        loop = self.loop
        if loop.is_closed():
            return
        self._closing = True
        if self._view_q is not None:
            self._view_q.close()
        joining = self._joining
        if joining and self._own_loop:
            # interrupted while the hosts joined: end the join task now, or a host ended
            # below makes it fail later with "Task exception was never retrieved"
            loop.run_until_complete(_cancel_pending())
        with contextlib.suppress(Exception):
            self.t.publish(ctl_key(self.run, "stop"), small_to_wire())
        if self.procs:
            from swarm.runtime.launch import stop_hosts

            # hosts still joining have nothing to finish, nor have hosts whose epoch was cut
            # (an interrupt, a failure: the world keeps nothing more of theirs), and one of
            # those may be inside its agents' step for long (an LLM request in flight), deaf
            # to the stop: a short grace, not 5 s, then SIGTERM
            cut = self._state is not None
            stop_hosts(self.procs, grace_s=1.0 if joining or cut else 5.0)
        for n in self.local:
            n.close()
        for s in self._subs:
            s.close()
        self._world_token.close()
        self._claim.close()
        self.t.close()
        loop.run_until_complete(asyncio.sleep(0))
        if self._own_loop:
            # an interrupt leaves the epoch's task pending: cancel it rather than have the
            # closed loop report "Task was destroyed but it is pending!"
            loop.run_until_complete(_cancel_pending())
            loop.close()


async def _cancel_pending() -> None:
    tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)


def shards(agent_ids: Sequence[int], positions: Mapping[int, tuple[float, float]] | None,
           k: int) -> list[tuple[int, ...]]:
    """Split the agents over ``k`` hosts. With their starting positions, by region
    (recursive median cuts along the wider side): a host's agents are mostly each other's
    neighbours, so it hears few cells beyond its own and decodes few frames it cannot use.
    Without positions, round-robin by id. Shards never change the schedule, only the cost."""
    ids = sorted(int(a) for a in agent_ids)
    if positions is None or k <= 1 or any(a not in positions for a in ids):
        return [tuple(ids[j::k]) for j in range(k)]

    def cut(group: list[int], parts: int) -> list[list[int]]:
        if parts == 1:
            return [sorted(group)]
        xy = np.array([positions[a] for a in group], dtype=np.float64).reshape(-1, 2)
        axis = int(np.ptp(xy[:, 1]) > np.ptp(xy[:, 0])) if len(group) else 0
        order = sorted(range(len(group)), key=lambda i: (xy[i, axis], group[i]))
        left = parts // 2
        n_left = round(len(group) * left / parts)
        return (cut([group[i] for i in order[:n_left]], left)
                + cut([group[i] for i in order[n_left:]], parts - left))

    return [tuple(s) for s in cut(ids, k)]


def _host_order(name: str) -> tuple[int, str]:
    """Spawned hosts h0, h1, ... in numeric order, then any other names."""
    digits = name[1:] if name.startswith("h") else ""
    return (int(digits) if digits.isdigit() else 1 << 30, name)
