"""The shared medium as a discrete-event simulation of one set of frames (a "world"):
802.11 DCF access (or ALOHA) at the senders and the PHY's reception at every station,
as ns-3 3.37's ``ChannelAccessManager``, ``Txop``, ``PhyEntity`` and
``InterferenceHelper`` do them (docs/channel.md, "The medium").

What every (frame, station) pair would do alone is computed here with numpy, once per
world; the event loop itself is ``kernel.simulate`` (compiled). Access at one station:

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

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from swarm.radio.channel import airtime
from swarm.radio.channel.link import nist_chunk_success
from swarm.radio.channel.profiles import RadioProfile
from swarm.rng import uniform_prefixed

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
        from swarm.radio.channel import kernel  # here: only a running medium compiles it

        p = self.p
        nf, ns = w.power_mw.shape
        start = np.full(nf, INF) if w.start is None else w.start.astype(np.float64).copy()
        dropped = np.zeros(nf, dtype=bool)
        access = w.start is None and p.mac == "csma"
        if w.start is None and not access:
            start = self._aloha(w)
        inr = w.power_mw > 0
        fi, si = np.nonzero(inr)            # row-major: stations sorted within each frame
        indptr = np.zeros(nf + 1, dtype=np.int64)
        np.cumsum(np.bincount(fi, minlength=nf), out=indptr[1:])
        pw = w.power_mw[fi, si]
        prop = w.prop_s[fi, si]
        pd0, hdr0, ok0, u_hdr, u_pay = self._alone(w, fi, si, pw)
        order = np.lexsort((w.seq, w.ready, w.sender))
        q_indptr = np.zeros(ns + 1, dtype=np.int64)
        np.cumsum(np.bincount(w.sender, minlength=ns), out=q_indptr[1:])
        key = (self.epoch, self.phase)
        if p.mac == "csma":
            u1 = uniform_prefixed(self.seed, "backoff", key, w.sender_id, w.seq)
            u2 = uniform_prefixed(self.seed, "backoff-queue", key, w.sender_id, w.seq)
            bo_after = (u1 * (self.cw + 1)).astype(np.int64)
            bo_queue = (u2 * (self.cw + 1)).astype(np.int64)
        else:
            bo_after = bo_queue = np.zeros(nf, dtype=np.int64)
        ip = np.array([int(access), int(p.kind == "lora"), self.mod[0],
                       {(1, 2): 1, (2, 3): 2, (3, 4): 3}[(self.mod[1], self.mod[2])],
                       p.csma.queue_frames], dtype=np.int64)
        fp = np.zeros(18)
        fp[kernel.P_WIN] = self.win
        fp[kernel.P_PD_ON] = float(p.preamble_detection is not None)
        fp[kernel.P_PD_RSSI] = self.pd_rssi_mw
        fp[kernel.P_PD_THR] = self.pd_thr
        fp[kernel.P_PRE], fp[kernel.P_SIG] = self.pre, self.sig
        fp[kernel.P_HDR_RATE], fp[kernel.P_RATE] = self.hdr_rate_bps, self.rate_bps
        fp[kernel.P_NOISE], fp[kernel.P_CCA] = self.noise_mw, self.cca_mw
        fp[kernel.P_SLOT], fp[kernel.P_DIFS], fp[kernel.P_EIFS] = self.slot, self.difs, self.eifs
        fp[kernel.P_QDELAY] = p.csma.queue_delay_s
        fp[kernel.P_CAP_ON] = float(self.capture_mw is not None)
        fp[kernel.P_CAP_MW] = self.capture_mw or 0.0
        fp[kernel.P_CAP_WIN] = self.capture_win
        fp[kernel.P_BOUND] = self.prop_bound
        delivered = np.zeros(len(fi), dtype=bool)
        cause = np.full(len(fi), SNR, dtype=np.int8)
        kernel.simulate(ip, fp, w.sender.astype(np.int64), w.ready.astype(np.float64),
                        w.airtime.astype(np.float64), start, dropped, bo_after, bo_queue,
                        q_indptr, order.astype(np.int64)[np.argsort(w.sender[order],
                                                                    kind="stable")],
                        w.is_sender.astype(np.bool_), indptr, si.astype(np.int64), pw, prop,
                        pd0, hdr0, ok0, u_hdr, u_pay, delivered, cause)
        d_full = np.zeros((nf, ns), dtype=bool)
        c_full = np.full((nf, ns), SNR, dtype=np.int8)
        d_full[fi, si] = delivered
        c_full[fi, si] = cause
        c_full[dropped, :] = QUEUE
        return WorldResult(start, dropped, d_full, c_full)

    def _alone(self, w: WorldInput, fi: I64, si: I64, pw: F64
               ) -> tuple[B, B, B, F64, F64]:
        """What each (frame, station) pair does alone: preamble detection, and the SIGNAL
        field's and the payload's keyed success without interference; and the draws."""
        p = self.p
        snr = pw / self.noise_mw
        key = (self.epoch, self.phase)
        sid, seq, stid = w.sender_id[fi], w.seq[fi], w.station_id[si]
        u_hdr = uniform_prefixed(self.seed, "rx-header", key, sid, seq, stid)
        u_pay = uniform_prefixed(self.seed, "rx-payload", key, sid, seq, stid)
        if p.kind == "ofdm":
            pd = np.ones(len(pw), dtype=bool) if p.preamble_detection is None else (
                (pw >= self.pd_rssi_mw) & (snr >= self.pd_thr))
            hdr_bits = math.floor(self.hdr_rate_bps * self.sig + 1e-6)
            hdr_p = nist_chunk_success(snr, hdr_bits, 2, (1, 2))
            pay_bits = np.floor(self.rate_bps * (w.airtime[fi] - self.pre - self.sig) + 1e-6)
            pay_p = nist_chunk_success(snr, pay_bits, self.mod[0], (self.mod[1], self.mod[2]))
            hdr0 = pd & (u_hdr < hdr_p)
            ok0 = hdr0 & (u_pay < pay_p)
        else:
            pd = np.ones(len(pw), dtype=bool)
            hdr0 = pd
            with np.errstate(divide="ignore"):
                ok0 = 10 * np.log10(snr) >= p.lora_floor_db
        return pd, hdr0, ok0, u_hdr, u_pay

    def _aloha(self, w: WorldInput) -> F64:
        """ALOHA: each frame goes out when ready, after its sender's previous frame and the
        silence the duty cycle asks after it."""
        dc = self.p.aloha.duty_cycle if self.p.mac == "aloha" else 1.0
        start = np.full(len(w.sender), INF)
        free: dict[int, float] = {}
        for f in np.lexsort((w.seq, w.ready, w.sender)).tolist():
            s = int(w.sender[f])
            t = max(float(w.ready[f]), free.get(s, -INF))
            start[f] = t
            free[s] = t + float(w.airtime[f]) / dc
        return start
