"""What the radio did, beyond the counts: the tallies behind ``result.json``'s ``channel``
section (docs/channel-runs.md).

A host tallies, for the (frame, receiver) pairs of its own receivers (every pair is some
host's, once), per phase: the delivered share by distance (in tenths of the sender's
Radius), the air each receiver's neighbourhood carried (the airtime of every frame within
the radio's interference range of it), how long each delivered frame waited for the
medium, and how many frames in a row a link lost to a Gilbert-Elliott burst. The world
merges its hosts' tallies per epoch and the run merges the epochs'. Everything is a count
or a sum over receivers, or a maximum, so the merge is the same however the receivers are
spread over hosts: the same figures in memory and over Zenoh.

Counts by cause (delivered, lost to the SNR, to a collision, ...) are host counts
(:mod:`swarm.measures`); this holds what does not fit a count: histograms and maxima.
Off the wire every tally is validated (:meth:`ChannelTally.from_wire`): bounded sizes,
finite numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

#: distance bins: tenths of the sender's Radius, and one beyond it
DISTANCE_BINS = 10
#: the queueing-delay histogram: bin 0 below 1 µs, then BINS_PER_DECADE bins a decade up
#: to 10^4 s, then one overflow bin; a percentile is its bin's geometric centre (within
#: 3 % of the exact value)
QUEUE_FLOOR_S = 1e-6
BINS_PER_DECADE = 40
QUEUE_BINS = 10 * BINS_PER_DECADE + 2
#: run lengths kept exactly up to this; longer runs count here
MAX_BURST = 100_000
#: bounds of a tally off the wire
MAX_PHASE_KEYS = 100_000


def queue_bin(wait_s: NDArray[np.float64]) -> NDArray[np.int64]:
    """The histogram bin of each queueing delay (seconds)."""
    w = np.asarray(wait_s, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.floor(np.log10(np.maximum(w, 1e-300) / QUEUE_FLOOR_S) * BINS_PER_DECADE) + 1
    k = np.where(w < QUEUE_FLOOR_S, 0, k)
    return np.clip(k, 0, QUEUE_BINS - 1).astype(np.int64)


def queue_bin_value(k: int) -> float:
    """The delay a bin stands for: 0 for the first, else its geometric centre."""
    if k <= 0:
        return 0.0
    return QUEUE_FLOOR_S * 10 ** ((k - 0.5) / BINS_PER_DECADE)


def _hist_percentile(hist: dict[int, int], q: float) -> float | None:
    """The ``q``-th percentile (0-100) of a histogram {value key: count}, as the key."""
    total = sum(hist.values())
    if total <= 0:
        return None
    rank = q / 100.0 * (total - 1)
    seen = 0
    for k in sorted(hist):
        seen += hist[k]
        if seen > rank:
            return float(k)
    return float(max(hist))


@dataclass
class ChannelTally:
    """One host's (or the merged) tallies of an epoch, or of the run (see the module)."""

    #: (frame, receiver) pairs within the sender's Radius, by tenth of it, and how many
    #: were delivered; ``beyond_delivered``: deliveries beyond the sender's Radius
    pairs: list[int] = field(default_factory=lambda: [0] * DISTANCE_BINS)
    delivered: list[int] = field(default_factory=lambda: [0] * DISTANCE_BINS)
    beyond_delivered: int = 0
    #: the airtime (s) of the frames around a receiver in one phase: per phase of the
    #: epoch, the busiest receiver's, the sum over receivers and how many there were
    phase_busiest: dict[int, float] = field(default_factory=dict)
    phase_sum: dict[int, float] = field(default_factory=dict)
    phase_n: dict[int, int] = field(default_factory=dict)
    #: the same folded over the run's phases: sum and maximum of the busiest, the phases,
    #: and the sum over the phases of the mean over receivers, and the phases it is over
    busiest_sum: float = 0.0
    busiest_max: float = 0.0
    phases: int = 0
    air_sum: float = 0.0
    air_n: int = 0
    #: queueing delays of the deliveries (bin -> count, :func:`queue_bin`)
    queue: dict[int, int] = field(default_factory=dict)
    #: frames a link lost in a row to a Gilbert-Elliott burst (length -> runs)
    bursts: dict[int, int] = field(default_factory=dict)
    #: an epoch's links [sender, receiver, frames, delivered] (pairs within the sender's
    #: Radius) and collisions by receiver [receiver, pairs], for the viewer (not folded
    #: into the run's tally: a run folder keeps them per epoch, in channel.json)
    links: list[list[int]] = field(default_factory=list)
    collisions: list[list[int]] = field(default_factory=list)

    # ------------------------------------------------------------- filling
    def add_distance(self, bins: NDArray[np.int64], delivered: NDArray[np.bool_]) -> None:
        """Pairs by distance bin (``DISTANCE_BINS``: beyond the Radius) and their fate."""
        if not len(bins):
            return
        n = np.bincount(bins, minlength=DISTANCE_BINS + 1)
        d = np.bincount(bins[delivered], minlength=DISTANCE_BINS + 1)
        for k in range(DISTANCE_BINS):
            self.pairs[k] += int(n[k])
            self.delivered[k] += int(d[k])
        self.beyond_delivered += int(d[DISTANCE_BINS:].sum())

    def add_air(self, phase: int, per_receiver_s: NDArray[np.float64]) -> None:
        """The airtime around each receiver of one phase (seconds)."""
        if not len(per_receiver_s):
            return
        top = float(per_receiver_s.max())
        self.phase_busiest[phase] = max(self.phase_busiest.get(phase, 0.0), top)
        self.phase_sum[phase] = self.phase_sum.get(phase, 0.0) + float(per_receiver_s.sum())
        self.phase_n[phase] = self.phase_n.get(phase, 0) + len(per_receiver_s)

    def add_queue(self, wait_s: NDArray[np.float64]) -> None:
        if not len(wait_s):
            return
        ks, ns = np.unique(queue_bin(wait_s), return_counts=True)
        for k, n in zip(ks.tolist(), ns.tolist(), strict=True):
            self.queue[k] = self.queue.get(k, 0) + n

    def add_bursts(self, lengths: list[int]) -> None:
        for n in lengths:
            k = min(int(n), MAX_BURST)
            self.bursts[k] = self.bursts.get(k, 0) + 1

    # ------------------------------------------------------------- combining
    def merge(self, other: ChannelTally) -> ChannelTally:
        """Add ``other`` in (counts and sums added, maxima taken); returns self."""
        for k in range(DISTANCE_BINS):
            self.pairs[k] += other.pairs[k]
            self.delivered[k] += other.delivered[k]
        self.beyond_delivered += other.beyond_delivered
        for p, v in other.phase_busiest.items():
            self.phase_busiest[p] = max(self.phase_busiest.get(p, 0.0), v)
        for p, v in other.phase_sum.items():
            self.phase_sum[p] = self.phase_sum.get(p, 0.0) + v
        for p, n in other.phase_n.items():
            self.phase_n[p] = self.phase_n.get(p, 0) + n
        self.busiest_sum += other.busiest_sum
        self.busiest_max = max(self.busiest_max, other.busiest_max)
        self.phases += other.phases
        self.air_sum += other.air_sum
        self.air_n += other.air_n
        for k, n in other.queue.items():
            self.queue[k] = self.queue.get(k, 0) + n
        for k, n in other.bursts.items():
            self.bursts[k] = self.bursts.get(k, 0) + n
        room = MAX_LINKS - len(self.links)
        self.links += other.links[:max(room, 0)]
        self.collisions += other.collisions
        return self

    def fold(self) -> ChannelTally:
        """An epoch's per-phase airtime folded into the run's sums (once every host's
        tally of the epoch is merged); returns self."""
        for v in self.phase_busiest.values():
            self.busiest_sum += v
            self.busiest_max = max(self.busiest_max, v)
            self.phases += 1
        for p, v in self.phase_sum.items():
            self.air_sum += v / max(self.phase_n.get(p, 1), 1)
            self.air_n += 1
        self.phase_busiest, self.phase_sum, self.phase_n = {}, {}, {}
        self.links, self.collisions = [], []
        return self

    def epoch_links(self) -> dict[str, Any]:
        """The epoch's links and collisions as ``channel.json`` keeps them."""
        return {"links": sorted(self.links), "collisions": sorted(self.collisions)}

    # ------------------------------------------------------------- reading
    def summary(self, profile: str, counts: dict[str, int]) -> dict[str, Any]:
        """``result.json``'s ``channel`` section: ``counts`` are the run's host counts
        (frames delivered and lost by cause); a clean ideal run reports zeros."""
        tally = ChannelTally().merge(self).fold()
        lost = {k: int(counts.get(k, 0)) for k in LOST_CAUSES}
        delivered = int(counts.get("frames_delivered", 0))
        asked = delivered + sum(lost.values())
        q50, q99 = (_hist_percentile(tally.queue, q) for q in (50, 99))
        runs = sum(tally.bursts.values())
        b50, b99 = (_hist_percentile(tally.bursts, q) for q in (50, 99))
        return {
            "profile": profile,
            "frames_delivered": delivered,
            **lost,
            "collision_share": lost["frames_lost_collision"] / asked if asked else 0.0,
            "delivered_by_distance": [
                {"radius_from": k / DISTANCE_BINS, "radius_to": (k + 1) / DISTANCE_BINS,
                 "pairs": tally.pairs[k], "delivered": tally.delivered[k],
                 "fraction": (tally.delivered[k] / tally.pairs[k] if tally.pairs[k]
                              else None)}
                for k in range(DISTANCE_BINS)],
            "delivered_beyond_radius": tally.beyond_delivered,
            "airtime_s_per_phase": {
                "busiest_mean": tally.busiest_sum / tally.phases if tally.phases else 0.0,
                "busiest_max": tally.busiest_max,
                "mean": tally.air_sum / tally.air_n if tally.air_n else 0.0,
                "phases": tally.phases},
            "queueing_s": {"p50": queue_bin_value(int(q50)) if q50 is not None else 0.0,
                           "p99": queue_bin_value(int(q99)) if q99 is not None else 0.0,
                           "deliveries": sum(tally.queue.values())},
            "burst_lengths": {
                "runs": runs,
                "mean": (sum(k * n for k, n in tally.bursts.items()) / runs if runs else 0.0),
                "p50": b50 or 0.0, "p99": b99 or 0.0,
                "max": max(tally.bursts, default=0)},
        }

    # ------------------------------------------------------------- wire
    def to_wire(self) -> dict[str, Any]:
        return {"pairs": self.pairs, "delivered": self.delivered,
                "beyond": self.beyond_delivered,
                "pb": _items(self.phase_busiest), "ps": _items(self.phase_sum),
                "pn": _items(self.phase_n),
                "folded": [self.busiest_sum, self.busiest_max, self.phases, self.air_sum,
                           self.air_n],
                "queue": _items(self.queue), "bursts": _items(self.bursts),
                "links": self.links, "collisions": self.collisions}

    @classmethod
    def from_wire(cls, d: Any) -> ChannelTally:
        """A tally of :meth:`to_wire`; ValueError naming what is wrong."""
        if not isinstance(d, dict):
            raise ValueError("channel tally: not a map")
        pairs, delivered = _ints(d.get("pairs"), DISTANCE_BINS), _ints(d.get("delivered"),
                                                                       DISTANCE_BINS)
        folded = d.get("folded")
        if not isinstance(folded, list) or len(folded) != 5:
            raise ValueError("channel tally: folded is not 5 numbers")
        bs, bm, ph, asum, an = folded
        return cls(pairs, delivered, _int(d.get("beyond")),
                   _map(d.get("pb"), float, MAX_PHASE_KEYS),
                   _map(d.get("ps"), float, MAX_PHASE_KEYS),
                   _map(d.get("pn"), int, MAX_PHASE_KEYS),
                   _num(bs), _num(bm), _int(ph), _num(asum), _int(an),
                   _map(d.get("queue"), int, QUEUE_BINS, hi=QUEUE_BINS - 1),
                   _map(d.get("bursts"), int, MAX_PHASE_KEYS, hi=MAX_BURST),
                   _rows(d.get("links", []), 4, MAX_LINKS),
                   _rows(d.get("collisions", []), 2, MAX_LINKS))


