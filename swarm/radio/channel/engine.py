"""The shared medium as a discrete-event simulation of one set of frames (a "world"):
802.11 DCF access (or ALOHA) at the senders and the PHY's reception at every station,
as ns-3 3.37's ``ChannelAccessManager``, ``Txop``, ``PhyEntity`` and
``InterferenceHelper`` do them (docs/channel.md, "The medium").

The loop is event-driven in Python; everything done for one frame at all the stations
that hear it is one numpy operation. Access at one station:

* a frame queued at a station with no frame in service, no backoff pending and an idle
  medium goes out after DIFS (the post-idle rule); with a busy medium it draws a backoff
  in ``[0, CWmin]``; after every transmission a new backoff is drawn;
* the backoff counts whole idle slots from ``max(backoff start, end of the last busy
  period + DIFS)`` (EIFS instead of DIFS after a reception that failed);
* a frame makes a station's medium busy from ``start + propagation + detection window``
  to its end at that station when its power there reaches the CCA threshold.

Reception at a station, per frame: the station must not be transmitting; it must not be
locked onto another frame (no capture unless the profile allows it); within the detection
window the strongest arrival wins; the preamble is detected if its power reaches the
minimum RSSI and its SINR the threshold; then the SIGNAL field (OFDM) and the payload pass
the error model chunk by chunk of constant interference (ns-3's chunk rule).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from swarm.radio.channel import airtime
from swarm.radio.channel.link import lora_success, nist_chunk_success
from swarm.radio.channel.profiles import RadioProfile
from swarm.rng import uniform_array

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]
B = NDArray[np.bool_]

DELIVERED, SNR, COLLISION, BURST, HALF_DUPLEX, QUEUE = 0, 1, 2, 3, 4, 5
INF = math.inf


@dataclass
class WorldInput:
    """The frames of one world (sorted canonically) and the stations they reach.

    ``power_mw[f, s]`` is frame f's received power at station s (0 where below the
    sensitivity, and at its own sender); ``prop_s[f, s]`` the propagation delay."""

    sender: I64          # station index of each frame's sender
    sender_id: I64       # agent id of each frame's sender
    seq: I64             # the frame's rank among its sender's frames (for keyed draws)
    ready: F64
    airtime: F64
    station_id: I64      # agent id of each station
    power_mw: F64        # (frames, stations)
    prop_s: F64          # (frames, stations)
    start: F64 | None = None   # given: reception only (no access)
    is_sender: B = field(default_factory=lambda: np.zeros(0, dtype=bool))


@dataclass
class WorldResult:
    start: F64
    dropped: B                 # never sent (queue limit / queue delay)
    delivered: B               # (frames, stations)
    cause: NDArray[np.int8]    # (frames, stations)


class Engine:
    """One simulation of a world under a profile; pure given its inputs and keys."""

    def __init__(self, profile: RadioProfile, seed: int, epoch: int, phase: int,
                 noise_mw: float, prop_bound_s: float) -> None:
        self.p = profile
        self.seed, self.epoch, self.phase = seed, epoch, phase
        self.noise_mw = noise_mw
        #: reception decisions are taken this long after the events they need (the longest
        #: propagation delay within the interference range): a constant of the profile, so
        #: that the order of decisions does not depend on which stations a world holds
        self.prop_bound = prop_bound_s
        pd = profile.preamble_detection
        self.win = (pd.window_us * 1e-6) if pd is not None else 0.0
        self.pd_thr = 10 ** (pd.threshold_db / 10) if pd is not None else 0.0
        self.pd_rssi_mw = 10 ** (pd.min_rssi_dbm / 10) if pd is not None else 0.0
        if profile.kind == "ofdm":
            pre, sig = airtime.ofdm_header_s(profile.width_mhz)
            self.pre, self.sig = pre, sig
            self.rate_bps = profile.rate_mbps * 1e6
            self.hdr_rate_bps = 6e6 * profile.width_mhz / 20.0
            self.mod = airtime.OFDM_MODULATION[airtime.ofdm_rate_key(profile.rate_mbps,
                                                                    profile.width_mhz)]
        else:
            self.pre, self.sig = 0.0, 0.0
            self.rate_bps = self.hdr_rate_bps = 0.0
            self.mod = (2, 1, 2)
        c = profile.capture
        self.capture_mw = 10 ** (c.margin_db / 10) if c is not None else None
        self.capture_win = (c.window_us * 1e-6) if c is not None else 0.0
        cs = profile.csma
        self.slot = cs.slot_us * 1e-6
        self.difs = cs.difs_s
        self.cw = cs.cw_min
        self.cca_mw = 10 ** (cs.cca_dbm / 10)
        if profile.kind == "ofdm" and cs.eifs:
            ack = float(airtime.ofdm_airtime_s(14, 6.0 * profile.width_mhz / 20.0,
                                               profile.width_mhz, profile.erp))
            self.eifs = cs.sifs_us * 1e-6 + ack + self.difs
        else:
            self.eifs = self.difs

    # ------------------------------------------------------------------ public
    def run(self, w: WorldInput) -> WorldResult:
        self.w = w
        nf, ns = w.power_mw.shape
        self.nf, self.ns = nf, ns
        self.delivered = np.zeros((nf, ns), dtype=bool)
        self.cause = np.full((nf, ns), SNR, dtype=np.int8)
        self.locked = np.zeros((nf, ns), dtype=bool)     # header passed, payload pending
        self.lost_lock = np.zeros((nf, ns), dtype=bool)  # captured away / aborted
        self.lock_end = np.full(ns, -INF)
        self.lock_frame = np.full(ns, -1, dtype=np.int64)
        self.lock_time = np.full(ns, -INF)
        self.dropped = np.zeros(nf, dtype=bool)
        self.start = np.full(nf, INF) if w.start is None else w.start.copy()
        self.maxprop = np.full(nf, self.prop_bound)
        self.heap: list[tuple[float, int, int, int]] = []
        self.counter = 0
        self.active: list[int] = []  # frames started and possibly still on the air
        # each station's last transmissions (start, end), newest first, for half duplex
        self.hist_s = np.full((ns, 3), INF)
        self.hist_e = np.full((ns, 3), -INF)
        self.maxprop_all = float(self.maxprop.max()) if nf else 0.0
        self.max_air = float(w.airtime.max()) if nf else 0.0
        access = w.start is None and self.p.mac == "csma"
        if w.start is None and self.p.mac in ("aloha", "none"):
            self._aloha()
        if not access:
            for f in np.argsort(self.start, kind="stable"):
                if not self.dropped[f] and math.isfinite(self.start[f]):
                    self._push(float(self.start[f]), self.START, int(f))
        if access:
            self._csma_setup()
        self._loop(access)
        return WorldResult(self.start, self.dropped, self.delivered, self.cause)

    # ------------------------------------------------------------------ events
    def _push(self, t: float, kind: int, f: int) -> None:
        self.counter += 1
        heapq.heappush(self.heap, (t, kind, self.counter, f))

    # kinds, in the order they are taken at one instant
    RXEND, DETECT, TXEND, START, READY = 0, 1, 2, 3, 4

    def _on_air(self, f: int) -> None:
        """Frame f starts at self.start[f]: schedule its reception events."""
        t = float(self.start[f])
        s = int(self.w.sender[f])
        self.hist_s[s, 1:] = self.hist_s[s, :-1]
        self.hist_e[s, 1:] = self.hist_e[s, :-1]
        self.hist_s[s, 0] = t
        self.hist_e[s, 0] = t + float(self.w.airtime[f])
        if self.lock_end[s] > t:  # a station that transmits stops receiving
            g = int(self.lock_frame[s])
            if g >= 0 and self.locked[g, s]:
                self.locked[g, s] = False
                self.lost_lock[g, s] = True
                self.cause[g, s] = HALF_DUPLEX
            self.lock_end[s] = t
        self.active.append(f)
        mp = float(self.maxprop[f])
        self._push(t + self.win + mp, self.DETECT, f)
        self._push(t + float(self.w.airtime[f]) + mp, self.RXEND, f)

    def _loop(self, access: bool) -> None:
        heap = self.heap
        while True:
            t_heap = heap[0][0] if heap else INF
            if access and self.n_req:
                s = int(np.argmin(self.acc))
                t_acc = float(self.acc[s])
            else:
                s, t_acc = -1, INF
            if t_heap == INF and t_acc == INF:
                return
            if t_heap <= t_acc:
                t, kind, _, f = heapq.heappop(heap)
                if kind == self.DETECT:
                    self._detect(f)
                elif kind == self.RXEND:
                    self._rxend(f, access)
                elif kind == self.TXEND:
                    self._txend(f, t)
                elif kind == self.START:
                    self._on_air(f)
                else:
                    self._ready(f, t)
            else:
                self._transmit(s, t_acc)

    # ------------------------------------------------------------------ ALOHA
    def _aloha(self) -> None:
        w = self.w
        dc = self.p.aloha.duty_cycle if self.p.mac == "aloha" else 1.0
        free: dict[int, float] = {}
        for f in np.lexsort((w.seq, w.ready, w.sender)):
            s = int(w.sender[f])
            t = max(float(w.ready[f]), free.get(s, -INF))
            self.start[f] = t
            free[s] = t + float(w.airtime[f]) / dc

    # ------------------------------------------------------------------ CSMA/CA
    def _csma_setup(self) -> None:
        ns = self.ns
        self.slots = np.zeros(ns, dtype=np.int64)
        self.bstart = np.full(ns, -INF)
        self.gstart = np.full(ns, -INF)
        self.req = np.zeros(ns, dtype=bool)
        self.n_req = 0
        self.acc = np.full(ns, INF)
        self.cs_on = np.full(ns, -INF)
        self.cs_end = np.full(ns, -INF)
        self.tx_end = np.full(ns, -INF)
        self.queue: dict[int, list[int]] = {}
        self.qpos: dict[int, int] = {}
        self.arrived: dict[int, int] = {}
        self.serving = np.full(ns, -1, dtype=np.int64)
        order = np.lexsort((self.w.seq, self.w.ready, self.w.sender))
        for f in order:
            self.queue.setdefault(int(self.w.sender[f]), []).append(int(f))
        for f in order:
            self._push(float(self.w.ready[f]), self.READY, int(f))

    def _draw_backoff(self, f: int, purpose: str) -> int:
        u = float(uniform_array(self.seed, purpose, int(self.w.sender_id[f]), self.epoch,
                                self.phase, int(self.w.seq[f])))
        return int(u * (self.cw + 1))

    def _update_backoff(self, s: int, t: float) -> None:
        r = max(self.bstart[s], self.gstart[s])
        if t > r and self.slots[s] > 0:
            n = min(int((t - r) / self.slot + 1e-9), int(self.slots[s]))
            self.slots[s] -= n
            self.bstart[s] = r + n * self.slot

    def _request(self, s: int) -> None:
        if not self.req[s]:
            self.req[s] = True
            self.n_req += 1
        self.acc[s] = max(self.bstart[s], self.gstart[s]) + self.slots[s] * self.slot

    def _drop(self, f: int) -> None:
        self.dropped[f] = True
        self.cause[f, :] = QUEUE

    def _next_in_queue(self, s: int, t: float) -> int:
        """The station's next frame to serve (dropping those queued too long)."""
        q = self.queue[s]
        i = self.qpos.get(s, 0)
        limit = self.p.csma.queue_delay_s
        while i < len(q) and self.w.ready[q[i]] <= t:
            f = q[i]
            i += 1
            if self.dropped[f]:
                continue
            if t - self.w.ready[f] > limit:
                self._drop(f)
                continue
            self.qpos[s] = i
            return f
        self.qpos[s] = i
        return -1

    def _ready(self, f: int, t: float) -> None:
        s = int(self.w.sender[f])
        if self.serving[s] >= 0:
            # queued behind the frame in service; a full queue drops the newcomer
            self.arrived[s] = self.arrived.get(s, 0) + 1
            if self.arrived[s] - self.qpos.get(s, 0) > self.p.csma.queue_frames:
                self._drop(f)
            return
        self.arrived[s] = self.arrived.get(s, 0) + 1
        g = self._next_in_queue(s, t)
        if g < 0:
            return
        self.serving[s] = g
        self._update_backoff(s, t)
        if self.slots[s] == 0:
            busy = (self.cs_on[s] <= t < self.cs_end[s]) or self.tx_end[s] > t \
                or self.lock_end[s] > t
            if busy:
                self.slots[s] = self._draw_backoff(g, "backoff-queue")
                self.bstart[s] = t
            else:
                self.bstart[s] = t + self.difs
        self._request(s)

    def _transmit(self, s: int, t: float) -> None:
        f = int(self.serving[s])
        self.req[s] = False
        self.n_req -= 1
        self.acc[s] = INF
        self.start[f] = t
        end = t + float(self.w.airtime[f])
        self.tx_end[s] = end
        self.gstart[s] = max(self.gstart[s], end + self.difs)
        self._push(end, self.TXEND, f)
        self._on_air(f)
        # carrier sense at the other senders
        p = self.w.power_mw[f]
        hear = np.flatnonzero((p >= self.cca_mw) & self.w.is_sender)
        hear = hear[hear != s]
        if len(hear):
            prop = self.w.prop_s[f, hear]
            self._busy(hear, t + prop + self.win, t + prop + float(self.w.airtime[f]))

    def _busy(self, st: I64, on: F64, end: F64) -> None:
        """Stations ``st`` sense the medium busy from ``on`` to ``end``."""
        acc = self.acc[st]
        r = np.maximum(self.bstart[st], self.gstart[st])
        slots = self.slots[st]
        hit = on < acc
        n = np.where(hit & (on > r), np.floor((on - r) / self.slot + 1e-9), 0.0)
        n = np.minimum(n, slots).astype(np.int64)
        self.slots[st] = slots - n
        self.bstart[st] = np.where(n > 0, r + n * self.slot, self.bstart[st])
        self.gstart[st] = np.maximum(self.gstart[st], end + self.difs)
        new_block = on > self.cs_end[st]
        self.cs_on[st] = np.where(new_block, on, self.cs_on[st])
        self.cs_end[st] = np.maximum(self.cs_end[st], end)
        req = self.req[st] & hit
        if req.any():
            sr = st[req]
            self.acc[sr] = np.maximum(self.bstart[sr], self.gstart[sr]) \
                + self.slots[sr] * self.slot

    def _txend(self, f: int, t: float) -> None:
        s = int(self.w.sender[f])
        self.slots[s] = self._draw_backoff(f, "backoff")
        self.bstart[s] = t
        self.serving[s] = -1
        g = self._next_in_queue(s, t)
        if g >= 0:
            self.serving[s] = g
            self._request(s)

    # ------------------------------------------------------------------ reception
    def _overlapping(self, f: int) -> list[int]:
        """Frames other than f that may overlap f at some station (started, not long over)."""
        t0 = float(self.start[f])
        t1 = t0 + float(self.w.airtime[f]) + float(self.maxprop[f])
        keep, out = [], []
        now_floor = t0 - 2 * float(self.maxprop.max() if len(self.maxprop) else 0.0)
        for g in self.active:
            sg = float(self.start[g])
            eg = sg + float(self.w.airtime[g]) + float(self.maxprop[g])
            if eg >= now_floor:
                keep.append(g)
            if g != f and sg <= t1 and eg >= t0:
                out.append(g)
        self.active = keep
        return out

    def _stations(self, f: int) -> I64:
        st = np.flatnonzero(self.w.power_mw[f] > 0)
        return st[st != int(self.w.sender[f])]

    def _own_tx_overlap(self, st: I64, a0: F64, a1: F64) -> B:
        """Stations that transmit at some time in [a0, a1] (half duplex)."""
        hs, he = self.hist_s[st], self.hist_e[st]
        return np.asarray(((hs <= a1[:, None]) & (he > a0[:, None])).any(axis=1))

    def _detect(self, f: int) -> None:
        w = self.w
        st = self._stations(f)
        if not len(st):
            return
        t = float(self.start[f])
        a = t + w.prop_s[f, st]
        win_end = a + self.win
        pf = w.power_mw[f, st]
        others = self._overlapping(f)
        tx = self._own_tx_overlap(st, a, win_end)
        if others:
            og = np.asarray(others, dtype=np.int64)
            pg = w.power_mw[np.ix_(og, st)]
            ag = self.start[og][:, None] + w.prop_s[np.ix_(og, st)]
            eg = ag + w.airtime[og][:, None]
            on_air = (ag < win_end) & (eg >= win_end)
            interf = (pg * on_air).sum(axis=0)
            stronger_later = ((ag > a) & (ag <= win_end) & (pg > pf)).any(axis=0)
        else:
            interf = np.zeros(len(st))
            stronger_later = np.zeros(len(st), dtype=bool)
        # locked onto an earlier frame (unless this one captures it)
        busy = self.lock_end[st] > a
        if self.capture_mw is not None and busy.any():
            cur = self.lock_frame[st]
            pcur = np.where(cur >= 0, w.power_mw[np.maximum(cur, 0), st], INF)
            cap = busy & (pf > pcur * self.capture_mw) & (a - self.lock_time[st] <= self.capture_win)
            if cap.any():
                cs_ = st[cap]
                self.lost_lock[self.lock_frame[cs_], cs_] = True
                self.locked[self.lock_frame[cs_], cs_] = False
                self.cause[self.lock_frame[cs_], cs_] = COLLISION
                self.lock_end[cs_] = -INF
                busy = busy & ~cap
        snr = pf / (self.noise_mw + interf)
        if self.p.preamble_detection is not None:
            ok_pd = (pf >= self.pd_rssi_mw) & (snr >= self.pd_thr)
        else:
            ok_pd = np.ones(len(st), dtype=bool)
        ok = ~tx & ~busy & ~stronger_later & ok_pd
        cause = np.where(tx, HALF_DUPLEX,
                         np.where(busy | stronger_later | (interf > 0), COLLISION, SNR))
        self.cause[f, st] = np.where(ok, SNR, cause).astype(np.int8)
        if not ok.any():
            return
        sl = st[ok]
        al = a[ok]
        if self.p.kind == "ofdm":
            # the SIGNAL field: 24 bits at the header rate, chunk by chunk
            psr = self._chunks(f, sl, al + self.pre, al + self.pre + self.sig, others,
                               self.hdr_rate_bps, (2, 1, 2))
            u = uniform_array(self.seed, "rx-header", int(w.sender_id[f]), w.station_id[sl],
                              self.epoch, self.phase, int(w.seq[f]))
            hdr_ok = u < psr
        else:
            hdr_ok = np.ones(len(sl), dtype=bool)
        end_lock = np.where(hdr_ok, al + w.airtime[f], al + self.pre + self.sig)
        self.lock_end[sl] = end_lock
        self.lock_frame[sl] = f
        self.lock_time[sl] = al + self.win
        self.locked[f, sl] = hdr_ok
        if not hdr_ok.all():
            bad = sl[~hdr_ok]
            self.cause[f, bad] = np.where(interf[ok][~hdr_ok] > 0, COLLISION, SNR)
        # a locked frame keeps the receiving sender busy even below the CCA threshold
        if self.p.mac == "csma" and hasattr(self, "acc"):
            weak = (pf[ok] < self.cca_mw) & self.w.is_sender[sl]
            if weak.any():
                self._busy(sl[weak], al[weak] + self.win, end_lock[weak])

    def _chunks(self, f: int, st: I64, t0: F64, t1: F64, others: list[int], rate: float,
                mod: tuple[int, int, int]) -> F64:
        """Success probability of the bits sent in [t0, t1] at stations ``st`` (per
        station windows), interference constant between the changes (ns-3's chunks)."""
        w = self.w
        pf = w.power_mw[f, st]
        if not others:
            nbits = np.floor(rate * (t1 - t0) + 1e-6)
            return nist_chunk_success(pf / self.noise_mw, nbits, mod[0], (mod[1], mod[2]))
        og = np.asarray(others, dtype=np.int64)
        pg = w.power_mw[np.ix_(og, st)]                       # (c, k)
        ag = self.start[og][:, None] + w.prop_s[np.ix_(og, st)]
        eg = ag + w.airtime[og][:, None]
        cuts = np.concatenate([t0[None, :], t1[None, :], np.clip(ag, t0, t1),
                               np.clip(eg, t0, t1)], axis=0)  # (2c+2, k)
        cuts.sort(axis=0)
        lo, hi = cuts[:-1], cuts[1:]                            # (m, k)
        mid = 0.5 * (lo + hi)
        on = (ag[None, :, :] <= mid[:, None, :]) & (eg[None, :, :] > mid[:, None, :])
        interf = (pg[None, :, :] * on).sum(axis=1)              # (m, k)
        nbits = np.floor(rate * (hi - lo) + 1e-6)
        csr = nist_chunk_success(pf[None, :] / (self.noise_mw + interf), nbits, mod[0],
                                 (mod[1], mod[2]))
        return np.asarray(np.prod(csr, axis=0))

    def _rxend(self, f: int, access: bool) -> None:
        w = self.w
        st = np.flatnonzero(self.locked[f])
        if not len(st):
            return
        t = float(self.start[f])
        a = t + w.prop_s[f, st]
        end = a + w.airtime[f]
        others = self._overlapping(f)
        tx = self._own_tx_overlap(st, a, end)
        pf = w.power_mw[f, st]
        if others:
            og = np.asarray(others, dtype=np.int64)
            pg = w.power_mw[np.ix_(og, st)]
            ag = self.start[og][:, None] + w.prop_s[np.ix_(og, st)]
            eg = ag + w.airtime[og][:, None]
            overlap = np.clip(np.minimum(eg, end[None, :]) - np.maximum(ag, a[None, :]), 0, None)
            has_int = ((overlap > 0) & (pg > 0)).any(axis=0)
            energy = (pg * overlap).sum(axis=0)
        else:
            has_int = np.zeros(len(st), dtype=bool)
            energy = np.zeros(len(st))
        if self.p.kind == "ofdm":
            psr = self._chunks(f, st, a + self.pre + self.sig, end, others, self.rate_bps,
                               self.mod)
            u = uniform_array(self.seed, "rx-payload", int(w.sender_id[f]), w.station_id[st],
                              self.epoch, self.phase, int(w.seq[f]))
            ok = u < psr
        else:
            snr_db = 10 * np.log10(pf / self.noise_mw)
            ok = lora_success(snr_db, self.p.lora_floor_db) > 0
            if self.capture_mw is not None:
                ok &= ~has_int | (pf * w.airtime[f] >= self.capture_mw * energy)
            else:
                ok &= ~has_int
        ok &= ~tx & ~self.lost_lock[f, st]
        self.delivered[f, st] = ok
        cause = np.where(tx, HALF_DUPLEX,
                         np.where(has_int | self.lost_lock[f, st], COLLISION, SNR))
        self.cause[f, st] = np.where(ok, DELIVERED, cause).astype(np.int8)
        self.locked[f, st] = False
        if access and self.p.mac == "csma":
            failed = ~ok & ~tx & w.is_sender[st]
            if failed.any() and self.eifs > self.difs:
                sf = st[failed]
                g_new = end[failed] + self.eifs
                self.gstart[sf] = np.maximum(self.gstart[sf], g_new)
                req = self.req[sf]
                if req.any():
                    sr = sf[req]
                    self.acc[sr] = np.maximum(self.bstart[sr], self.gstart[sr]) \
                        + self.slots[sr] * self.slot
