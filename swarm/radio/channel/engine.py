"""The shared medium as a discrete-event simulation of one set of frames (a "world"):
802.11 DCF access (or ALOHA) at the senders and the PHY's reception at every station,
as ns-3 3.37's ``ChannelAccessManager``, ``Txop``, ``PhyEntity`` and
``InterferenceHelper`` do them (docs/channel.md, "The medium").

The event loop is ``kernel.simulate`` (compiled); this module prepares its arrays. Access
at one station:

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

import copy
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from swarm.radio.channel import airtime, compiled, slots
from swarm.radio.channel.profiles import RadioProfile
from swarm.rng import key_state

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]
B = NDArray[np.bool_]

DELIVERED, SNR, COLLISION, BURST, HALF_DUPLEX, QUEUE = 0, 1, 2, 3, 4, 5
INF = math.inf


@dataclass
class WorldInput:
    """The frames of one world (sorted canonically) and the stations they reach, as sparse
    rows: frame f reaches stations ``indices[indptr[f]:indptr[f + 1]]`` (sorted, its
    sender left out) with ``power_mw`` at or above the sensitivity and ``prop_s``."""

    sender: I64          # station index of each frame's sender
    sender_id: I64       # agent id of each frame's sender
    seq: I64             # the frame's rank among its sender's frames (for keyed draws)
    ready: F64
    airtime: F64
    station_id: I64      # agent id of each station
    indptr: I64
    indices: I64
    power_mw: F64        # per entry
    prop_s: F64          # per entry
    start: F64 | None = None   # given: reception only (no access)
    is_sender: B = field(default_factory=lambda: np.zeros(0, dtype=bool))
    station_x: F64 = field(default_factory=lambda: np.zeros(0))  # metres
    station_y: F64 = field(default_factory=lambda: np.zeros(0))
    #: the entries whose outcome is wanted (None: all); the others are decided only where
    #: they can change a wanted one
    asked: B | None = None


@dataclass
class WorldResult:
    start: F64
    dropped: B                 # never sent (queue limit / queue delay)
    delivered: B               # per entry of the input's rows
    cause: NDArray[np.int8]    # per entry


def _i64(a: NDArray[np.generic]) -> I64:
    return np.ascontiguousarray(a, dtype=np.int64)


def _f64(a: NDArray[np.generic]) -> F64:
    return np.ascontiguousarray(a, dtype=np.float64)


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

        self._fixed: dict[bool, tuple[I64, F64]] = {}

    def at(self, epoch: int, phase: int) -> Engine:
        """This engine for another (epoch, phase): the same profile and constants, the
        phase's own keys."""
        other = copy.copy(self)
        other.epoch, other.phase = epoch, phase
        return other

    # ------------------------------------------------------------------ public
    def _params(self, access: bool) -> tuple[I64, F64, NDArray[np.uint64]]:
        """The compiled loop's integer and float parameters (made once per engine and
        access flag: the loop only reads them), and its keys' hash states."""
        fixed = self._fixed.get(access)
        if fixed is None:
            fixed = self._fixed[access] = self._fixed_params(access)
        # the keyed draws the loop makes (swarm.rng's keys, hashed from these states)
        key = (self.epoch, self.phase)
        hkeys = np.array([key_state(self.seed, purpose, *key) for purpose in
                          ("rx-header", "rx-payload", "backoff", "backoff-queue")],
                         dtype=np.uint64)
        return fixed[0], fixed[1], hkeys

    def _fixed_params(self, access: bool) -> tuple[I64, F64]:
        p = self.p
        ip = np.array([int(access), int(p.kind == "lora"), self.mod[0],
                       {(1, 2): 1, (2, 3): 2, (3, 4): 3}[(self.mod[1], self.mod[2])],
                       p.csma.queue_frames, self.cw], dtype=np.int64)
        fp = np.zeros(20)
        fp[slots.P_WIN] = self.win
        fp[slots.P_PD_ON] = float(p.preamble_detection is not None)
        fp[slots.P_PD_RSSI] = self.pd_rssi_mw
        fp[slots.P_PD_THR] = self.pd_thr
        fp[slots.P_PRE], fp[slots.P_SIG] = self.pre, self.sig
        fp[slots.P_HDR_RATE], fp[slots.P_RATE] = self.hdr_rate_bps, self.rate_bps
        fp[slots.P_NOISE], fp[slots.P_CCA] = self.noise_mw, self.cca_mw
        fp[slots.P_SLOT], fp[slots.P_DIFS], fp[slots.P_EIFS] = self.slot, self.difs, self.eifs
        fp[slots.P_QDELAY] = p.csma.queue_delay_s
        fp[slots.P_CAP_ON] = float(self.capture_mw is not None)
        fp[slots.P_CAP_MW] = self.capture_mw or 0.0
        fp[slots.P_CAP_WIN] = self.capture_win
        fp[slots.P_BOUND] = self.prop_bound
        fp[slots.P_HDR_BITS] = math.floor(self.hdr_rate_bps * self.sig + 1e-6)
        fp[slots.P_LORA_FLOOR] = 10 ** (p.lora_floor_db / 10)
        return ip, fp

    def _pay_bits(self, air: F64) -> F64:
        return np.floor(self.rate_bps * (air - self.pre - self.sig) + 1e-6)

    def run(self, w: WorldInput) -> WorldResult:
        """Simulate the world: access (unless its start times are given) and reception at
        every station. Its frames are in the canonical order: each sender's frames
        together, senders by station index, then by ready time (``seq`` their rank)."""
        kernel = compiled.kernel()

        p = self.p
        nf, ns = len(w.sender), len(w.station_id)
        start = np.full(nf, INF) if w.start is None else w.start.astype(np.float64).copy()
        dropped = np.zeros(nf, dtype=bool)
        access = w.start is None and p.mac == "csma"
        if w.start is None and not access:
            start = self._aloha(w)
        indptr, si = w.indptr, w.indices
        fi = np.repeat(np.arange(nf), np.diff(indptr))
        q_indptr = np.zeros(ns + 1, dtype=np.int64)
        np.cumsum(np.bincount(w.sender, minlength=ns), out=q_indptr[1:])
        ip, fp, hkeys = self._params(access)
        delivered = np.zeros(len(si), dtype=bool)
        cause = np.full(len(si), SNR, dtype=np.int8)
        kernel.simulate(ip, fp, hkeys, _i64(w.sender), _i64(w.sender_id), _i64(w.seq),
                        _i64(w.station_id), _f64(w.ready), _f64(w.airtime), start, dropped,
                        self._pay_bits(_f64(w.airtime)), q_indptr, np.arange(nf, dtype=np.int64),
                        np.ascontiguousarray(w.is_sender, dtype=np.bool_), _i64(indptr), _i64(si),
                        _f64(w.power_mw), _f64(w.prop_s), delivered, cause,
                        np.ones(len(si), dtype=np.bool_) if w.asked is None
                        else np.ascontiguousarray(w.asked, dtype=np.bool_))
        cause[dropped[fi]] = QUEUE
        delivered &= ~dropped[fi]
        return WorldResult(start, dropped, delivered, cause)

    def access_tiles(self, w: WorldInput, tile_m: float, halo_m: float) -> tuple[F64, B]:
        """Start time and queue drop of every frame of the world (CSMA) by the access rule
        (docs/channel.md, "Locality"): each frame's from the simulation of its tile's
        window, the tile of side ``tile_m`` grown by ``halo_m``."""
        kernel = compiled.kernel()

        nf = len(w.sender)
        fx, fy = w.station_x[w.sender], w.station_y[w.sender]
        tkx = np.floor(fx / tile_m).astype(np.int64)
        tky = np.floor(fy / tile_m).astype(np.int64)
        by_tile = np.lexsort((np.arange(nf), tky, tkx)).astype(np.int64)
        kx, ky = tkx[by_tile], tky[by_tile]
        new = np.ones(nf, dtype=bool)
        new[1:] = (kx[1:] != kx[:-1]) | (ky[1:] != ky[:-1])
        first = np.flatnonzero(new)
        ut_ptr = np.append(first, nf).astype(np.int64)
        start = np.full(nf, INF)
        dropped = np.zeros(nf, dtype=bool)
        ip, fp, hkeys = self._params(True)
        kernel.access_tiles(ip, fp, hkeys, _i64(w.sender), _i64(w.sender_id), _i64(w.seq),
                            _i64(w.station_id), _f64(w.ready), _f64(w.airtime),
                            self._pay_bits(_f64(w.airtime)), _i64(w.indptr), _i64(w.indices),
                            _f64(w.power_mw), _f64(w.prop_s), _f64(w.station_x),
                            _f64(w.station_y), tkx, tky, by_tile, _i64(kx[first]),
                            _i64(ky[first]), ut_ptr, float(tile_m), float(halo_m), start,
                            dropped)
        return start, dropped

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