#: the host counts of the pairs the radio did not deliver, by cause (swarm.measures)
LOST_CAUSES = ("frames_lost_snr", "frames_lost_collision", "frames_lost_burst",
               "frames_lost_half_duplex", "frames_lost_queue", "frames_lost_cut")


def _items(m: dict[int, Any]) -> list[list[Any]]:
    return [[k, v] for k, v in sorted(m.items())]


def _int(v: Any) -> int:
    if type(v) is not int or not 0 <= v < 2**63:
        raise ValueError(f"channel tally: expected a count, got {type(v).__name__}")
    return v


def _num(v: Any) -> float:
    if type(v) not in (int, float) or not math.isfinite(v) or v < 0:
        raise ValueError(f"channel tally: expected a finite number, got {type(v).__name__}")
    return float(v)


def _ints(v: Any, n: int) -> list[int]:
    if not isinstance(v, list) or len(v) != n:
        raise ValueError(f"channel tally: expected {n} counts")
    return [_int(x) for x in v]


def _rows(v: Any, width: int, most: int) -> list[list[int]]:
    if not isinstance(v, list) or len(v) > most:
        raise ValueError(f"channel tally: expected at most {most} rows")
    out = []
    for row in v:
        if not isinstance(row, list) or len(row) != width:
            raise ValueError(f"channel tally: a row is not {width} counts")
        out.append([_int(x) for x in row])
    return out


