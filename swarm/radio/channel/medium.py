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

from swarm.radio.channel import budget, compiled
from swarm.radio.channel.bursts import burst_delivered
from swarm.radio.channel.engine import BURST, DELIVERED, QUEUE, SNR, Engine, WorldInput
from swarm.radio.channel.link import (
    LIGHT_M_S,
    dbm_to_mw,
    fading_cap,
    fading_gain,
    log_distance_loss_db,
    noise_dbm,
    shadowing_db,
)
from swarm.radio.channel.profiles import RadioProfile, load_profile
from swarm.rng import key_state, uniform_array, uniform_prefixed

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]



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

    #: the access window's halo, in reception ranges (how far a frame can be received,
    #: locked onto or sensed: the carrier-sense range of the shipped 802.11 profiles), and
    #: its tile, in halos (a window is (TILE + 2) ** 2 / TILE ** 2 tiles' worth of frames:
    #: 4 at 2 halos, against 9 at 1, for a knowledge range of I + 4 sqrt(2) H, not 3)
    HALO_RANGES = 1.0
    TILE_HALOS = 2.0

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
        #: a frame is kept at a station if it can be received or sensed there, or if it
        #: is above the sensitivity and its mean power above the interference floor
        self.hearing_dbm = budget.reception_threshold_dbm(p)
        self.floor_dbm = budget.interference_floor_dbm(p)
        self._ranges: dict[tuple[str, float | None], float] = {}
        self._range = self.interference_range_m()
        #: the last call's stations near each sender and their mean powers: the phases of
        #: an epoch ask the same again (agents do not move between them); one entry, read
        #: only by the calls after it
        self._near_memo: tuple[tuple[Any, ...], tuple[I64, I64, F64, F64]] | None = None
        self._engine0: Engine | None = None  # the profile's constants, made at first use
        self._floor_on = self.floor_dbm > p.sensitivity_dbm - budget.fading_cap_db(p)

    # ------------------------------------------------------------------ ranges
    def _reach(self, what: str, tx_power_dbm: float | None) -> float:
        if tx_power_dbm == self.profile.tx_power_dbm:
            tx_power_dbm = None
        got = self._ranges.get((what, tx_power_dbm))
        if got is None:
            p = self.profile
            if what == "reception":
                got = budget.reach_m(p, self.hearing_dbm, tx_power_dbm)
            elif what == "interference":
                got = max(self._reach("reception", tx_power_dbm),
                          budget.reach_m(p, self.floor_dbm, tx_power_dbm, fading=False))
            else:
                got = budget.reach_m(p, p.csma.cca_dbm, tx_power_dbm)
            self._ranges[(what, tx_power_dbm)] = got
        return got

    def reception_range_m(self, tx_power_dbm: float | None = None) -> float:
        """Beyond it a frame is never received, locked onto or (CSMA) sensed, with the most
        shadowing and fading can add."""
        return self._reach("reception", tx_power_dbm)

    def interference_range_m(self, tx_power_dbm: float | None = None) -> float:
        """Beyond it a frame changes no outcome at a receiver: it cannot be received or
        sensed there (``reception_range_m``), and its mean power is below the interference
        floor (``interference_margin_db`` below the sensitivity, docs/channel.md)."""
        return self._reach("interference", tx_power_dbm)

    def carrier_sense_range_m(self, tx_power_dbm: float | None = None) -> float:
        """How far a frame can make a sender's medium busy (0 for ALOHA)."""
        if self.profile.mac != "csma":
            return 0.0
        return self._reach("cca", tx_power_dbm)

    def access_halo_m(self, tx_power_dbm: float | None = None) -> float:
        """How far around its tile a frame's access window reaches: the distance a frame
        can be sensed or received (locked onto, which defers a sender too) from."""
        return self.HALO_RANGES * max(self.reception_range_m(tx_power_dbm),
                                 self.carrier_sense_range_m(tx_power_dbm))

    def access_tile_m(self, tx_power_dbm: float | None = None) -> float:
        return self.TILE_HALOS * self.access_halo_m(tx_power_dbm)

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
        if n and txp.max() > p.tx_power_dbm + 1e-9:
            raise ValueError(f"tx_power_dbm: {txp.max():g} dBm is above the medium's "
                             f"{p.tx_power_dbm:g} (build the medium for the largest radius: its "
                             "ranges and access windows are sized by its own power)")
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
        rows = self._rows(epoch, phase, si, s_c, seq, p_c, ids, sx, sy)
        indptr, ent_st = rows[0], rows[1]

        ns_ = len(ids)
        if pairs is None:
            # every frame at every receiver: each entry's place in the (frame, receiver)
            # table, then the table without each sender's own row
            rx_of = np.full(ns_, -1, dtype=np.int64)
            rx_of[ri] = np.arange(m)
            e_rx = rx_of[ent_st]
            e_in = e_rx >= 0
            table = np.full(n * m, -1, dtype=np.int64)
            table[order[np.repeat(np.arange(n), np.diff(indptr))[e_in]] * m + e_rx[e_in]] = \
                np.flatnonzero(e_in)
            keep = np.repeat(sender, m) != np.tile(rid, n)
            pos_c = table[keep]
            found = pos_c >= 0
            pos_c = np.maximum(pos_c, 0)
            ti = np.repeat(np.arange(n), m)[keep]
            rj = np.tile(np.arange(m), n)[keep]
            fc = inv[ti]
        else:
            ti = _arr(pairs[0], np.int64, "pairs").astype(np.int64)
            rj = _arr(pairs[1], np.int64, "pairs", len(ti)).astype(np.int64)
            if len(ti) and (ti.min() < 0 or ti.max() >= n or rj.min() < 0 or rj.max() >= m):
                raise ValueError("pairs: an index is out of range")
            fc = inv[ti]
            # find each pair's entry in its frame's row (absent: out of range, cause 1)
            ent_key = np.repeat(np.arange(n), np.diff(indptr)) * ns_ + ent_st
            want = fc * ns_ + ri[rj]
            pos = np.searchsorted(ent_key, want)
            pos_c = np.minimum(pos, max(len(ent_key) - 1, 0))
            found = (pos < len(ent_key)) & (ent_key[pos_c] == want) if len(ent_key) else \
                np.zeros(len(want), dtype=bool)
        # the entries asked for: the others are decided only where they change one of them
        asked = np.zeros(len(ent_st), dtype=bool)
        asked[pos_c[found]] = True
        start, dropped, deliv, cause = self._simulate(
            epoch, phase, si, s_c, seq, r_c, airtime, ids, sx, sy, is_sender, rows, asked)
        col = ri[rj]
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
        by frame then station; with the power (mW) and the propagation delay. A grid of
        cells finds the stations near each sender (``kernel.near``), so the cost grows with
        the pairs in range, not with all."""
        p = self.profile
        nf = len(f_st)
        senders, inv = np.unique(f_st, return_inverse=True)
        kernel = compiled.kernel(warm_kernel)  # here: only a running medium loads it

        off, nb, d_sp, mean_sp = self._near(kernel, epoch, senders, ids, sx, sy, reach_m)
        cnt = np.diff(off)
        m = p.fading.shape
        # the interference floor: below it on the mean, a frame counts only where it can be
        # received or sensed
        floor_on = self._floor_on
        if m is None or m == 1.0:  # no fading, or Rayleigh: compiled, frame by frame
            return tuple(kernel.entries(
                off, nb, np.ascontiguousarray(inv, dtype=np.int64),
                np.ascontiguousarray(f_st, dtype=np.int64), np.ascontiguousarray(txp, dtype=np.float64),
                np.ascontiguousarray(f_sid, dtype=np.int64), np.ascontiguousarray(seq, dtype=np.int64),
                np.ascontiguousarray(ids, dtype=np.int64), np.ascontiguousarray(mean_sp, dtype=np.float64),
                d_sp, np.uint64(key_state(self.seed, "fading", epoch, phase)), m is not None,
                float(fading_cap(1.0)), float(p.sensitivity_dbm), floor_on, float(self.floor_dbm),
                float(self.hearing_dbm), LIGHT_M_S))
        # each frame takes its sender's neighbours
        k = cnt[inv]
        fi = np.repeat(np.arange(nf), k)
        base = np.repeat(off[inv], k)
        within = np.arange(len(fi)) - np.repeat(np.cumsum(k) - k, k)
        st = nb[base + within]
        s_of = f_st[fi]
        d = d_sp[base + within]
        mean = txp[fi] + mean_sp[base + within]
        u = uniform_prefixed(self.seed, "fading", (epoch, phase), f_sid[fi], seq[fi], ids[st])
        rx_dbm = mean + 10.0 * np.log10(fading_gain(u, m))
        keep = (rx_dbm >= p.sensitivity_dbm) & (st != s_of)
        if floor_on:
            keep &= (mean >= self.floor_dbm) | (rx_dbm >= self.hearing_dbm)
        fi, st, d, rx_dbm = fi[keep], st[keep], d[keep], rx_dbm[keep]
        indptr = np.zeros(nf + 1, dtype=np.int64)
        np.cumsum(np.bincount(fi, minlength=nf), out=indptr[1:])
        return indptr, st, dbm_to_mw(rx_dbm), d / LIGHT_M_S

    def _near(self, kernel: Any, epoch: int, senders: I64, ids: I64, sx: F64, sy: F64,
              reach_m: float) -> tuple[I64, I64, F64, F64]:
        """The stations within ``reach_m`` of each sender (CSR: ``off``, ``nb``), with the
        distance and the mean power (path loss, gains, the epoch's shadowing) of each pair:
        what depends only on where the stations are and the epoch, so the same arrays as
        the last call's when they are asked again."""
        key = (epoch, reach_m, ids, sx, sy, senders)
        memo = self._near_memo
        if memo is not None and memo[0][:2] == key[:2] and all(
                np.array_equal(a, b) for a, b in zip(memo[0][2:], key[2:], strict=True)):
            return memo[1]
        p = self.profile
        off, nb = kernel.near(sx[senders], sy[senders], sx, sy, reach_m * (1 + 1e-9) + 1e-9)
        cnt = np.diff(off)
        # the mean power per (sender, station) pair, computed once and gathered per frame
        sp = np.repeat(np.arange(len(senders)), cnt)
        d_sp = np.hypot(sx[senders[sp]] - sx[nb], sy[senders[sp]] - sy[nb])
        mean_sp = (p.tx_gain_db + p.rx_gain_db
                   - log_distance_loss_db(d_sp, p.path_loss.exponent, p.path_loss.reference_loss_db))
        if p.shadowing.sigma_db > 0:
            mean_sp = mean_sp + shadowing_db(self.seed, ids[senders[sp]], ids[nb], epoch,
                                             p.shadowing.sigma_db, p.shadowing.clip_sigma)
        out = (off, nb, d_sp, np.ascontiguousarray(mean_sp, dtype=np.float64))
        self._near_memo = ((epoch, reach_m, ids.copy(), sx.copy(), sy.copy(), senders.copy()),
                           out)
        return out

    def _engine(self, epoch: int, phase: int) -> Engine:
        if self._engine0 is None:
            self._engine0 = Engine(self.profile, self.seed, 0, 0, self.noise_mw,
                                   self._range / LIGHT_M_S)
        return self._engine0.at(epoch, phase)

    def _world(self, si: I64, sid: I64, seq: I64, ready: F64, airtime: F64, ids: I64,
               rows: tuple[I64, I64, F64, F64], is_sender: NDArray[np.bool_], sx: F64, sy: F64,
               asked: NDArray[np.bool_] | None, start: F64 | None = None) -> WorldInput:
        indptr, st, pw, prop = rows
        return WorldInput(si, sid, seq, ready, airtime, ids, indptr, st, pw, prop, start,
                          is_sender, sx, sy, asked)

    def _rows(self, epoch: int, phase: int, si: I64, sid: I64, seq: I64, txp: F64, ids: I64,
              sx: F64, sy: F64) -> tuple[I64, I64, F64, F64]:
        """The sparse rows of the frames (``_pairs``) over the interference range of the
        strongest."""
        if len(si) == 0:
            return (np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0),
                    np.zeros(0))
        reach = self.interference_range_m(float(np.max(txp)))
        return self._pairs(epoch, phase, si, sid, seq, txp, ids, sx, sy, reach)

    def _simulate(self, epoch: int, phase: int, si: I64, sid: I64, seq: I64, ready: F64,
                  airtime: F64, ids: I64, sx: F64, sy: F64, is_sender: NDArray[np.bool_],
                  rows: tuple[I64, I64, F64, F64], asked: NDArray[np.bool_]
                  ) -> tuple[F64, NDArray[np.bool_], NDArray[np.bool_], NDArray[np.int8]]:
        """Start and drop of every frame, and the outcomes of the rows' entries (delivered,
        cause; those not ``asked`` may be left undecided)."""
        n = len(si)
        if n == 0:
            return (np.zeros(0), np.zeros(0, dtype=bool), np.zeros(0, dtype=bool),
                    np.zeros(0, dtype=np.int8))
        if self.profile.mac != "csma":
            res = self._engine(epoch, phase).run(
                self._world(si, sid, seq, ready, airtime, ids, rows, is_sender, sx, sy, asked))
            return res.start, res.dropped, res.delivered, res.cause
        # access windows: tiles of side L, each grown by H (constants of the medium, so that
        # every host cuts the same windows whichever frames it knows)
        tile = self.access_tile_m()
        halo = self.access_halo_m()
        fx, fy = sx[si], sy[si]
        tx_, ty_ = np.floor(fx / tile), np.floor(fy / tile)
        # one window holds every frame: the tiles' windows are all the same simulation
        single = bool(tx_.max() * tile - halo <= fx.min() and fx.max() <= (tx_.min() + 1) * tile
                      + halo and ty_.max() * tile - halo <= fy.min()
                      and fy.max() <= (ty_.min() + 1) * tile + halo)
        if single:
            res = self._engine(epoch, phase).run(
                self._world(si, sid, seq, ready, airtime, ids, rows, is_sender, sx, sy, asked))
            return res.start, res.dropped, res.delivered, res.cause
        fi_all = np.repeat(np.arange(n), np.diff(rows[0]))
        start, dropped = self._engine(epoch, phase).access_tiles(
            self._world(si, sid, seq, ready, airtime, ids, rows, is_sender, sx, sy, None), tile,
            halo)
        res = self._engine(epoch, phase).run(
            self._world(si, sid, seq, ready, airtime, ids, rows, is_sender, sx, sy, asked, start))
        dropped = dropped | res.dropped
        cause = res.cause.copy()
        cause[dropped[fi_all]] = QUEUE
        return start, dropped, res.delivered & ~dropped[fi_all], cause


def warm_kernel() -> None:
    """Run the medium on tiny worlds that reach every compiled entry point of its loop
    (``compiled.ENTRY_POINTS``): the grid query and the rows, CSMA in one access window and
    over several (the tiles' loop), and ALOHA."""
    ids = np.arange(3, dtype=np.int64)
    ns3 = load_profile("ns3-80211a")
    lora = load_profile("lora-sf7").model_copy(update={"link_budget": "absolute"})
    for prof, spread in ((ns3, 1.0), (ns3, 1e4), (lora, 1.0)):
        x = ids.astype(np.float64) * spread
        y = np.zeros(3)
        Medium(prof, 0).run(0, 0, Transmissions(ids, x, y, np.full(3, 10, dtype=np.int64),
                                                np.zeros(3)), Receivers(ids, x, y))
