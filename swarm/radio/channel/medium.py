"""The shared medium (docs/channel.md, "The medium" and "Locality"): which frames of a
phase reach which receivers, and when.

``Medium.run`` takes one phase's frames (senders, true positions in metres, body bytes,
ready times) and the receivers, and returns for every (frame, receiver) pair asked whether
the frame was delivered, why not, when it went on the air and when its reception ended.
It is pure: the same inputs and seed give the same outcome whatever the input order, and
every draw is keyed by (seed, purpose, ids, epoch, phase).

Locality. A frame's start time is decided by the exact simulation (``engine``) of the
frames whose senders lie in its *access window*: the square tile of side
``access_tile_m`` (a grid anchored at the origin) that holds its sender, grown by
``access_halo_m`` on every side. Reception at a receiver then depends on the frames within
``interference_range_m`` of it. So a host that knows every frame within
``knowledge_range_m() = I + sqrt(2) (tile + halo)`` of its receivers computes exactly the
outcomes of a host that knows them all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from swarm.radio.channel import budget
from swarm.radio.channel.bursts import burst_delivered
from swarm.radio.channel.engine import BURST, DELIVERED, QUEUE, SNR, Engine, WorldInput
from swarm.radio.channel.link import (
    LIGHT_M_S,
    dbm_to_mw,
    fading_gain,
    log_distance_loss_db,
    noise_dbm,
    shadowing_db,
)
from swarm.radio.channel.profiles import RadioProfile, load_profile
from swarm.rng import uniform_array

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]

#: the access window's halo and tile, in interference ranges
HALO_RANGES = 2.0
TILE_RANGES = 6.0


@dataclass(frozen=True)
class Transmissions:
    """One phase's frames on the air near the receivers (aligned arrays)."""

    sender: I64
    x_m: F64
    y_m: F64
    nbytes: I64
    ready_s: F64
    #: transmit power of each frame (dBm); None: the profile's
    tx_power_dbm: F64 | None = None


@dataclass(frozen=True)
class Receivers:
    receiver: I64
    x_m: F64
    y_m: F64


class Outcome(NamedTuple):
    """One row per (transmission, receiver) pair asked."""

    tx: I64
    receiver: I64
    delivered: NDArray[np.bool_]
    cause: NDArray[np.int8]
    start_s: F64
    end_s: F64


#: what Outcome.cause means
CAUSES = {0: "delivered", 1: "path loss or fading (SNR)", 2: "collision (SINR with interferers)",
          3: "burst (Gilbert-Elliott)", 4: "receiver was transmitting (half duplex)",
          5: "duty cycle or queue"}


def _arr(x: object, dtype: type, name: str, n: int | None = None) -> NDArray[np.generic]:
    a: NDArray[np.generic] = np.asarray(x, dtype=dtype).reshape(-1)
    if n is not None and len(a) != n:
        raise ValueError(f"{name}: {len(a)} values for {n} frames")
    if dtype is np.float64 and not np.isfinite(a).all():
        raise ValueError(f"{name}: every value must be a finite number")
    return a