def _map(v: Any, kind: type, most: int, hi: int = 2**31 - 1) -> dict[int, Any]:
    if not isinstance(v, list) or len(v) > most:
        raise ValueError(f"channel tally: expected at most {most} [key, value] pairs")
    out: dict[int, Any] = {}
    for item in v:
        if not isinstance(item, list) or len(item) != 2:
            raise ValueError("channel tally: an entry is not a [key, value] pair")
        k = _int(item[0])
        if k > hi:
            raise ValueError(f"channel tally: key {k} beyond {hi}")
        out[k] = _int(item[1]) if kind is int else _num(item[1])
    return out


# ------------------------------------------------------------------ what a host tallies
#: why a pair was not delivered (the shared medium's causes, 1-5, and the cut: a
#: partition, a failed radio or the configured loss draw)
CAUSE_DELIVERED, CAUSE_SNR, CAUSE_COLLISION, CAUSE_BURST = 0, 1, 2, 3
CAUSE_HALF_DUPLEX, CAUSE_QUEUE, CAUSE_CUT = 4, 5, 6
_CAUSE_COUNT = dict(zip((CAUSE_SNR, CAUSE_COLLISION, CAUSE_BURST, CAUSE_HALF_DUPLEX,
                         CAUSE_QUEUE, CAUSE_CUT), LOST_CAUSES, strict=True))


