"""Burst losses: a Gilbert-Elliott chain per directed link, stepped in time
(docs/channel.md, "Bursts").

The chain has a Good and a Bad state; per ``step_s`` of time it moves G -> B with
probability ``p`` and B -> G with ``r``, so its stationary time in Bad is ``p / (p + r)``.
Between two frames ``dt`` apart the state stays with probability ``exp(-dt / tau)`` and is
otherwise drawn afresh from the stationary law, where ``tau = -step / ln(1 - p - r)``: for
``dt = step`` that is exactly the per-step chain, and any spacing of frames is handled.
A frame in Good is delivered with probability ``k``, in Bad with ``h``.

Every draw is keyed by (seed, sender, receiver, epoch, phase, frame), so the state of a
link at a frame is a pure function of the frames on that link before it in the same call.
Across the phases of an epoch (one ``Medium.run`` per phase) the chain advances one step
per phase from a stationary start at the epoch's first phase.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from swarm.radio.channel.profiles import Bursts
from swarm.rng import uniform_array

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]


def stationary_bad(p: float, r: float) -> float:
    return p / (p + r) if p + r > 0 else 0.0


def mean_loss(b: Bursts) -> float:
    """Stationary loss: ``((1 - k) r + (1 - h) p) / (p + r)``."""
    p, r = b.chain
    lg, lb = b.loss_good_bad
    return (lg * r + lb * p) / (p + r) if p + r > 0 else lg


def tau_s(b: Bursts) -> float:
    p, r = b.chain
    keep = 1.0 - p - r
    return INF if keep >= 1.0 else (-b.step_s / math.log(keep) if keep > 0 else 0.0)


INF = math.inf
#: at most this many step draws in one block of the walk back (links x phases): 8 MB a
#: temporary array, however many links a call of a large swarm has
BLOCK_DRAWS = 1 << 20


def _phase_start_bad(b: Bursts, seed: int, s: I64, r: I64, epoch: int, phase: int) -> NDArray[np.bool_]:
    """State at the start of ``phase`` for links (s, r): stationary at phase 0 of the epoch,
    then one step per phase (keep or redraw).

    Walking back from ``phase``, a link's state is the one drawn at the latest phase
    ``j`` whose step redrew it (``j = 0`` always does). The step draws are taken a block
    of phases at a time, one array for every link still looking and every phase of the
    block (the blocks double, up to :data:`BLOCK_DRAWS` draws: a chain that keeps its
    state with probability ``keep`` usually finds its phase in the first few), then one
    state draw per link at its phase.
    The same keyed draws as one phase at a time, so the same states, in a few array
    passes instead of two per phase walked."""
    p, rr = b.chain
    pb = stationary_bad(p, rr)
    keep = 1.0 - p - rr
    at = np.zeros(len(s), dtype=np.int64)  # the phase whose draw sets each link's state
    todo = np.arange(len(s))
    hi, width = phase, 8
    while len(todo) and hi > 0:
        w = max(1, min(width, BLOCK_DRAWS // len(todo)))  # (a block's arrays stay bounded)
        js = np.arange(hi, max(hi - w, 0), -1, dtype=np.int64)  # hi, hi - 1, ..., >= 1
        redraw = uniform_array(seed, "burst-step", s[todo, None], r[todo, None], epoch,
                               js[None, :]) >= keep
        found = redraw.any(axis=1)
        at[todo[found]] = js[redraw[found].argmax(axis=1)]  # the latest phase that redrew
        todo = todo[~found]
        hi -= len(js)
        width *= 2
    return uniform_array(seed, "burst-state", s, r, epoch, at) < pb


def burst_delivered(b: Bursts, seed: int, epoch: int, phase: int, sender: I64, receiver: I64,
                    seq: I64, t: F64) -> NDArray[np.bool_]:
    """For frames on links (sender -> receiver) at times ``t`` (seconds within the call;
    ``seq`` the frame's rank at its sender): does the burst layer let each through?"""
    n = len(sender)
    if n == 0:
        return np.zeros(0, dtype=bool)
    p, rr = b.chain
    pb = stationary_bad(p, rr)
    tau = tau_s(b)
    order = np.lexsort((seq, t, receiver, sender))
    s, r, q, tt = sender[order], receiver[order], seq[order], t[order]
    first = np.ones(n, dtype=bool)
    first[1:] = (s[1:] != s[:-1]) | (r[1:] != r[:-1])
    dt = np.empty(n)
    dt[0] = 0.0
    dt[1:] = tt[1:] - tt[:-1]
    keep = np.exp(-np.maximum(dt, 0.0) / tau) if tau > 0 else np.zeros(n)
    redraw = ~first & (uniform_array(seed, "burst-keep", s, r, epoch, phase, q) >= keep)
    draw_bad = uniform_array(seed, "burst-redraw", s, r, epoch, phase, q) < pb
    start_bad = _phase_start_bad(b, seed, s[first], r[first], epoch, phase)
    # the state of each frame: that of the last frame of its link that was (re)drawn
    src = np.where(first | redraw, np.arange(n), -1)
    src = np.maximum.accumulate(src)
    state = np.where(redraw, draw_bad, False)
    state[first] = start_bad
    bad = state[src]
    lg, lb = b.loss_good_bad
    u = uniform_array(seed, "burst-loss", s, r, epoch, phase, q)
    ok = u >= np.where(bad, lb, lg)
    out = np.empty(n, dtype=bool)
    out[order] = ok
    return out