class Medium:
    """The channel of one profile and seed, for any phase's frames."""

    def __init__(self, profile: RadioProfile | str | dict[str, Any], seed: int) -> None:
        self.profile = load_profile(profile)
        if self.profile.kind == "ideal":
            raise ValueError("the ideal radio has no medium: it is swarm.radio.model's disc")
        self.seed = int(seed)
        p = self.profile
        self.noise_dbm = noise_dbm(p.bandwidth_hz, p.noise_figure_db)
        self.noise_mw = float(dbm_to_mw(self.noise_dbm))
        self._range = budget.reach_m(p, p.sensitivity_dbm)

    # ------------------------------------------------------------------ ranges
    def interference_range_m(self, tx_power_dbm: float | None = None) -> float:
        """Beyond it a frame arrives below the sensitivity (with the most shadowing and
        fading can add): it cannot change any outcome at a receiver."""
        if tx_power_dbm is None:
            return self._range
        return budget.reach_m(self.profile, self.profile.sensitivity_dbm, tx_power_dbm)

    def carrier_sense_range_m(self, tx_power_dbm: float | None = None) -> float:
        """How far a frame can make a sender's medium busy (0 for ALOHA)."""
        if self.profile.mac != "csma":
            return 0.0
        return budget.reach_m(self.profile, self.profile.csma.cca_dbm, tx_power_dbm)

    def access_halo_m(self, tx_power_dbm: float | None = None) -> float:
        return HALO_RANGES * self.interference_range_m(tx_power_dbm)

    def access_tile_m(self, tx_power_dbm: float | None = None) -> float:
        return TILE_RANGES * self.interference_range_m(tx_power_dbm)

    def knowledge_range_m(self, tx_power_dbm: float | None = None) -> float:
        """A host that knows every frame sent within this distance of its receivers gets
        the same outcomes as one that knows all frames."""
        i = self.interference_range_m(tx_power_dbm)
        if self.profile.mac != "csma":
            return i
        return i + math.sqrt(2.0) * (self.access_tile_m(tx_power_dbm)
                                     + self.access_halo_m(tx_power_dbm))

    def broadcast_jitter_s(self, epoch: int, phase: int, sender: I64) -> F64:
        """The keyed jitter (uniform in [0, broadcast_jitter_s)) the swarm's phases add to
        each frame's ready time (RFC 5148 style)."""
        s = np.asarray(sender, dtype=np.int64)
        j = self.profile.broadcast_jitter_s
        if j <= 0:
            return np.zeros(len(s))
        return np.asarray(uniform_array(self.seed, "broadcast-jitter", s, epoch, phase) * j)

    # ------------------------------------------------------------------ run
    def run(self, epoch: int, phase: int, tx: Transmissions, rx: Receivers,
            pairs: tuple[I64, I64] | None = None) -> Outcome:
        """The fate of every (tx index, receiver index) pair in ``pairs`` (None: every
        frame at every receiver other than its sender)."""
        p = self.profile
        n = len(np.asarray(tx.sender).reshape(-1))
        sender = _arr(tx.sender, np.int64, "sender", n).astype(np.int64)
        xs = _arr(tx.x_m, np.float64, "x_m", n).astype(np.float64)
        ys = _arr(tx.y_m, np.float64, "y_m", n).astype(np.float64)
        nbytes = _arr(tx.nbytes, np.int64, "nbytes", n).astype(np.int64)
        ready = _arr(tx.ready_s, np.float64, "ready_s", n).astype(np.float64)
        if (nbytes < 0).any():
            raise ValueError("nbytes: a frame's body cannot have a negative size")
        txp = (np.full(n, p.tx_power_dbm) if tx.tx_power_dbm is None
               else _arr(tx.tx_power_dbm, np.float64, "tx_power_dbm", n).astype(np.float64))
        m = len(np.asarray(rx.receiver).reshape(-1))
        rid = _arr(rx.receiver, np.int64, "receiver", m).astype(np.int64)
        rxx = _arr(rx.x_m, np.float64, "receiver x_m", m).astype(np.float64)
        rxy = _arr(rx.y_m, np.float64, "receiver y_m", m).astype(np.float64)
        if len(np.unique(rid)) != m:
            raise ValueError("receiver: an agent is listed twice")

        # canonical order of the frames: by sender, ready time, size (input order is free)
        order = np.lexsort((txp, nbytes, ready, sender))
        inv = np.empty(n, dtype=np.int64)
        inv[order] = np.arange(n)
        s_c, x_c, y_c = sender[order], xs[order], ys[order]
        b_c, r_c, p_c = nbytes[order], ready[order], txp[order]
        first = np.ones(n, dtype=bool)
        first[1:] = s_c[1:] != s_c[:-1]
        grp = np.cumsum(first) - 1
        starts = np.flatnonzero(first)
        seq = np.arange(n) - starts[grp]
        if n and ((x_c != x_c[starts][grp]) | (y_c != y_c[starts][grp])).any():
            raise ValueError("x_m, y_m: a sender's frames of one call must share its position")

        # stations: every sender and every receiver, by agent id
        ids = np.unique(np.concatenate([s_c, rid]))
        sx = np.full(len(ids), np.nan)
        sy = np.full(len(ids), np.nan)
        si = np.searchsorted(ids, s_c)
        sx[si], sy[si] = x_c, y_c
        ri = np.searchsorted(ids, rid)
        both = ~np.isnan(sx[ri])
        if ((sx[ri][both] != rxx[both]) | (sy[ri][both] != rxy[both])).any():
            raise ValueError("receiver x_m, y_m: an agent is at two places at once")
        sx[ri[~both]], sy[ri[~both]] = rxx[~both], rxy[~both]
        is_sender = np.zeros(len(ids), dtype=bool)
        is_sender[si] = True

        airtime = np.asarray(p.airtime_s(b_c), dtype=np.float64) if n else np.zeros(0)
        start, dropped, deliv, cause = self._simulate(
            epoch, phase, si, s_c, seq, r_c, airtime, p_c, ids, sx, sy, is_sender)

        if pairs is None:
            ti = np.repeat(np.arange(n), m)
            rj = np.tile(np.arange(m), n)
            keep = sender[ti] != rid[rj]
            ti, rj = ti[keep], rj[keep]
        else:
            ti = _arr(pairs[0], np.int64, "pairs").astype(np.int64)
            rj = _arr(pairs[1], np.int64, "pairs", len(ti)).astype(np.int64)
            if len(ti) and (ti.min() < 0 or ti.max() >= n or rj.min() < 0 or rj.max() >= m):
                raise ValueError("pairs: an index is out of range")
        fc = inv[ti]
        col = ri[rj]
        d_ok = deliv[fc, col] if len(fc) else np.zeros(0, dtype=bool)
        c_ok = cause[fc, col] if len(fc) else np.zeros(0, dtype=np.int8)
        self_pair = s_c[fc] == rid[rj]
        d_ok = d_ok & ~self_pair
        if p.bursts is not None and d_ok.any():
            k = np.flatnonzero(d_ok)
            through = burst_delivered(p.bursts, self.seed, epoch, phase, s_c[fc[k]], rid[rj[k]],
                                      seq[fc[k]], start[fc[k]])
            d_ok[k[~through]] = False
            c_ok = c_ok.copy()
            c_ok[k[~through]] = BURST
        st = start[fc].copy()
        dist = np.hypot(sx[si[fc]] - sx[col], sy[si[fc]] - sy[col])
        en = st + airtime[fc] + dist / LIGHT_M_S
        dr = dropped[fc]
        st[dr] = np.nan
        en[dr] = np.nan
        c_ok = np.where(dr, QUEUE, c_ok).astype(np.int8)
        c_ok = np.where(d_ok, DELIVERED, np.where(c_ok == DELIVERED, SNR, c_ok)).astype(np.int8)
        return Outcome(ti, rid[rj], d_ok, c_ok, st, en)

    # ------------------------------------------------------------------ internals
    def _powers(self, epoch: int, phase: int, f_st: I64, f_sid: I64, seq: I64, txp: F64,
                st: I64, ids: I64, sx: F64, sy: F64) -> tuple[F64, F64]:
        """Received power (mW, 0 below the sensitivity or at the sender) and propagation
        delay of frames (sender station ``f_st``) at stations ``st``."""
        p = self.profile
        dx = sx[f_st][:, None] - sx[st][None, :]
        dy = sy[f_st][:, None] - sy[st][None, :]
        d = np.hypot(dx, dy)
        rx_dbm = (txp[:, None] + p.tx_gain_db + p.rx_gain_db
                  - log_distance_loss_db(d, p.path_loss.exponent, p.path_loss.reference_loss_db))
        if p.shadowing.sigma_db > 0:
            rx_dbm = rx_dbm + shadowing_db(self.seed, f_sid[:, None], ids[st][None, :], epoch,
                                           p.shadowing.sigma_db, p.shadowing.clip_sigma)
        m = p.fading.shape
        if m is not None:
            u = uniform_array(self.seed, "fading", f_sid[:, None], ids[st][None, :], epoch, phase,
                              seq[:, None])
            rx_dbm = rx_dbm + 10.0 * np.log10(fading_gain(u, m))
        pw = np.where(rx_dbm >= p.sensitivity_dbm, dbm_to_mw(rx_dbm), 0.0)
        pw[f_st[:, None] == st[None, :]] = 0.0
        return pw, d / LIGHT_M_S

    def _engine(self, epoch: int, phase: int) -> Engine:
        return Engine(self.profile, self.seed, epoch, phase, self.noise_mw,
                      self._range / LIGHT_M_S)

    def _simulate(self, epoch: int, phase: int, si: I64, sid: I64, seq: I64, ready: F64,
                  airtime: F64, txp: F64, ids: I64, sx: F64, sy: F64, is_sender: NDArray[np.bool_]
                  ) -> tuple[F64, NDArray[np.bool_], NDArray[np.bool_], NDArray[np.int8]]:
        n, ns = len(si), len(ids)
        if n == 0:
            return (np.zeros(0), np.zeros(0, dtype=bool), np.zeros((0, ns), dtype=bool),
                    np.zeros((0, ns), dtype=np.int8))
        all_st = np.arange(ns)
        if self.profile.mac != "csma":
            pw, prop = self._powers(epoch, phase, si, sid, seq, txp, all_st, ids, sx, sy)
            w = WorldInput(si, sid, seq, ready, airtime, ids, pw, prop, None, is_sender)
            res = self._engine(epoch, phase).run(w)
            return res.start, res.dropped, res.delivered, res.cause
        # access windows: tiles of side L, each grown by H
        big = float(np.max(txp))
        tile = self.access_tile_m(big)
        halo = self.access_halo_m(big)
        fx, fy = sx[si], sy[si]
        tx_, ty_ = np.floor(fx / tile).astype(np.int64), np.floor(fy / tile).astype(np.int64)
        tiles = np.unique(np.stack([tx_, ty_], axis=1), axis=0)
        lo_x, hi_x, lo_y, hi_y = fx.min(), fx.max(), fy.min(), fy.max()
        single = all(cx * tile - halo <= lo_x and hi_x <= (cx + 1) * tile + halo
                     and cy * tile - halo <= lo_y and hi_y <= (cy + 1) * tile + halo
                     for cx, cy in tiles.tolist())
        if single:
            pw, prop = self._powers(epoch, phase, si, sid, seq, txp, all_st, ids, sx, sy)
            w = WorldInput(si, sid, seq, ready, airtime, ids, pw, prop, None, is_sender)
            res = self._engine(epoch, phase).run(w)
            return res.start, res.dropped, res.delivered, res.cause
        start = np.full(n, np.inf)
        dropped = np.zeros(n, dtype=bool)
        senders = np.flatnonzero(is_sender)
        for cx, cy in tiles.tolist():
            inwin = ((fx >= cx * tile - halo) & (fx <= (cx + 1) * tile + halo)
                     & (fy >= cy * tile - halo) & (fy <= (cy + 1) * tile + halo))
            fr = np.flatnonzero(inwin)
            own = (tx_[fr] == cx) & (ty_[fr] == cy)
            st = senders[np.isin(senders, si[fr])]
            local = np.searchsorted(st, si[fr])
            pw, prop = self._powers(epoch, phase, si[fr], sid[fr], seq[fr], txp[fr], st, ids, sx, sy)
            w = WorldInput(local, sid[fr], seq[fr], ready[fr], airtime[fr], ids[st], pw, prop,
                           None, np.ones(len(st), dtype=bool))
            res = self._engine(epoch, phase).run(w)
            start[fr[own]] = res.start[own]
            dropped[fr[own]] = res.dropped[own]
        pw, prop = self._powers(epoch, phase, si, sid, seq, txp, all_st, ids, sx, sy)
        w = WorldInput(si, sid, seq, ready, airtime, ids, pw, prop, start, is_sender)
        res = self._engine(epoch, phase).run(w)
        dropped = dropped | res.dropped
        cause = res.cause.copy()
        cause[dropped, :] = QUEUE
        return start, dropped, res.delivered & ~dropped[:, None], cause
