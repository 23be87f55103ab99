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
from swarm.rng import uniform_array, uniform_prefixed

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

    #: up to this many (sender, station) pairs are tested at once, beyond it by a k-d tree
    DENSE_PAIRS = 200_000

    def __init__(self, profile: RadioProfile | str | dict[str, Any], seed: int,
                 radius_km: float | None = None) -> None:
        """``radius_km`` fixes the link budget of a profile scaled to a radius (its 50 %
        point); an absolute profile needs none."""
        prof = load_profile(profile)
        if prof.kind == "ideal":
            raise ValueError("the ideal radio has no medium: it is swarm.radio.model's disc")
        if prof.link_budget == "radius":
            if radius_km is None:
                raise ValueError(f"{prof.name}: its link budget is scaled to a radius: give "
                                 "radius_km (or a profile from budget.scaled_to_radius)")
            prof = budget.scaled_to_radius(prof, float(radius_km))
        self.profile = prof
        self.seed = int(seed)
        p = self.profile
        self.noise_dbm = noise_dbm(p.bandwidth_hz, p.noise_figure_db)
        self.noise_mw = float(dbm_to_mw(self.noise_dbm))
        self._range = budget.reach_m(p, p.sensitivity_dbm)
        self._ranges: dict[float, float] = {}

    # ------------------------------------------------------------------ ranges
    def interference_range_m(self, tx_power_dbm: float | None = None) -> float:
        """Beyond it a frame arrives below the sensitivity (with the most shadowing and
        fading can add): it cannot change any outcome at a receiver."""
        if tx_power_dbm is None or tx_power_dbm == self.profile.tx_power_dbm:
            return self._range
        got = self._ranges.get(tx_power_dbm)
        if got is None:
            got = budget.reach_m(self.profile, self.profile.sensitivity_dbm, tx_power_dbm)
            self._ranges[tx_power_dbm] = got
        return got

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
        if (n and sender.min() < 0) or (m and rid.min() < 0):
            raise ValueError("sender, receiver: agent ids are non-negative integers")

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
        start, dropped, indptr, ent_st, deliv, cause = self._simulate(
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
        # find each pair's entry in its frame's row (absent: out of range, cause 1)
        ns_ = len(ids)
        ent_key = np.repeat(np.arange(n), np.diff(indptr)) * ns_ + ent_st
        want = fc * ns_ + col
        pos = np.searchsorted(ent_key, want)
        pos_c = np.minimum(pos, max(len(ent_key) - 1, 0))
        found = (pos < len(ent_key)) & (ent_key[pos_c] == want) if len(ent_key) else \
            np.zeros(len(want), dtype=bool)
        d_ok = np.where(found, deliv[pos_c] if len(deliv) else False, False).astype(bool)
        c_ok = np.where(found, cause[pos_c] if len(cause) else SNR, SNR).astype(np.int8)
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
    def _pairs(self, epoch: int, phase: int, f_st: I64, f_sid: I64, seq: I64, txp: F64,
               ids: I64, sx: F64, sy: F64, reach_m: float
               ) -> tuple[I64, I64, F64, F64]:
        """Sparse rows: every (frame, station) pair within ``reach_m`` of the frame's
        sender whose received power reaches the sensitivity (the sender left out), sorted
        by frame then station; with the power (mW) and the propagation delay. A few
        senders and stations are tested all at once; beyond ``DENSE_PAIRS`` a k-d tree over
        the stations finds them, so the cost grows with the pairs in range, not with all."""
        p = self.profile
        nf = len(f_st)
        senders, inv = np.unique(f_st, return_inverse=True)
        if len(senders) * len(sx) <= self.DENSE_PAIRS:
            # few enough pairs to test them all at once
            dx = sx[senders][:, None] - sx[None, :]
            dy = sy[senders][:, None] - sy[None, :]
            near = np.hypot(dx, dy) <= reach_m * (1 + 1e-9) + 1e-9
            cnt = near.sum(axis=1)
            nb = np.nonzero(near)[1].astype(np.int64)
        else:
            from scipy.spatial import cKDTree  # here: hosts that never run a medium start faster

            tree = cKDTree(np.stack([sx, sy], axis=1))
            hits = tree.query_ball_point(np.stack([sx[senders], sy[senders]], axis=1),
                                         r=reach_m * (1 + 1e-9) + 1e-9, return_sorted=True)
            cnt = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
            nb = (np.fromiter((i for h in hits for i in h), dtype=np.int64, count=int(cnt.sum()))
                  if cnt.sum() else np.zeros(0, dtype=np.int64))
        off = np.zeros(len(senders) + 1, dtype=np.int64)
        np.cumsum(cnt, out=off[1:])
        # each frame takes its sender's neighbours
        k = cnt[inv]
        fi = np.repeat(np.arange(nf), k)
        base = np.repeat(off[inv], k)
        within = np.arange(len(fi)) - np.repeat(np.cumsum(k) - k, k)
        st = nb[base + within]
        s_of = f_st[fi]
        # the mean power per (sender, station) pair, computed once and gathered per frame
        sp = np.repeat(np.arange(len(senders)), cnt)
        d_sp = np.hypot(sx[senders[sp]] - sx[nb], sy[senders[sp]] - sy[nb])
        mean_sp = (p.tx_gain_db + p.rx_gain_db
                   - log_distance_loss_db(d_sp, p.path_loss.exponent, p.path_loss.reference_loss_db))
        if p.shadowing.sigma_db > 0:
            mean_sp = mean_sp + shadowing_db(self.seed, ids[senders[sp]], ids[nb], epoch,
                                             p.shadowing.sigma_db, p.shadowing.clip_sigma)
        d = d_sp[base + within]
        rx_dbm = txp[fi] + mean_sp[base + within]
        m = p.fading.shape
        if m is not None:
            u = uniform_prefixed(self.seed, "fading", (epoch, phase), f_sid[fi], seq[fi], ids[st])
            rx_dbm = rx_dbm + 10.0 * np.log10(fading_gain(u, m))
        keep = (rx_dbm >= p.sensitivity_dbm) & (st != s_of)
        fi, st, d, rx_dbm = fi[keep], st[keep], d[keep], rx_dbm[keep]
        indptr = np.zeros(nf + 1, dtype=np.int64)
        np.cumsum(np.bincount(fi, minlength=nf), out=indptr[1:])
        return indptr, st, dbm_to_mw(rx_dbm), d / LIGHT_M_S

    def _engine(self, epoch: int, phase: int) -> Engine:
        return Engine(self.profile, self.seed, epoch, phase, self.noise_mw,
                      self._range / LIGHT_M_S)

    def _world(self, si: I64, sid: I64, seq: I64, ready: F64, airtime: F64, ids: I64,
               rows: tuple[I64, I64, F64, F64], is_sender: NDArray[np.bool_],
               start: F64 | None = None) -> WorldInput:
        indptr, st, pw, prop = rows
        return WorldInput(si, sid, seq, ready, airtime, ids, indptr, st, pw, prop, start,
                          is_sender)

    def _simulate(self, epoch: int, phase: int, si: I64, sid: I64, seq: I64, ready: F64,
                  airtime: F64, txp: F64, ids: I64, sx: F64, sy: F64, is_sender: NDArray[np.bool_]
                  ) -> tuple[F64, NDArray[np.bool_], I64, I64, NDArray[np.bool_], NDArray[np.int8]]:
        """Start and drop of every frame, and the sparse rows' outcomes (indptr, station,
        delivered, cause)."""
        n = len(si)
        if n == 0:
            z = np.zeros(0, dtype=np.int64)
            return (np.zeros(0), np.zeros(0, dtype=bool), np.zeros(1, dtype=np.int64), z,
                    np.zeros(0, dtype=bool), np.zeros(0, dtype=np.int8))
        big = float(np.max(txp))
        reach = self.interference_range_m(big)
        rows = self._pairs(epoch, phase, si, sid, seq, txp, ids, sx, sy, reach)
        if self.profile.mac != "csma":
            res = self._engine(epoch, phase).run(
                self._world(si, sid, seq, ready, airtime, ids, rows, is_sender))
            return res.start, res.dropped, rows[0], rows[1], res.delivered, res.cause
        # access windows: tiles of side L, each grown by H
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
            res = self._engine(epoch, phase).run(
                self._world(si, sid, seq, ready, airtime, ids, rows, is_sender))
            return res.start, res.dropped, rows[0], rows[1], res.delivered, res.cause
        indptr, st_all, pw_all, prop_all = rows
        fi_all = np.repeat(np.arange(n), np.diff(indptr))
        start = np.full(n, np.inf)
        dropped = np.zeros(n, dtype=bool)
        for cx, cy in tiles.tolist():
            inwin = ((fx >= cx * tile - halo) & (fx <= (cx + 1) * tile + halo)
                     & (fy >= cy * tile - halo) & (fy <= (cy + 1) * tile + halo))
            fr = np.flatnonzero(inwin)
            own = (tx_[fr] == cx) & (ty_[fr] == cy)
            senders = np.unique(si[fr])
            # the world: its frames, and the entries at its senders only
            local_f = np.full(n, -1, dtype=np.int64)
            local_f[fr] = np.arange(len(fr))
            local_s = np.full(len(ids), -1, dtype=np.int64)
            local_s[senders] = np.arange(len(senders))
            e = (local_f[fi_all] >= 0) & (local_s[st_all] >= 0)
            lf = local_f[fi_all[e]]
            w_indptr = np.zeros(len(fr) + 1, dtype=np.int64)
            np.cumsum(np.bincount(lf, minlength=len(fr)), out=w_indptr[1:])
            w = WorldInput(local_s[si[fr]], sid[fr], seq[fr], ready[fr], airtime[fr],
                           ids[senders], w_indptr, local_s[st_all[e]], pw_all[e], prop_all[e],
                           None, np.ones(len(senders), dtype=bool))
            res = self._engine(epoch, phase).run(w)
            start[fr[own]] = res.start[own]
            dropped[fr[own]] = res.dropped[own]
        res = self._engine(epoch, phase).run(
            self._world(si, sid, seq, ready, airtime, ids, rows, is_sender, start))
        dropped = dropped | res.dropped
        cause = res.cause.copy()
        cause[dropped[fi_all]] = QUEUE
        return start, dropped, indptr, st_all, res.delivered & ~dropped[fi_all], cause