def distance_bins(radio: Any, s_rows: NDArray[np.int64],
                  r_rows: NDArray[np.int64]) -> NDArray[np.int64]:
    """The distance bin of each (sender row, receiver row) pair: the tenth of the
    sender's Radius it lies in (0-9), or ``DISTANCE_BINS`` beyond the Radius."""
    if not len(s_rows):
        return np.zeros(0, dtype=np.int64)
    xy, radius = radio.xy, radio.radius
    d = np.hypot(xy[s_rows, 0] - xy[r_rows, 0], xy[s_rows, 1] - xy[r_rows, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = d / radius[s_rows]
    k = np.minimum(np.floor(np.nan_to_num(ratio, posinf=2.0) * DISTANCE_BINS),
                   DISTANCE_BINS - 1).astype(np.int64)
    return np.where(ratio <= 1.0 + 1e-12, k, DISTANCE_BINS).astype(np.int64)


def count_causes(counters: Any, tally: ChannelTally, plan: Any,
                 heard: NDArray[np.bool_]) -> None:
    """The pairs of the senders that spoke (``heard``) into the distance tally, and the
    lost ones into the host counts by cause (a disc's losses are all cuts)."""
    lost = plan.lost
    if plan.bins is not None and len(plan.bins) == len(heard):
        tally.add_distance(plan.bins[heard], ~lost[heard])
    sel = heard & lost
    if not sel.any():
        return
    if plan.cause is None:
        counters.frames_lost_cut += int(sel.sum())
        return
    n = np.bincount(plan.cause[sel].astype(np.int64), minlength=CAUSE_CUT + 1)
    for code, name in _CAUSE_COUNT.items():
        if n[code]:
            setattr(counters, name, getattr(counters, name) + int(n[code]))


class BurstRuns:
    """Frames each link (sender, receiver) lost in a row to a Gilbert-Elliott burst: a run
    grows with every frame the burst takes and ends at the next frame delivered (a frame
    lost to another cause first, the SNR or a collision, says nothing of the chain's state
    and neither grows nor ends it)."""

    def __init__(self) -> None:
        self.open: dict[int, int] = {}

    def step(self, keys: NDArray[np.int64], burst: NDArray[np.bool_],
             delivered: NDArray[np.bool_]) -> list[int]:
        """One phase's pairs (packed link keys), which a burst took and which were
        delivered; the runs it ends."""
        run = self.open
        for k in keys[burst].tolist():
            run[k] = run.get(k, 0) + 1
        if not run:
            return []
        got = keys[delivered]
        ended = got[np.isin(got, np.fromiter(run, dtype=np.int64, count=len(run)))]
        return [run.pop(k) for k in ended.tolist()]

    def close_all(self) -> list[int]:
        out = list(self.open.values())
        self.open.clear()
        return out


class MediumRecorder:
    """A thin adapter over a shared medium's radio: it keeps each outcome the radio's
    medium computes (``Medium.run``: the causes, the start and end of every frame on the
    air), so the host can tally them without computing them twice. It sees, never changes.

    The radio picks its medium per epoch (``radio.medium``, that of the epoch's largest
    radius, one per radio and so per host): :meth:`attach`, after the radio's
    ``begin_epoch``, puts the recording in front of that medium's ``run``."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, Any, Any, Any]] = []

    @classmethod
    def install(cls, radio: Any) -> MediumRecorder | None:
        """A recorder for ``radio`` (None for a radio without a shared medium)."""
        return cls() if getattr(radio, "needs_frames", False) else None

    def attach(self, radio: Any) -> None:
        """Record what the medium ``radio`` uses this epoch computes."""
        try:
            medium = radio.medium
        except Exception:  # no medium yet (nobody on the air): nothing to record
            return
        if medium is None or getattr(medium, "_recorded_by", None) is self:
            return
        run = type(medium).run

        def recorded(epoch: int, phase: int, tx: Any, rx: Any, pairs: Any = None) -> Any:
            out = run(medium, epoch, phase, tx, rx, pairs)
            self.calls.append((tx, rx, out, medium.profile))
            return out

        medium.run = recorded
        medium._recorded_by = self

    def take(self) -> list[tuple[Any, Any, Any, Any]]:
        calls, self.calls = self.calls, []
        return calls


def link_keys(senders: NDArray[np.int64], receivers: NDArray[np.int64]) -> NDArray[np.int64]:
    return (np.asarray(senders, dtype=np.int64) << 32) | np.asarray(receivers, dtype=np.int64)


class PhaseAir(NamedTuple):
    """What a shared medium did in one phase at a host's receivers, tallied when the phase
    is delivered (:meth:`tally`): the air around each receiver (s), each delivery's wait
    for the medium (s), and every pair's link key with whether a burst took it and whether
    it was delivered."""

    phase: int
    per_receiver_s: NDArray[np.float64]
    waits_s: NDArray[np.float64]
    keys: NDArray[np.int64]
    burst: NDArray[np.bool_]
    delivered: NDArray[np.bool_]

    def tally(self, into: ChannelTally, bursts: BurstRuns) -> None:
        into.add_air(self.phase, self.per_receiver_s)
        into.add_queue(self.waits_s)
        into.add_bursts(bursts.step(self.keys, self.burst, self.delivered))

    def said(self) -> dict[str, float]:
        """The phase in two figures (the negotiation view's time axis): the busiest
        receiver's air and the median wait for the medium, seconds."""
        return {"air_s": float(self.per_receiver_s.max(initial=0.0)),
                "queue_s": float(np.median(self.waits_s)) if len(self.waits_s) else 0.0}


def medium_causes(recorder: MediumRecorder | None, phase: int, s_ids: NDArray[np.int64],
                  r_ids: NDArray[np.int64], lost: NDArray[np.bool_]
                  ) -> tuple[NDArray[np.int8], list[PhaseAir]]:
    """Why each of a phase's pairs (sender id, receiver id) was lost, from the outcome the
    medium computed for the radio's fate (a pair the radio lost that the medium delivered
    or was not asked about was cut: a partition, a failed radio, the configured loss); and
    the phase's air, queueing delays and burst flags, to tally once it is delivered."""
    cause = np.where(lost, CAUSE_CUT, CAUSE_DELIVERED).astype(np.int8)
    air: list[PhaseAir] = []
    if recorder is None:
        return cause, air
    plan_keys = link_keys(s_ids, r_ids)
    order = np.argsort(plan_keys, kind="stable")
    sorted_keys = plan_keys[order]
    for tx, _rx, out, profile in recorder.take():
        if not len(out.tx):
            continue
        t = np.asarray(out.tx, dtype=np.int64)
        sender = np.asarray(tx.sender, dtype=np.int64)[t]
        receiver = np.asarray(out.receiver, dtype=np.int64)
        keys = link_keys(sender, receiver)
        delivered = np.asarray(out.delivered, dtype=bool)
        why = np.asarray(out.cause, dtype=np.int8)
        if len(sorted_keys):
            pos = np.minimum(np.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)
            hit = (sorted_keys[pos] == keys) & ~delivered
            cause[order[pos[hit]]] = why[hit]
        airtime = np.asarray(profile.airtime_s(np.asarray(tx.nbytes)), dtype=np.float64)
        _u, inv = np.unique(receiver, return_inverse=True)
        start = np.asarray(out.start_s, dtype=np.float64)
        ready = np.asarray(tx.ready_s, dtype=np.float64)[t]
        air.append(PhaseAir(phase, np.bincount(inv, weights=airtime[t]).astype(np.float64),
                            np.maximum(start[delivered] - ready[delivered], 0.0), keys,
                            why == CAUSE_BURST, delivered))
    return cause, air


#: links (sender, receiver) one host tallies per epoch for the viewer, at most
MAX_LINKS = 100_000


class LinkTally:
    """Per epoch, every in-range link's frames and deliveries (pairs within the sender's
    Radius) and every receiver's collisions: what the viewer draws (docs/viewer.md). Kept
    in arrays aligned with the host's pairs of the epoch, so a phase costs a few vector
    operations; :meth:`phase` also returns that phase's collisions by receiver."""

    def __init__(self) -> None:
        self.begin(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64),
                   np.zeros(0, dtype=np.int64))

    def begin(self, senders: NDArray[np.int64], r_idx: NDArray[np.int64],
              receivers: NDArray[np.int64]) -> None:
        """The epoch's pairs (sender id, receiver index) and the receivers' ids."""
        self.senders, self.r_idx, self.receivers = senders, r_idx, receivers
        self.sent = np.zeros(len(senders), dtype=np.int64)
        self.got = np.zeros(len(senders), dtype=np.int64)
        self.collided = np.zeros(len(receivers), dtype=np.int64)

    def phase(self, pidx: NDArray[np.int64] | None, heard: NDArray[np.bool_],
              lost: NDArray[np.bool_], bins: NDArray[np.int64] | None,
              cause: NDArray[np.int8] | None) -> list[list[int]]:
        """One delivered phase: its pairs (``pidx``: indices into the epoch's pairs, None:
        all of them in order), which senders spoke, the fates; its collisions by receiver
        ([receiver id, pairs lost to collisions])."""
        idx = np.arange(len(heard)) if pidx is None else pidx
        if len(idx) != len(heard) or not len(idx):
            return []
        inr = heard if bins is None else heard & (bins < DISTANCE_BINS)
        self.sent[idx[inr]] += 1
        self.got[idx[inr & ~lost]] += 1
        if cause is None:
            return []
        sel = heard & lost & (cause == CAUSE_COLLISION)
        if not sel.any():
            return []
        n = np.bincount(self.r_idx[idx[sel]], minlength=len(self.receivers))
        self.collided += n
        hit = np.flatnonzero(n)
        return [[int(self.receivers[k]), int(n[k])] for k in hit.tolist()]

    def epoch(self) -> tuple[list[list[int]], list[list[int]]]:
        """The epoch's links [sender, receiver, frames, delivered] (at most MAX_LINKS) and
        its collisions [receiver, pairs]."""
        on = np.flatnonzero(self.sent)[:MAX_LINKS]
        links = np.stack([self.senders[on], self.receivers[self.r_idx[on]], self.sent[on],
                          self.got[on]], axis=1).tolist() if len(on) else []
        hit = np.flatnonzero(self.collided)
        return links, [[int(self.receivers[k]), int(self.collided[k])] for k in hit.tolist()]
