"""The radio of a profile with a shared medium (every profile but ``ideal``): the
:class:`~swarm.radio.model.RadioModel` a host asks, over :class:`swarm.radio.channel.Medium`.

Per epoch the agents on the air, their true positions and radii come from the world as
for the disc. Each sender's transmit power is the profile's link budget for its Radius
(``link_budget = "radius"``: a 27-byte frame between two agents alone gets through half
the time at the sender's Radius) or the profile's own (``"absolute"``). Per phase the host
hands over every frame on the air in its context (sender, bytes); each frame is ready at
the phase start plus the medium's keyed broadcast jitter, never at a measured time, so
the outcome depends only on positions, the seed and which frames are sent. The medium
decides delivery (airtime, contention, SINR, fading, bursts, half duplex); on top of it:

* partitions cut deliveries between the two sides (the frames still take the air, and
  still interfere);
* a failed radio neither sends (its frames are not on the air) nor receives;
* ``loss`` is a keyed Bernoulli draw per (sender, receiver, epoch, phase) on top;
* ``latency_ms`` and ``jitter_ms`` add to every delivery's link delay.

A delivery's link delay is its reception's end after the phase start: the broadcast
jitter, the wait for the medium, the airtime and the propagation. It enters the
receiver's causal clock where ``--latency-ms`` does for the disc.

Who must be known. A pair may deliver only within the reception range of the sender's
power (:meth:`Medium.reception_range_m`: beyond it a frame cannot be received, with the
most shadowing and fading can add); a receiver's fate depends on every frame within the
medium's knowledge range of it (:meth:`Medium.knowledge_range_m`: for CSMA the
interference range plus the diagonal of the access window its access rule simulates). So
the context of a set of receivers is every agent on the air within that range of one of
them, and a host subscribes to the cells that far around its agents.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from swarm.radio.channel import Medium, RadioProfile, Receivers, Transmissions
from swarm.radio.channel.budget import scaled_to_radius
from swarm.radio.model import Audience, Fate, OnAirRadio, PhaseFrames, RadioConfig, pairs_within
from swarm.radio.near import candidates


def _power_dbm(profile: RadioProfile, radius_km: float) -> float:
    """The transmit power of a sender of ``radius_km`` under ``profile`` (the budget's
    search is kept by ``scaled_to_radius``: it takes a while, and radii repeat)."""
    return scaled_to_radius(profile, radius_km).tx_power_dbm


class MediumRadio(OnAirRadio):
    """A shared medium's radio (see the module docstring)."""

    needs_frames = True

    def __init__(self, config: RadioConfig, seed: int, profile: RadioProfile) -> None:
        super().__init__(config, seed)
        self.profile = profile
        self._media: dict[float, Medium] = {}
        self._medium: Medium | None = None  # set by begin_epoch
        self.tx_dbm = np.zeros(0)
        self.reach_km = 0.0  # a pair may deliver within this distance
        self.knowledge_km = 0.0  # a receiver's fate depends on the frames within it

    def begin_epoch(self, epoch: int, ids: NDArray[np.int64], xy: NDArray[np.float64],
                    radius: NDArray[np.float64]) -> None:
        super().begin_epoch(epoch, ids, xy, radius)
        radii, inv = np.unique(self.radius, return_inverse=True)
        powers = np.array([_power_dbm(self.profile, float(r)) for r in radii.tolist()])
        self.tx_dbm = powers[inv].reshape(-1) if len(radii) else np.zeros(0)
        if len(powers):
            # the medium of the largest radius (every frame carries its own power)
            self._medium = self._medium_for(float(radii.max()))
            top = float(powers.max())
            self.reach_km = self.medium.reception_range_m(top) / 1000.0
            self.knowledge_km = self.medium.knowledge_range_m(top) / 1000.0
        else:
            self.reach_km = self.knowledge_km = 0.0

    @property
    def medium(self) -> Medium:
        """The medium of this epoch (that of its largest radius)."""
        if self._medium is None:
            raise RuntimeError("no medium before begin_epoch names the agents on the air")
        return self._medium

    def _medium_for(self, radius_km: float) -> Medium:
        """The medium with the link budget of ``radius_km`` (kept: the budget's search takes
        a while, and draws do not depend on it)."""
        m = self._media.get(radius_km)
        if m is None:
            m = self._media[radius_km] = Medium(self.profile, self.seed, radius_km=radius_km)
        return m

    def listen_reach_km(self) -> float:
        """The medium's knowledge range: every frame that can change what a local agent
        hears is sent within it."""
        return max(self.knowledge_km, float(self.radius.max(initial=0.0)))

    def audience(self, receivers: NDArray[np.int64]) -> Audience:
        """The pairs within the reception range (the medium decides which deliver), and
        every agent within the knowledge range of a receiver (the receivers included)."""
        r_rows = self.rows(np.asarray(receivers, dtype=np.int64))
        ok = np.flatnonzero(r_rows >= 0)
        empty = np.zeros(0, dtype=np.int64)
        if not len(ok) or not len(self.ids):
            return Audience(empty, empty, empty)
        s_rows, r_idx = pairs_within(self.xy, r_rows, ok, self.reach_km)
        rr = r_rows[r_idx]
        d = np.hypot(self.xy[s_rows, 0] - self.xy[rr, 0], self.xy[s_rows, 1] - self.xy[rr, 1])
        keep = (d <= self.reach_km) & (s_rows != rr)
        s_rows, r_idx = s_rows[keep], r_idx[keep]
        return Audience(s_rows, r_idx, self._within(r_rows[ok], self.knowledge_km),
                        d[keep] <= self.radius[s_rows])

    def _within(self, rows: NDArray[np.int64], km: float) -> NDArray[np.int64]:
        """Rows of every agent within ``km`` of one of ``rows`` (sorted)."""
        xy = self.xy
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        if float(np.hypot(*(hi - lo))) <= km:  # the whole swarm is that close
            return np.arange(len(self.ids), dtype=np.int64)
        near = np.zeros(len(self.ids), dtype=bool)
        near[rows] = True  # the receivers themselves; the others are looked for
        others = np.flatnonzero(~near)
        if not len(others):
            return np.arange(len(self.ids), dtype=np.int64)
        # the grid's candidates (no SciPy in a host), a bounded chunk of receivers at a time
        step = max(1, 4_000_000 // len(others))
        for c0 in range(0, len(rows), step):
            mine = rows[c0:c0 + step]
            pts, ctr = candidates(xy[others], xy[mine], km * (1 + 1e-9) + 1e-12)
            o, rr = others[pts], mine[ctr]
            d = np.hypot(xy[o, 0] - xy[rr, 0], xy[o, 1] - xy[rr, 1])
            near[o[d <= km]] = True
        return np.flatnonzero(near).astype(np.int64)

    def fate(self, phase: int, s_rows: NDArray[np.int64], r_rows: NDArray[np.int64],
             frames: PhaseFrames | None = None) -> Fate:
        """The medium's verdict on the pairs, given every frame of the phase in their
        receivers' context (``frames``), with partitions, failures, ``loss`` and the
        configured latency on top."""
        if frames is None:
            raise ValueError("a shared medium decides only with the phase's frames")
        n = len(s_rows)
        if not n:
            return Fate(np.zeros(0, dtype=bool), np.zeros(0), np.zeros(0, dtype=bool))
        f_rows = np.asarray(frames.rows, dtype=np.int64)
        nbytes = np.asarray(frames.nbytes, dtype=np.int64)
        on = ~self._deaf[f_rows]  # a failed radio does not send
        f_rows, nbytes = f_rows[on], nbytes[on]
        order = np.argsort(f_rows, kind="stable")
        f_rows, nbytes = f_rows[order], nbytes[order]
        ids = self.ids[f_rows]
        epoch = self.epoch
        tx = Transmissions(ids, self.xy[f_rows, 0] * 1000.0, self.xy[f_rows, 1] * 1000.0,
                           nbytes, self.medium.broadcast_jitter_s(epoch, phase, ids),
                           self.tx_dbm[f_rows])
        rx_rows = np.unique(r_rows[~self._deaf[r_rows]])  # nor does it receive
        rx = Receivers(self.ids[rx_rows], self.xy[rx_rows, 0] * 1000.0,
                       self.xy[rx_rows, 1] * 1000.0)
        ti = np.full(len(self.ids), -1, dtype=np.int64)
        ti[f_rows] = np.arange(len(f_rows))
        ri = np.full(len(self.ids), -1, dtype=np.int64)
        ri[rx_rows] = np.arange(len(rx_rows))
        pt, pr = ti[s_rows], ri[r_rows]
        asked = np.flatnonzero((pt >= 0) & (pr >= 0))
        delivered = np.zeros(n, dtype=bool)
        end = np.zeros(n)
        if len(asked):
            out = self.medium.run(epoch, phase, tx, rx, (pt[asked], pr[asked]))
            delivered[asked] = out.delivered
            end[asked] = np.where(out.delivered, out.end_s, 0.0)
        lost = ~delivered | self._cut(s_rows, r_rows) | self._loss(s_rows, r_rows, phase)
        cfg = self.config
        if cfg.latency_ms > 0 or cfg.jitter_ms > 0:
            end = end + self.pair_delays_s(self.ids[s_rows], self.ids[r_rows], phase)
        d = np.hypot(self.xy[s_rows, 0] - self.xy[r_rows, 0],
                     self.xy[s_rows, 1] - self.xy[r_rows, 1])
        return Fate(lost, end, delivered | (d <= self.radius[s_rows]))
