"""The medium's event loop, compiled (numba): the same rules as ``engine`` describes, one
scalar step at a time. Frames' stations are in CSR form (``indptr``, ``indices``, with the
pair's power, propagation delay, no-interference outcomes and keyed draws per entry).

Numba compiles this once per installation (``cache=True``); the module is imported only
when a medium runs, so commands and hosts that never simulate a channel do not load it.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

DELIVERED, SNR, COLLISION, BURST, HALF_DUPLEX, QUEUE = 0, 1, 2, 3, 4, 5
RXEND, DETECT, TXEND, START, READY, ACCESS = 0, 1, 2, 3, 4, 5
INF = np.inf

# parameter slots of the float vector
P_WIN, P_PD_ON, P_PD_RSSI, P_PD_THR, P_PRE, P_SIG, P_HDR_RATE, P_RATE, P_NOISE, P_CCA, \
    P_SLOT, P_DIFS, P_EIFS, P_QDELAY, P_CAP_ON, P_CAP_MW, P_CAP_WIN, P_BOUND, P_HDR_BITS, \
    P_LORA_FLOOR = range(20)
# integer parameters
I_ACCESS, I_LORA, I_CONST, I_B, I_QFRAMES, I_CW = range(6)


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
def _find(indptr, indices, g, s, dpos):  # type: ignore[no-untyped-def]
    """Position of station s in frame g's row, or -1 (from the dense table when the world
    has one, else by bisection of the sorted row)."""
    if dpos.shape[0] > 1:
        return dpos[g, s]
    lo, hi = indptr[g], indptr[g + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        v = indices[mid]
        if v < s:
            lo = mid + 1
        elif v > s:
            hi = mid
        else:
            return mid
    return -1


@njit(cache=True)
def simulate(ip, fp, hkeys, sender, sender_id, seq, station_id, ready, air, start, dropped,  # type: ignore[no-untyped-def]
             pay_bits, q_indptr, q_frames, is_sender, indptr, indices, pw, prop, delivered, cause,
             dpos):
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
    for f in range(nf):
        max_air = max(max_air, air[f])

    heap = [(0.0, 0, 0, 0)]
    heap.pop()
    counter = 0
    active = np.empty(nf if nf > 0 else 1, dtype=np.int64)
    n_act = 0
    if access:
        for f in range(nf):
            counter += 1
            heapq.heappush(heap, (ready[f], READY, counter, f))
    else:
        for f in range(nf):
            if not dropped[f] and start[f] < INF:
                counter += 1
                heapq.heappush(heap, (start[f], START, counter, f))

    ovl = np.empty(nf if nf > 0 else 1, dtype=np.int64)
    cuts = np.empty(2 * nf + 2 if nf > 0 else 2, dtype=np.float64)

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
            active[n_act] = f
            n_act += 1
            counter += 1
            heapq.heappush(heap, (t + win + bound, DETECT, counter, f))
            counter += 1
            heapq.heappush(heap, (t + air[f] + bound, RXEND, counter, f))
            if access:
                # carrier sense at the other senders
                for k in range(indptr[f], indptr[f + 1]):
                    s2 = indices[k]
                    if is_sender[s2] and pw[k] >= cca:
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
        # frames that overlap f's reception at one of its stations
        t0 = tf - bound
        t1 = tf + air[f] + bound
        floor_t = t0 - bound - max_air
        no = 0
        n_keep = 0
        for q0 in range(n_act):
            g = active[q0]
            sg = start[g]
            eg = sg + air[g]
            if eg >= floor_t:
                active[n_keep] = g
                n_keep += 1
                if g != f and sg <= t1 and eg >= t0:
                    hitg = False
                    for k in range(indptr[f], indptr[f + 1]):
                        s = indices[k]
                        af = tf + prop[k]
                        ef = af + air[f]
                        if sender[g] == s:
                            if sg < ef and eg > af:
                                hitg = True
                                break
                            continue
                        j = _find(indptr, indices, g, s, dpos)
                        if j >= 0:
                            ag = sg + prop[j]
                            if ag < ef and ag + air[g] > af:
                                hitg = True
                                break
                    if hitg:
                        ovl[no] = g
                        no += 1
        n_act = n_keep

        if kind == DETECT:
            for k in range(indptr[f], indptr[f + 1]):
                s = indices[k]
                a = tf + prop[k]
                pf = pw[k]
                if no == 0 and lock_end[s] <= a:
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
                for q in range(no):
                    g = ovl[q]
                    j = _find(indptr, indices, g, s, dpos)
                    if j < 0:
                        continue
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
                    psr = _chunks(f, s, pf, a + pre, a + pre + sig, ovl, no, hdr_rate, 2, 1,
                                  start, air, indptr, indices, pw, prop, noise, cuts, dpos)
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
            a = tf + prop[k]
            end = a + air[f]
            pf = pw[k]
            tx = False
            has_int = False
            if no == 0:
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
                for q in range(no):
                    g = ovl[q]
                    j = _find(indptr, indices, g, s, dpos)
                    if j < 0:
                        continue
                    ag = start[g] + prop[j]
                    ov = min(ag + air[g], end) - max(ag, a)
                    if ov > 0:
                        has_int = True
                        energy += pw[j] * ov
                if not lora:
                    psr = _chunks(f, s, pf, a + pre + sig, end, ovl, no, rate, const, bval,
                                  start, air, indptr, indices, pw, prop, noise, cuts, dpos)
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
def _chunks(f, s, pf, t0, t1, ovl, no, rate, const, b, start, air, indptr, indices, pw,  # type: ignore[no-untyped-def]
            prop, noise, cuts, dpos):
    """Success of the bits sent in [t0, t1] at station s, interference constant between its
    changes (ns-3's chunks)."""
    m = 0
    cuts[m] = t0
    m += 1
    cuts[m] = t1
    m += 1
    for q in range(no):
        g = ovl[q]
        j = _find(indptr, indices, g, s, dpos)
        if j < 0:
            continue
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
        for q in range(no):
            g = ovl[q]
            j = _find(indptr, indices, g, s, dpos)
            if j < 0:
                continue
            ag = start[g] + prop[j]
            if ag <= mid < ag + air[g]:
                interf += pw[j]
        nbits = math.floor(rate * (hi - lo) + 1e-6)
        psr *= chunk_success(pf / (noise + interf), nbits, const, b)
    return psr
