"""The medium's event loop, compiled (numba): the same rules as ``engine`` describes, one
scalar step at a time. Frames' stations are in CSR form (``indptr``, ``indices``, with the
pair's power, propagation delay, no-interference outcomes and keyed draws per entry).

It is made once per installation (``compiled``): built ahead of time into an extension
module (the default; a process that loads it imports no numba), or compiled by numba's JIT
(``cache=True``). Either way only a running medium loads it, so commands and hosts that
never simulate a channel do not.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

from swarm.radio.channel.slots import (  # the loop's codes and parameter slots
    ACCESS,
    COLLISION,
    DELIVERED,
    DETECT,
    HALF_DUPLEX,
    I_ACCESS,
    I_B,
    I_CONST,
    I_CW,
    I_LORA,
    I_QFRAMES,
    INF,
    P_BOUND,
    P_CAP_MW,
    P_CAP_ON,
    P_CAP_WIN,
    P_CCA,
    P_DIFS,
    P_EIFS,
    P_HDR_BITS,
    P_HDR_RATE,
    P_LORA_FLOOR,
    P_NOISE,
    P_PD_ON,
    P_PD_RSSI,
    P_PD_THR,
    P_PRE,
    P_QDELAY,
    P_RATE,
    P_SIG,
    P_SLOT,
    P_WIN,
    QUEUE,
    READY,
    RXEND,
    SNR,
    START,
    TXEND,
)


@njit(cache=True)
def _pe(p: float, b: int) -> float:
    d = math.sqrt(4.0 * p * (1.0 - p))
    if b == 1:
        d2 = d * d
        s = 134365911.0
        for a in (21292910.0, 3322763.0, 502690.0, 77433.0, 11633.0, 1404.0, 211.0, 36.0):
            s = s * d2 + a
        return 0.5 * s * d ** 10
    if b == 2:
        s = 8784123.0
        for a in (2103891.0, 498860.0, 117019.0, 27128.0, 6160.0, 1276.0, 285.0, 70.0, 3.0):
            s = s * d + a
        return s * d ** 6 / 4.0
    s = 428005675.0
    for a in (75152755.0, 13073811.0, 2253373.0, 379644.0, 62935.0, 10469.0, 1492.0, 201.0,
              42.0):
        s = s * d + a
    return s * d ** 5 / 6.0


@njit(cache=True)
def chunk_success(snr: float, nbits: float, const: int, b: int) -> float:
    """NIST chunk success ``(1 - min(Pe, 1))^nbits`` (as ``link.nist_chunk_success``)."""
    if nbits <= 0:
        return 1.0
    s = max(snr, 0.0)
    if const == 2:
        ber = 0.5 * math.erfc(math.sqrt(s))
    elif const == 4:
        ber = 0.5 * math.erfc(math.sqrt(s / 2.0))
    else:
        z = math.sqrt(s / ((2 * (const - 1)) // 3))
        bps = int(math.sqrt(const) + 0.5)
        ber = (bps - 1) / (bps * math.log2(bps)) * math.erfc(z)
    if ber == 0.0:
        return 1.0
    pe = min(_pe(ber, b), 1.0)
    if pe >= 1.0:
        return 0.0
    return math.exp(nbits * math.log1p(-pe))


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True)
def _mix(z):  # type: ignore[no-untyped-def]
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def keyed_u(h0, a, b, c):  # type: ignore[no-untyped-def]
    """``swarm.rng.uniform_array(seed, purpose, *prefix, a, b, c)`` from the state ``h0``
    that ``swarm.rng.key_state(seed, purpose, *prefix)`` gives (non-negative ids)."""
    h = _mix(h0 + _GOLDEN + np.uint64(a))
    h = _mix(h + _GOLDEN + np.uint64(b))
    h = _mix(h + _GOLDEN + np.uint64(c))
    return float(h >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def near(qx, qy, px, py, r):  # type: ignore[no-untyped-def]
    """For each query point i, the points within ``r`` of it (``indptr``, ``idx``; each
    row sorted by point index): a grid of cells at least ``r`` wide, so a query scans at
    most 3 x 3 cells and the cost grows with the pairs found, not with all pairs."""
    nq, n = len(qx), len(px)
    indptr = np.zeros(nq + 1, dtype=np.int64)
    if n == 0 or nq == 0:
        return indptr, np.zeros(0, dtype=np.int64)
    x0, x1, y0, y1 = px[0], px[0], py[0], py[0]
    for i in range(n):
        x0, x1 = min(x0, px[i]), max(x1, px[i])
        y0, y1 = min(y0, py[i]), max(y1, py[i])
    c = max(r, 1e-9)
    # at most about 4 cells per point: coarser cells for sparse, wide sets
    while ((x1 - x0) / c + 1.0) * ((y1 - y0) / c + 1.0) > 4.0 * n + 16.0:
        c *= 2.0
    nx = int((x1 - x0) / c) + 1
    ny = int((y1 - y0) / c) + 1
    cell = np.empty(n, dtype=np.int64)
    cstart = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cx = min(int((px[i] - x0) / c), nx - 1)
        cy = min(int((py[i] - y0) / c), ny - 1)
        cell[i] = cx * ny + cy
        cstart[cell[i] + 1] += 1
    for k in range(nx * ny):
        cstart[k + 1] += cstart[k]
    fill = cstart[:-1].copy()
    members = np.empty(n, dtype=np.int64)
    for i in range(n):  # in index order: each cell's members sorted
        members[fill[cell[i]]] = i
        fill[cell[i]] += 1
    r2 = r * r
    cap = max(16, 8 * nq)
    idx = np.empty(cap, dtype=np.int64)
    m = 0
    for q in range(nq):
        ax = max(math.floor((qx[q] - r - x0) / c), 0)
        bx = min(math.floor((qx[q] + r - x0) / c), nx - 1)
        ay = max(math.floor((qy[q] - r - y0) / c), 0)
        by = min(math.floor((qy[q] + r - y0) / c), ny - 1)
        row0 = m
        for cx in range(ax, bx + 1):
            for cy in range(ay, by + 1):
                k = cx * ny + cy
                for t in range(cstart[k], cstart[k + 1]):
                    i = members[t]
                    dx = px[i] - qx[q]
                    dy = py[i] - qy[q]
                    if dx * dx + dy * dy <= r2:
                        if m == cap:
                            cap *= 2
                            grown = np.empty(cap, dtype=np.int64)
                            grown[:m] = idx[:m]
                            idx = grown
                        idx[m] = i
                        m += 1
        idx[row0:m].sort()
        indptr[q + 1] = m
    return indptr, idx[:m].copy()


@njit(cache=True)
def entries(off, nb, inv, sender_st, txp, f_sid, seq, ids, mean_sp, d_sp, h_fade, rayleigh,  # type: ignore[no-untyped-def]
            cap, sens, floor_on, floor, hearing, light):
    """The sparse rows of ``Medium._pairs`` (its docstring): frame f takes the stations
    ``nb[off[s]:off[s + 1]]`` near its sender (``s = inv[f]``), with the mean power
    ``txp[f] + mean_sp`` of each, Rayleigh fading keyed by (``f_sid[f]``, ``seq[f]``, the
    station's id) when ``rayleigh``; kept where the power reaches ``sens`` and, with
    ``floor_on``, the mean reaches ``floor`` or the power ``hearing``. Returns ``indptr``,
    the stations, the powers (mW) and the propagation delays."""
    nf = len(inv)
    total = 0
    for f in range(nf):
        total += off[inv[f] + 1] - off[inv[f]]
    st = np.empty(total, dtype=np.int64)
    pw = np.empty(total)
    prop = np.empty(total)
    indptr = np.zeros(nf + 1, dtype=np.int64)
    e = 0
    for f in range(nf):
        s = inv[f]
        for q in range(off[s], off[s + 1]):
            k = nb[q]
            if k == sender_st[f]:
                continue
            mean = txp[f] + mean_sp[q]
            rx = mean
            if rayleigh:
                u = keyed_u(h_fade, f_sid[f], seq[f], ids[k])
                rx = mean + 10.0 * math.log10(min(-math.log1p(-u), cap))
            if rx < sens:
                continue
            if floor_on and mean < floor and rx < hearing:
                continue
            st[e] = k
            pw[e] = 10.0 ** (rx / 10.0)
            prop[e] = d_sp[q] / light
            e += 1
        indptr[f + 1] = e
    return indptr, st[:e].copy(), pw[:e].copy(), prop[:e].copy()


@njit(cache=True)
def _at(s, f, a, e, arr, arr_n, ent_f, start, prop, air, rg, rj):  # type: ignore[no-untyped-def]
    """The entries of other frames at station s whose arrival there overlaps [a, e): their
    frames into ``rg``, the entries into ``rj`` (in the order the frames went on the air);
    returns how many."""
    n = 0
    for i in range(arr_n[s]):
        j = arr[s, i]
        g = ent_f[j]
        if g == f:
            continue
        ag = start[g] + prop[j]
        if ag < e and ag + air[g] > a:
            rg[n] = g
            rj[n] = j
            n += 1
    return n


@njit(cache=True)
def _busy(hist_s, hist_e, s, a, e):  # type: ignore[no-untyped-def]
    """Whether station s transmits at some time in [a, e) (its last three frames)."""
    for q in range(3):  # noqa: SIM110 (numba compiles no generator)
        if hist_s[s, q] < e and hist_e[s, q] > a:
            return True
    return False


@njit(cache=True)
def simulate(ip, fp, hkeys, sender, sender_id, seq, station_id, ready, air, start, dropped,  # type: ignore[no-untyped-def]
             pay_bits, q_indptr, q_frames, is_sender, indptr, indices, pw, prop, delivered, cause,
             asked):
    """The event loop over a phase's frames: their starts (under ``ip[I_ACCESS]``) and the
    reception (``delivered``, ``cause``) of every entry that is ``asked`` or can change one
    that is. An entry too weak for preamble detection changes no other (see ``_run``): when
    nobody asks for it, its reception is left undecided (not delivered, cause SNR)."""
    return _run(ip, fp, hkeys, sender, sender_id, seq, station_id, ready, air, start, dropped,
                pay_bits, q_indptr, q_frames, is_sender, indptr, indices, pw, prop, delivered,
                cause, asked, False)


@njit(cache=True)
def _run(ip, fp, hkeys, sender, sender_id, seq, station_id, ready, air, start, dropped,  # type: ignore[no-untyped-def]
         pay_bits, q_indptr, q_frames, is_sender, indptr, indices, pw, prop, delivered, cause,
         asked, starts_only):
    """``simulate``; with ``starts_only`` (an access window, where only the starts and drops
    are asked) it leaves out the work at a station that has no frame left to send: what a
    station hears, senses or receives changes only its own state, and once its last frame
    is on the air or dropped that state no longer decides any start. Without EIFS, the ends
    of receptions change no start either. Starts and drops are the same either way; the
    receptions it leaves out are left undecided (no entry of a window is asked)."""
    nf = len(sender)
    ns = len(is_sender)
    access = ip[I_ACCESS] == 1
    lora = ip[I_LORA] == 1
    const, bval, qframes = ip[I_CONST], ip[I_B], ip[I_QFRAMES]
    win, pd_on, pd_rssi, pd_thr = fp[P_WIN], fp[P_PD_ON] > 0, fp[P_PD_RSSI], fp[P_PD_THR]
    pre, sig, hdr_rate, rate, noise = fp[P_PRE], fp[P_SIG], fp[P_HDR_RATE], fp[P_RATE], fp[P_NOISE]
    cca, slot, difs, eifs, qdelay = fp[P_CCA], fp[P_SLOT], fp[P_DIFS], fp[P_EIFS], fp[P_QDELAY]
    cap_on, cap_mw, cap_win, bound = fp[P_CAP_ON] > 0, fp[P_CAP_MW], fp[P_CAP_WIN], fp[P_BOUND]
    hdr_bits, lora_floor, cw = fp[P_HDR_BITS], fp[P_LORA_FLOOR], ip[I_CW]

    lock_end = np.full(ns, -INF)
    lock_pos = np.full(ns, -1, dtype=np.int64)
    lock_time = np.full(ns, -INF)
    hist_s = np.full((ns, 3), INF)
    hist_e = np.full((ns, 3), -INF)
    locked = np.zeros(len(indices), dtype=np.bool_)
    lost = np.zeros(len(indices), dtype=np.bool_)
    # access state
    slots = np.zeros(ns, dtype=np.int64)
    bstart = np.full(ns, -INF)
    gstart = np.full(ns, -INF)
    req = np.zeros(ns, dtype=np.bool_)
    acc = np.full(ns, INF)
    ver = np.zeros(ns, dtype=np.int64)
    cs_on = np.full(ns, -INF)
    cs_end = np.full(ns, -INF)
    tx_end = np.full(ns, -INF)
    serving = np.full(ns, -1, dtype=np.int64)
    qpos = np.zeros(ns, dtype=np.int64)
    arrived = np.zeros(ns, dtype=np.int64)
    max_air = 0.0
    # frames of each station not yet on the air or dropped (starts_only: a station at 0 is
    # done, and the work at it is left out)
    left = np.empty(ns, dtype=np.int64)
    for s in range(ns):
        left[s] = q_indptr[s + 1] - q_indptr[s] if starts_only else 1
    rx_end_on = not starts_only or (access and eifs > difs)
    # a frame weaker than preamble detection asks can be no station's lock (nor capture
    # one: a capture margin of 0 dB or more is above a locked frame), so its detection
    # changes nothing but its own cause, which is left out unless asked; it still
    # interferes with the others
    undetectable = -INF
    if pd_on and (not cap_on or cap_mw >= 1.0):
        undetectable = pd_rssi
    ent_f = np.empty(len(indices), dtype=np.int64)  # the frame of each entry
    for f in range(nf):
        max_air = max(max_air, air[f])
        for k in range(indptr[f], indptr[f + 1]):
            ent_f[k] = f
    # each station's recent arrivals (entries, in the order their frames went on the air):
    # the frames that can overlap a reception there are among them
    arr = np.empty((ns if ns > 0 else 1, 8), dtype=np.int64)
    arr_n = np.zeros(ns if ns > 0 else 1, dtype=np.int64)
    rg = np.empty(8, dtype=np.int64)
    rj = np.empty(8, dtype=np.int64)

    heap = [(0.0, 0, 0, 0)]
    heap.pop()
    counter = 0
    if access:
        for f in range(nf):
            counter += 1
            heapq.heappush(heap, (ready[f], READY, counter, f))
    else:
        for f in range(nf):
            if not dropped[f] and start[f] < INF:
                counter += 1
                heapq.heappush(heap, (start[f], START, counter, f))

    cuts = np.empty(18, dtype=np.float64)

    while len(heap) > 0:
        t, kind, tag, x = heapq.heappop(heap)
        if kind == ACCESS:
            s = x
            if tag != ver[s] or not req[s]:
                continue
            f = serving[s]
            req[s] = False
            acc[s] = INF
            start[f] = t
            if starts_only:
                left[s] -= 1
            end = t + air[f]
            tx_end[s] = end
            gstart[s] = max(gstart[s], end + difs)
            counter += 1
            heapq.heappush(heap, (end, TXEND, counter, f))
            kind = START  # then go on the air below
            x = f
        if kind == START:
            f = x
            t = start[f]
            s = sender[f]
            hist_s[s, 2] = hist_s[s, 1]
            hist_e[s, 2] = hist_e[s, 1]
            hist_s[s, 1] = hist_s[s, 0]
            hist_e[s, 1] = hist_e[s, 0]
            hist_s[s, 0] = t
            hist_e[s, 0] = t + air[f]
            if lock_end[s] > t:  # a station that transmits stops receiving
                k = lock_pos[s]
                if k >= 0 and locked[k]:
                    locked[k] = False
                    lost[k] = True
                    cause[k] = HALF_DUPLEX
                lock_end[s] = t
            counter += 1
            heapq.heappush(heap, (t + win + bound, DETECT, counter, f))
            if rx_end_on:
                counter += 1
                heapq.heappush(heap, (t + air[f] + bound, RXEND, counter, f))
            # the frame arrives at its stations (arrivals that ended too long ago to meet a
            # reception still to be decided make room)
            horizon = t - max_air - bound - win
            for k in range(indptr[f], indptr[f + 1]):
                s2 = indices[k]
                if left[s2] == 0:
                    continue
                if arr_n[s2] == arr.shape[1]:
                    m = 0
                    for i in range(arr_n[s2]):
                        j = arr[s2, i]
                        if start[ent_f[j]] + prop[j] + air[ent_f[j]] > horizon:
                            arr[s2, m] = j
                            m += 1
                    arr_n[s2] = m
                    if m == arr.shape[1]:
                        grown = np.empty((arr.shape[0], 2 * m), dtype=np.int64)
                        grown[:, :m] = arr
                        arr = grown
                        rg = np.empty(2 * m, dtype=np.int64)
                        rj = np.empty(2 * m, dtype=np.int64)
                        if len(cuts) < 4 * m + 2:
                            cuts = np.empty(4 * m + 2, dtype=np.float64)
                arr[s2, arr_n[s2]] = k
                arr_n[s2] += 1
            if access:
                # carrier sense at the other senders
                for k in range(indptr[f], indptr[f + 1]):
                    s2 = indices[k]
                    if is_sender[s2] and pw[k] >= cca and left[s2] > 0:
                        on = t + prop[k] + win
                        e2 = t + prop[k] + air[f]
                        hit = on < acc[s2]
                        r = max(bstart[s2], gstart[s2])
                        if hit and on > r:
                            n = min(int((on - r) / slot + 1e-9), slots[s2])
                            if n > 0:
                                slots[s2] -= n
                                bstart[s2] = r + n * slot
                        gstart[s2] = max(gstart[s2], e2 + difs)
                        if on > cs_end[s2]:
                            cs_on[s2] = on
                        cs_end[s2] = max(cs_end[s2], e2)
                        if req[s2] and hit:
                            acc[s2] = max(bstart[s2], gstart[s2]) + slots[s2] * slot
                            ver[s2] += 1
                            counter += 1
                            heapq.heappush(heap, (acc[s2], ACCESS, ver[s2], s2))
            continue

        if kind in (READY, TXEND):
            f = x
            s = sender[f]
            if kind == READY:
                arrived[s] += 1
                if serving[s] >= 0:
                    if arrived[s] - qpos[s] > qframes:
                        dropped[f] = True
                        if starts_only:
                            left[s] -= 1
                        for k in range(indptr[f], indptr[f + 1]):
                            cause[k] = QUEUE
                    continue
            else:
                slots[s] = int(keyed_u(hkeys[2], sender_id[f], seq[f], 0) * (cw + 1))
                bstart[s] = t
                serving[s] = -1
            # the station's next frame (frames queued too long are dropped)
            g = -1
            i = qpos[s]
            while i < q_indptr[s + 1] - q_indptr[s]:
                h = q_frames[q_indptr[s] + i]
                if ready[h] > t:
                    break
                i += 1
                if dropped[h]:
                    continue
                if t - ready[h] > qdelay:
                    dropped[h] = True
                    if starts_only:
                        left[s] -= 1
                    for k in range(indptr[h], indptr[h + 1]):
                        cause[k] = QUEUE
                    continue
                g = h
                break
            qpos[s] = i
            if g < 0:
                continue
            serving[s] = g
            if kind == READY:
                r = max(bstart[s], gstart[s])
                if t > r and slots[s] > 0:
                    n = min(int((t - r) / slot + 1e-9), slots[s])
                    slots[s] -= n
                    bstart[s] = r + n * slot
                if slots[s] == 0:
                    busy = (cs_on[s] <= t < cs_end[s]) or tx_end[s] > t or lock_end[s] > t
                    if busy:
                        slots[s] = int(keyed_u(hkeys[3], sender_id[g], seq[g], 0) * (cw + 1))
                        bstart[s] = t
                    else:
                        bstart[s] = t + difs
            req[s] = True
            acc[s] = max(bstart[s], gstart[s]) + slots[s] * slot
            ver[s] += 1
            counter += 1
            heapq.heappush(heap, (acc[s], ACCESS, ver[s], s))
            continue

        # ---------------------------------------------------------- reception
        f = x
        tf = start[f]
        if kind == DETECT:
            for k in range(indptr[f], indptr[f + 1]):
                s = indices[k]
                if left[s] == 0 or (pw[k] < undetectable and not asked[k]):
                    continue
                a = tf + prop[k]
                pf = pw[k]
                # the other frames on the air at this station meanwhile
                nr = _at(s, f, a, a + air[f], arr, arr_n, ent_f, start, prop, air, rg, rj)
                if nr == 0 and lock_end[s] <= a and not _busy(hist_s, hist_e, s, a, a + air[f]):
                    cause[k] = SNR
                    pd_k = (not pd_on) or (pf >= pd_rssi and pf / noise >= pd_thr)
                    if pd_k:
                        hdr_k = lora or keyed_u(hkeys[0], sender_id[f], seq[f], station_id[s]) \
                            < chunk_success(pf / noise, hdr_bits, 2, 1)
                        lock_end[s] = a + air[f] if hdr_k else a + pre + sig
                        lock_pos[s] = k
                        lock_time[s] = a + win
                        locked[k] = hdr_k
                        if access and is_sender[s] and pf < cca:
                            _weak(s, a + win, lock_end[s], acc, req, bstart, gstart, slots,
                                  ver, cs_on, cs_end, slot, difs)
                            if req[s]:
                                counter += 1
                                heapq.heappush(heap, (acc[s], ACCESS, ver[s], s))
                    continue
                we = a + win
                tx = False
                for q in range(3):
                    if hist_s[s, q] <= we and hist_e[s, q] > a:
                        tx = True
                interf = 0.0
                stronger = False
                for r in range(nr):
                    j = rj[r]
                    g = rg[r]
                    ag = start[g] + prop[j]
                    eg = ag + air[g]
                    if ag < we and eg >= we:
                        interf += pw[j]
                    if ag >= a and ag <= we and pw[j] > pf:
                        stronger = True
                busy = lock_end[s] > a
                if cap_on and busy:
                    kc = lock_pos[s]
                    if kc >= 0 and pf > pw[kc] * cap_mw and a - lock_time[s] <= cap_win:
                        lost[kc] = True
                        locked[kc] = False
                        cause[kc] = COLLISION
                        lock_end[s] = -INF
                        busy = False
                snr = pf / (noise + interf)
                ok_pd = (not pd_on) or (pf >= pd_rssi and snr >= pd_thr)
                if tx or busy or stronger or not ok_pd:
                    if tx:
                        cause[k] = HALF_DUPLEX
                    elif busy or stronger or interf > 0:
                        cause[k] = COLLISION
                    else:
                        cause[k] = SNR
                    continue
                hdr_ok = True
                if not lora:
                    psr = _chunks(nr, rg, rj, pf, a + pre, a + pre + sig, hdr_rate, 2, 1,
                                  start, air, pw, prop, noise, cuts)
                    hdr_ok = keyed_u(hkeys[0], sender_id[f], seq[f], station_id[s]) < psr
                lock_end[s] = a + air[f] if hdr_ok else a + pre + sig
                lock_pos[s] = k
                lock_time[s] = a + win
                locked[k] = hdr_ok
                cause[k] = SNR if (hdr_ok or interf == 0) else COLLISION
                if access and is_sender[s] and pf < cca:
                    _weak(s, a + win, lock_end[s], acc, req, bstart, gstart, slots, ver,
                          cs_on, cs_end, slot, difs)
                    if req[s]:
                        counter += 1
                        heapq.heappush(heap, (acc[s], ACCESS, ver[s], s))
            continue

        # RXEND
        for k in range(indptr[f], indptr[f + 1]):
            if not locked[k]:
                continue
            s = indices[k]
            if left[s] == 0:
                locked[k] = False
                continue
            a = tf + prop[k]
            end = a + air[f]
            pf = pw[k]
            tx = False
            has_int = False
            nr = _at(s, f, a, end, arr, arr_n, ent_f, start, prop, air, rg, rj)
            if nr == 0 and not _busy(hist_s, hist_e, s, a, end):  # alone at this station
                if lora:
                    ok = pf / noise >= lora_floor
                else:
                    ok = keyed_u(hkeys[1], sender_id[f], seq[f], station_id[s]) \
                        < chunk_success(pf / noise, pay_bits[f], const, bval)
                ok = ok and not lost[k]
            else:
                for q in range(3):
                    if hist_s[s, q] <= end and hist_e[s, q] > a:
                        tx = True
                energy = 0.0
                for r in range(nr):
                    j = rj[r]
                    g = rg[r]
                    ag = start[g] + prop[j]
                    ov = min(ag + air[g], end) - max(ag, a)
                    if ov > 0:
                        has_int = True
                        energy += pw[j] * ov
                if not lora:
                    psr = _chunks(nr, rg, rj, pf, a + pre + sig, end, rate, const, bval,
                                  start, air, pw, prop, noise, cuts)
                    ok = keyed_u(hkeys[1], sender_id[f], seq[f], station_id[s]) < psr
                else:
                    ok = pf / noise >= lora_floor
                    if has_int:
                        ok = ok and cap_on and pf * air[f] >= cap_mw * energy
                ok = ok and not tx and not lost[k]
            delivered[k] = ok
            if ok:
                cause[k] = DELIVERED
            elif tx:
                cause[k] = HALF_DUPLEX
            elif has_int or lost[k]:
                cause[k] = COLLISION
            else:
                cause[k] = SNR
            locked[k] = False
            if access and eifs > difs and not ok and not tx and is_sender[s]:
                gstart[s] = max(gstart[s], end + eifs)
                if req[s]:
                    acc[s] = max(bstart[s], gstart[s]) + slots[s] * slot
                    ver[s] += 1
                    counter += 1
                    heapq.heappush(heap, (acc[s], ACCESS, ver[s], s))
    return 0


@njit(cache=True)
def _weak(s, on, end, acc, req, bstart, gstart, slots, ver, cs_on, cs_end, slot, difs):  # type: ignore[no-untyped-def]
    """A frame a sender has locked onto keeps its medium busy even below the CCA threshold
    (the caller pushes the new access time)."""
    hit = on < acc[s]
    r = max(bstart[s], gstart[s])
    if hit and on > r:
        n = min(int((on - r) / slot + 1e-9), slots[s])
        if n > 0:
            slots[s] -= n
            bstart[s] = r + n * slot
    gstart[s] = max(gstart[s], end + difs)
    if on > cs_end[s]:
        cs_on[s] = on
    cs_end[s] = max(cs_end[s], end)
    if req[s] and hit:
        acc[s] = max(bstart[s], gstart[s]) + slots[s] * slot
        ver[s] += 1
    return 0


@njit(cache=True)
def _chunks(nr, rg, rj, pf, t0, t1, rate, const, b, start, air, pw, prop, noise, cuts):  # type: ignore[no-untyped-def]
    """Success of the bits sent in [t0, t1] at a station where the frames ``rg[:nr]``
    arrive (their entries there ``rj[:nr]``, see ``_at``), interference constant between
    their changes (ns-3's chunks)."""
    m = 0
    cuts[m] = t0
    m += 1
    cuts[m] = t1
    m += 1
    for r in range(nr):
        j = rj[r]
        g = rg[r]
        ag = start[g] + prop[j]
        eg = ag + air[g]
        cuts[m] = min(max(ag, t0), t1)
        m += 1
        cuts[m] = min(max(eg, t0), t1)
        m += 1
    for i in range(1, m):  # insertion sort: a handful of points
        v = cuts[i]
        j = i - 1
        while j >= 0 and cuts[j] > v:
            cuts[j + 1] = cuts[j]
            j -= 1
        cuts[j + 1] = v
    psr = 1.0
    for i in range(m - 1):
        lo, hi = cuts[i], cuts[i + 1]
        if hi <= lo:
            continue
        mid = 0.5 * (lo + hi)
        interf = 0.0
        for r in range(nr):
            j = rj[r]
            g = rg[r]
            ag = start[g] + prop[j]
            if ag <= mid < ag + air[g]:
                interf += pw[j]
        nbits = math.floor(rate * (hi - lo) + 1e-6)
        psr *= chunk_success(pf / (noise + interf), nbits, const, b)
    return psr


@njit(cache=True)
def _tile_at(ut_x, ut_y, cx, cy):  # type: ignore[no-untyped-def]
    """Position of tile (cx, cy) among the sorted tiles, or -1."""
    lo, hi = 0, len(ut_x)
    while lo < hi:
        mid = (lo + hi) // 2
        if ut_x[mid] < cx or (ut_x[mid] == cx and ut_y[mid] < cy):
            lo = mid + 1
        else:
            hi = mid
    if lo < len(ut_x) and ut_x[lo] == cx and ut_y[lo] == cy:
        return lo
    return -1


@njit(cache=True)
def access_tiles(ip, fp, hkeys, sender, sender_id, seq, station_id, ready, air, pay_bits,  # type: ignore[no-untyped-def]
                 indptr, indices, pw, prop, stx, sty, tkx, tky, by_tile, ut_x, ut_y, ut_ptr,
                 tile, halo, start, dropped):
    """The access rule (docs/channel.md, "Locality"): each frame's start time (and whether
    its queue dropped it) from the exact simulation of the frames whose senders lie in its
    tile grown by ``halo``, with their entries at those senders only. Frames are in the
    canonical order (their senders' station indices non-decreasing); ``tkx``, ``tky`` are
    each frame's tile, ``by_tile`` the frames grouped by tile, ``ut_*`` the tiles sorted
    with their ranges in ``by_tile``."""
    nf, ns = len(sender), len(station_id)
    reach_t = math.ceil(halo / tile - 1e-12)
    loc = np.full(ns, -1, dtype=np.int64)
    win = np.empty(nf, dtype=np.int64)
    for u in range(len(ut_x)):
        cx, cy = ut_x[u], ut_y[u]
        x0, x1 = cx * tile - halo, (cx + 1) * tile + halo
        y0, y1 = cy * tile - halo, (cy + 1) * tile + halo
        m = 0
        for dx in range(-reach_t, reach_t + 1):
            for dy in range(-reach_t, reach_t + 1):
                v = _tile_at(ut_x, ut_y, cx + dx, cy + dy)
                if v < 0:
                    continue
                for t in range(ut_ptr[v], ut_ptr[v + 1]):
                    f = by_tile[t]
                    x, y = stx[sender[f]], sty[sender[f]]
                    if x >= x0 and x <= x1 and y >= y0 and y <= y1:
                        win[m] = f
                        m += 1
        fr = np.sort(win[:m])
        # the window's stations: its frames' senders, in the global order
        n_s = 0
        w_sender = np.empty(m, dtype=np.int64)
        for i in range(m):
            s = sender[fr[i]]
            if loc[s] < 0:
                loc[s] = n_s
                n_s += 1
            w_sender[i] = loc[s]
        w_station = np.empty(n_s, dtype=np.int64)
        q_indptr = np.zeros(n_s + 1, dtype=np.int64)
        for i in range(m):
            s = sender[fr[i]]
            w_station[loc[s]] = s
            q_indptr[loc[s] + 1] += 1
        for i in range(n_s):
            q_indptr[i + 1] += q_indptr[i]
        # the entries at the window's senders
        w_indptr = np.zeros(m + 1, dtype=np.int64)
        n_e = 0
        for i in range(m):
            f = fr[i]
            for k in range(indptr[f], indptr[f + 1]):
                if loc[indices[k]] >= 0:
                    n_e += 1
            w_indptr[i + 1] = n_e
        w_idx = np.empty(n_e, dtype=np.int64)
        w_pw = np.empty(n_e)
        w_prop = np.empty(n_e)
        e = 0
        for i in range(m):
            f = fr[i]
            for k in range(indptr[f], indptr[f + 1]):
                s = loc[indices[k]]
                if s >= 0:
                    w_idx[e] = s
                    w_pw[e] = pw[k]
                    w_prop[e] = prop[k]
                    e += 1
        w_start = np.full(m, INF)
        w_drop = np.zeros(m, dtype=np.bool_)
        w_sid = np.empty(m, dtype=np.int64)
        w_seq = np.empty(m, dtype=np.int64)
        w_ready = np.empty(m)
        w_air = np.empty(m)
        w_bits = np.empty(m)
        for i in range(m):
            f = fr[i]
            w_sid[i], w_seq[i], w_ready[i], w_air[i], w_bits[i] = \
                sender_id[f], seq[f], ready[f], air[f], pay_bits[f]
        _run(ip, fp, hkeys, w_sender, w_sid, w_seq, station_id[w_station], w_ready, w_air,
             w_start, w_drop, w_bits, q_indptr, np.arange(m), np.ones(n_s, dtype=np.bool_),
             w_indptr, w_idx, w_pw, w_prop, np.zeros(n_e, dtype=np.bool_),
             np.full(n_e, SNR, dtype=np.int8), np.zeros(n_e, dtype=np.bool_), True)
        for i in range(m):
            f = fr[i]
            if tkx[f] == cx and tky[f] == cy:
                start[f] = w_start[i]
                dropped[f] = w_drop[i]
        for i in range(n_s):
            loc[w_station[i]] = -1
    return 0
