"""An agent host on the network: a thin driver that moves the host loop's bytes over a
transport and keeps its time on the event loop's clock.

It receives its configuration and every epoch start on the backplane, subscribes the
radio cells its agents hear, and then does three things only: hands every heard batch
to :meth:`AgentHost.receive`, steps the host when :meth:`AgentHost.ready_at` says the
phase's frames (after their emulated radio delay) are in or when the per-phase timeout
fires, and publishes what the step returns (one batch per cell key) and the new commits.

No phase is a barrier across hosts: each host advances as soon as its own agents have
what they will receive. Hosts keep stepping (committed agents keep answering) until
the world announces the epoch's end, or until every local agent has decided, is silent
and waits for nobody: then nothing a later phase brings can change what it says.

Everything it publishes is signed with its own key (derived from the run key,
:mod:`transport.auth`); it takes a control message only if the world signed it, and only
once: a configuration once, an epoch start only for a later epoch than the current one,
``go``/``end``/``dead`` only for the current epoch (so a replayed old one does nothing).
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging

from swarm.radio import CellListener
from swarm.runtime.backplane import (
    BackplaneError,
    CommitRecord,
    EpochStart,
    HostReport,
    commits_to_wire,
    ctl_key,
    host_config_from_wire,
    host_token_key,
    small_from_wire,
    small_to_wire,
    world_token_key,
)
from swarm.runtime.base import OnAir
from swarm.runtime.host import AgentHost, batches, make_host
from swarm.runtime.security import WORLD_SIGNER
from swarm.runtime.spec import HostSpec
from transport.auth import SignedTransport
from transport.base import FrameHandler, Subscription, Transport

log = logging.getLogger(__name__)

#: the longest reason a host gives the world for failing to make its agents
MAX_FAILURE_CHARS = 300


class HostFailed(RuntimeError):
    """This host could not make its agents (the world was told, and ends the run)."""


class HostNode:
    """One agent host of a networked run, on ``loop`` over ``transport``."""

    def __init__(self, transport: Transport, loop: asyncio.AbstractEventLoop, run: str,
                 name: str, key: bytes, *, authenticate: bool = True,
                 loopback: bool = False) -> None:
        if name == WORLD_SIGNER:
            raise ValueError(f"a host may not be called {WORLD_SIGNER!r}")
        self.t = SignedTransport(transport, run, key, name, authenticate=authenticate)
        self.loop, self.run, self.name = loop, run, name
        #: the transport does not echo this host's own radio batches (a session of its own,
        #: ``ZenohTransport(echo=False)``): the host hears its own frames as it publishes
        self.loopback = loopback
        self.stopped = asyncio.Event()
        self.host: AgentHost | None = None
        self.cfg: HostSpec | None = None
        #: why this host could not make its agents (it told the world, which ends the run)
        self.failure: str | None = None
        self._cells: CellListener | None = None
        self.running = False  # between go and end
        #: every local agent has decided, sent nothing and waits for nobody: no more steps
        #: this epoch (a frame that comes in is still taken: counted, buffered)
        self._quiet = False
        self._timer: asyncio.TimerHandle | None = None
        self._deadline = 0.0  # when the current phase times out (loop time)
        self._hold_end = 0.0  # the latest end of a hold announced in this epoch (loop time)
        self._holds: set[tuple[str, int]] = set()  # (signer, phase) holds taken this epoch
        self._held: tuple[int, int] | None = None  # the phase whose hold was announced
        self._ready: asyncio.TimerHandle | asyncio.Handle | None = None
        self._keys_used: set[str] = set()
        self.control_invalid = 0
        self._rejected_reported = 0  # of self.t.rejected, already in an earlier report
        self.world_seen = False  # a world's token for this run id came up

        def sub(key: str, handler: FrameHandler) -> Subscription:  # the world's word only
            return self.t.subscribe_from(key, WORLD_SIGNER, handler)

        self._subs: list[Subscription] = [
            sub(ctl_key(run, "config", name), self._on_config),
            sub(ctl_key(run, "start", name), self._on_start),
            sub(ctl_key(run, "go"), self._on_go),
            sub(ctl_key(run, "end"), self._on_end),
            sub(ctl_key(run, "dead"), self._on_dead),
            sub(ctl_key(run, "stop"), lambda _k, _d: self.stopped.set()),
            sub(ctl_key(run, "ping", name), self._on_ping),
            # any host of the run (signed with its key) may say it holds a phase
            self.t.subscribe_signed(ctl_key(run, "hold"), self._on_hold),
            # the world's token, signed (a token without the run key's MAC is not shown)
            self.t.subscribe_liveliness(world_token_key(run), self._on_world),
        ]
        # the token comes last: once the world sees it, the subscriptions above exist
        self._token = self.t.declare_token(host_token_key(run, name))

    # ------------------------------------------------------------ control
    def _send(self, what: str, data: bytes) -> None:
        self.t.publish(ctl_key(self.run, what), data)

    @property
    def foreign_worlds(self) -> int:
        """World tokens of this run id seen that do not verify with this host's key."""
        return self.t.tokens_rejected

    def _on_world(self, _key: str, alive: bool) -> None:
        if alive:  # the world subscribes before it declares its token: it hears this
            self.world_seen = True
            self._send("hello", small_to_wire(self.name))
            return
        if self.failure is None:  # (one that failed knows why the world ended the run)
            log.warning("host %s: the world went away; stopping", self.name)
        self.stopped.set()

    def _on_ping(self, _key: str, data: bytes) -> None:
        self.t.publish(ctl_key(self.run, "pong", self.name), data)

    def _on_config(self, _key: str, data: bytes) -> None:
        if self.cfg is not None:  # configured once per run: a repeat is a replay
            return
        try:
            spec, agents = host_config_from_wire(data)  # the run's one spec, validated
        except Exception as err:  # a bad config is the world's bug: say so, do not die
            log.error("host %s: bad config: %s", self.name, err)
            return
        self.cfg = spec
        try:
            self.host, self._cells = make_host(spec, agents, self.t, run=self.run,
                                               clock=self.loop.time, on_batch=self._on_radio)
        except Exception as err:  # the algorithm's agents cannot be made: the world says so
            why = f"{type(err).__name__}: {err}"[:MAX_FAILURE_CHARS]
            self.failure = f"host {self.name} could not make its agents: {why}"
            log.debug("%s", self.failure)
            # the host stays up (its token with it) until the world ends the run, so the
            # world hears this before it could take the host for lost
            self._send("failed", small_to_wire(self.name, why))
            return
        self._send("ready", small_to_wire(self.name, -1))

    def _on_start(self, _key: str, data: bytes) -> None:
        host, cells = self.host, self._cells
        if host is None or cells is None:
            return
        try:
            st = EpochStart.from_wire(data)
        except BackplaneError as err:
            self.control_invalid += 1
            log.error("host %s: %s", self.name, err)
            return
        if st.epoch <= host.epoch:  # epochs only go forward: an old start is a replay
            return
        self._stop_waiting()
        self._quiet = False
        self._hold_end = 0.0
        self._holds = set()
        host.begin_epoch(st.epoch, OnAir(st.ids, st.xy, st.radius), st.views)
        # subscriptions move before ``ready``, so no frame of the epoch is missed
        cells.listen(host.listen_cells())
        keys = host.send_keys
        for key in self._keys_used - keys:  # release the publishers of cells we left
            self.t.forget_publisher(key)
        self._keys_used = set(keys)
        self._send("ready", small_to_wire(self.name, st.epoch))

    def _host_of_epoch(self, data: bytes) -> AgentHost | None:
        """The host, if ``data`` is a valid one-field control frame naming its epoch."""
        try:
            (epoch,) = small_from_wire(data, 1)
        except BackplaneError:
            self.control_invalid += 1
            return None
        host = self.host
        return host if host is not None and epoch == host.epoch else None

    def _on_go(self, _key: str, data: bytes) -> None:
        host = self._host_of_epoch(data)
        if host is None or self.running:
            return
        self.running = True
        self._after_step(host.start())

    def _on_dead(self, _key: str, data: bytes) -> None:
        try:
            epoch, agents = small_from_wire(data, 2)
            gone = {int(a) for a in agents}
        except (BackplaneError, TypeError, ValueError, OverflowError):
            self.control_invalid += 1
            return
        host = self.host
        if host is not None and epoch == host.epoch:
            host.mark_dead(gone)
            self._poke()

    def _on_end(self, _key: str, data: bytes) -> None:
        host = self._host_of_epoch(data)
        if host is None:
            return
        epoch = host.epoch
        self._stop_waiting()
        # what the signed transport refused (forged or foreign frames) counts as rejected
        counters = dataclasses.replace(host.counters, frames_rejected=(
            host.counters.frames_rejected + self.t.rejected - self._rejected_reported))
        self._rejected_reported = self.t.rejected
        self._send("report", HostReport(self.name, epoch, host.phase, counters,
                                        self.t.counters.dropped, self.control_invalid,
                                        host.cpu_s, host.figures(),
                                        host.channel()).to_wire())

    def _stop_waiting(self) -> None:
        self.running = False
        for h in (self._timer, self._ready):
            if h is not None:
                h.cancel()
        self._timer = self._ready = None

    # -------------------------------------------------------------- radio
    def _on_radio(self, _key: str, data: bytes) -> None:
        host = self.host
        if host is None:
            return
        host.receive(data)
        if self.running:
            self._poke()

    def _publish(self, out: dict[str, list[bytes]]) -> None:
        for key, batch in batches(out):
            self.t.publish(key, batch)
        if self.loopback and self.host is not None:
            self.host.hear_own()  # what its cells would have brought back

    def _after_step(self, out: dict[str, list[bytes]]) -> None:
        """Report new commits, publish the phase's frames, start waiting for the next."""
        host = self.host
        assert host is not None and self.cfg is not None
        new = host.new_commits()
        if new:
            self._send("commit", commits_to_wire(self.name, host.epoch, [
                CommitRecord(a, c.action, c.wall_s, c.phase, c.rounds, c.critical_s,
                             c.message_s)
                for a, c in new]))
        if host.capped:
            return  # wait for the end
        if out:
            self._publish(out)
        elif host.idle:
            # every local agent has decided, sent nothing and waits for nobody (or there
            # is none): stepping on would only spin through empty phases until the end,
            # and a frame that comes in does not wake it either (every agent of it is deaf)
            self._quiet = True
            return
        self._arm(max(self.loop.time(), self._hold_end) + self.cfg.phase_timeout_s)
        # never step straight from here: a host whose agents wait for nobody would
        # recurse through its phases, and control messages (``end``) could not get in
        self._poke(soon=True)

    def _arm(self, deadline: float) -> None:
        """(Re)set the current phase's timeout to fire at ``deadline`` (loop time)."""
        host = self.host
        assert host is not None
        if self._timer is not None:
            self._timer.cancel()
        self._deadline = deadline
        self._timer = self.loop.call_at(deadline, self._advance, host.epoch, host.phase, True)

    def _on_hold(self, _key: str, data: bytes, signer: str) -> None:
        """A host holds its deliveries of a phase for ``wait_s`` more seconds of their
        emulated delay: its agents speak again only after that, and whoever waits on them
        (directly, or through hosts that wait on them) waits that long too. So no phase
        of this epoch times out before the phase timeout has passed after the latest hold
        announced: the timeout counts from the emulated delays, not from a fixed wall time.
        """
        host = self.host
        try:
            epoch, phase, wait = small_from_wire(data, 3)
            wait = float(wait)
            if (type(epoch) is not int or type(phase) is not int or not 0 <= wait <= 1e5
                    or (host is not None and not 0 <= phase < host.max_phases)):
                raise BackplaneError("not an epoch, a phase and a wait")
        except (BackplaneError, TypeError, ValueError):
            self.control_invalid += 1
            return
        # one hold per host and phase: a replayed one (it is signed) changes nothing
        if host is not None and epoch == host.epoch and (signer, phase) not in self._holds:
            self._holds.add((signer, phase))
            self._held_until(self.loop.time() + wait)

    def _held_until(self, end: float) -> None:
        """Some host's agents are silent until ``end``: push the timeout past it."""
        if end <= self._hold_end:
            return
        self._hold_end = end
        cfg = self.cfg
        if cfg is not None and self.running and self._timer is not None \
                and end + cfg.phase_timeout_s > self._deadline:
            self._arm(end + cfg.phase_timeout_s)

    def _poke(self, soon: bool = False) -> None:
        """Step now, soon, or when the last frame's emulated delay is over, once every
        expected frame of the phase is in."""
        host = self.host
        if host is None or not self.running or self._ready is not None or self._quiet:
            return
        due = host.ready_at()
        if due is None:
            return
        wait = due - self.loop.time()
        if wait > 0:
            self._ready = self.loop.call_later(wait, self._advance, host.epoch, host.phase, False)
            assert self.cfg is not None
            if wait > self.cfg.phase_timeout_s / 10 and self._held != (host.epoch, host.phase):
                # a hold its neighbours' timeouts do not allow for: tell them (once a phase)
                self._held = (host.epoch, host.phase)
                self._send("hold", small_to_wire(host.epoch, host.phase, wait))
                self._held_until(due)
        elif soon:
            self._ready = self.loop.call_soon(self._advance, host.epoch, host.phase, False)
        else:
            self._advance(host.epoch, host.phase, False)

    def _advance(self, epoch: int, phase: int, timed_out: bool) -> None:
        host = self.host
        if host is None or not self.running or (epoch, phase) != (host.epoch, host.phase):
            return
        if timed_out and self._timer is not None:
            # the timeout: a frame that came is never given up, it is waited out to its
            # emulated delay; only what has not come is (and then the phase has timed out)
            self._timer = None
            due = host.ready_at()
            if due is None:
                log.info("host %s: epoch %d phase %d timed out waiting for %s", self.name,
                         epoch, phase, sorted(host.waiting_for())[:10])
                due = host.give_up()
            else:
                timed_out = False
            wait = (due or 0.0) - self.loop.time()
            if wait > 0:
                if self._ready is not None:
                    self._ready.cancel()
                self._ready = self.loop.call_later(wait, self._advance, epoch, phase,
                                                   timed_out)
                return
        for h in (self._timer, self._ready):
            if h is not None:
                h.cancel()
        self._timer = self._ready = None
        self._after_step(host.step(timed_out=timed_out))

    def close(self) -> None:
        self._stop_waiting()
        if self._cells is not None:
            self._cells.close()
        for s in self._subs:
            s.close()
        self._token.close()
