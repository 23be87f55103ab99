"""The medium's contract: keyed and order-free, the post-idle rule, half duplex, and the
locality rule (a host that knows the frames within knowledge_range_m of its receivers gets
the outcomes of one that knows them all)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.radio.channel.medium import Medium, Receivers, Transmissions
from swarm.radio.channel.profiles import load_profile
from swarm.rng import uniform_array


def _ring(n: int, r: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return r * np.cos(a), r * np.sin(a)


def _rows(out: object, tx: Transmissions) -> dict[tuple[int, float, int], tuple[bool, int, float]]:
    o = out  # type: ignore[assignment]
    return {(int(tx.sender[f]), float(tx.ready_s[f]), int(r)): (bool(d), int(c), float(s))
            for f, r, d, c, s in zip(o.tx, o.receiver, o.delivered, o.cause, o.start_s,
                                     strict=True)}


def test_frames_ready_at_one_instant_all_collide() -> None:
    n = 6
    x, y = _ring(n)
    ids = np.arange(n)
    tx = Transmissions(ids, x, y, np.full(n, 100), np.full(n, 0.5))
    out = Medium("ns3-80211a", 0).run(0, 0, tx, Receivers(ids, x, y))
    # the post-idle rule: an idle medium and no backoff pending -> all go after DIFS
    assert np.allclose(out.start_s, 0.5 + 34e-6)
    assert not out.delivered.any()
    assert set(out.cause.tolist()) == {4}  # every receiver was transmitting


def test_spread_frames_defer_and_get_through() -> None:
    n = 5
    x, y = _ring(n)
    ids = np.arange(n)
    ready = 0.5 + np.arange(n) * 1e-3  # a millisecond apart: each finds the medium idle
    out = Medium("ns3-80211a", 0).run(0, 0, Transmissions(ids, x, y, np.full(n, 100), ready),
                                      Receivers(ids, x, y))
    assert out.delivered.all()
    assert np.allclose(out.start_s, ready[out.tx] + 34e-6)


def test_same_inputs_same_outcome_in_any_order() -> None:
    n = 12
    x, y = _ring(n, 20.0)
    ids = np.arange(n) * 3 + 1
    ready = 0.01 + uniform_array(1, "t", np.arange(n)) * 1e-3
    tx = Transmissions(ids, x, y, np.full(n, 80), ready)
    rx = Receivers(ids, x, y)
    med = Medium("ns3-80211a-rayleigh", 9)
    a = _rows(med.run(2, 5, tx, rx), tx)
    perm = np.random.default_rng(0).permutation(n)
    tx2 = Transmissions(ids[perm], x[perm], y[perm], np.full(n, 80), ready[perm])
    rperm = np.random.default_rng(1).permutation(n)
    b = _rows(Medium("ns3-80211a-rayleigh", 9).run(2, 5, tx2, Receivers(ids[rperm], x[rperm],
                                                                          y[rperm])), tx2)
    assert a == b
    # another seed, epoch or phase draws anew
    c = _rows(Medium("ns3-80211a-rayleigh", 10).run(2, 5, tx, rx), tx)
    assert a != c


def test_pairs_select_rows() -> None:
    n = 4
    x, y = _ring(n)
    ids = np.arange(n)
    tx = Transmissions(ids, x, y, np.full(n, 50), np.arange(n) * 1e-3)
    rx = Receivers(ids, x, y)
    full = Medium("ns3-80211a", 0).run(0, 0, tx, rx)
    some = Medium("ns3-80211a", 0).run(0, 0, tx, rx, (np.array([2, 0]), np.array([1, 3])))
    assert some.tx.tolist() == [2, 0] and some.receiver.tolist() == [1, 3]
    pick = {(int(f), int(r)): bool(d) for f, r, d in zip(full.tx, full.receiver, full.delivered,
                                                         strict=True)}
    assert some.delivered.tolist() == [pick[(2, 1)], pick[(0, 3)]]


def test_bad_frames_are_refused_in_one_line() -> None:
    with pytest.raises(ValueError, match="wifi: its link budget is scaled to a radius"):
        Medium("wifi", 0)
    med = Medium("wifi", 0, radius_km=8.0)
    assert med.profile.link_budget == "absolute" and med.profile.tx_power_dbm > 16.0206
    rx = Receivers(np.array([0]), np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError, match="ready_s: every value must be a finite number"):
        med.run(0, 0, Transmissions(np.array([1]), np.zeros(1), np.zeros(1), np.array([5]),
                                    np.array([np.nan])), rx)
    with pytest.raises(ValueError, match="nbytes"):
        med.run(0, 0, Transmissions(np.array([1]), np.zeros(1), np.zeros(1), np.array([-5]),
                                    np.zeros(1)), rx)
    with pytest.raises(ValueError, match="the ideal radio has no medium"):
        Medium("ideal", 0)


def test_a_host_that_knows_the_frames_within_its_knowledge_range_agrees() -> None:
    prof = load_profile("ns3-80211a").model_copy(update={"tx_power_dbm": 0.0})
    med = Medium(prof, 5)
    reach = med.knowledge_range_m()
    # the halo is what a sender can sense or lock onto; the interference range reaches further
    assert med.reception_range_m() <= med.access_halo_m() < med.interference_range_m() < reach
    # clusters of 6 nodes within 20 m, 30 clusters over 3 km: several access tiles
    rng = np.random.default_rng(4)
    centres = rng.uniform(0, 3000, (30, 2))
    pts = np.repeat(centres, 6, axis=0) + rng.uniform(-10, 10, (180, 2))
    ids = np.arange(180)
    ready = uniform_array(5, "t", ids) * 2e-3
    tx = Transmissions(ids, pts[:, 0], pts[:, 1], np.full(180, 100), ready)
    rx_all = Receivers(ids, pts[:, 0], pts[:, 1])
    full = med.run(1, 3, tx, rx_all)
    assert 0 < full.delivered.mean() < 1 and (full.cause == 2).any()
    # a host with the agents of the first cluster knows only frames within its reach
    mine = ids[:6]
    d = np.hypot(pts[:, None, 0] - pts[None, mine, 0], pts[:, None, 1] - pts[None, mine, 1])
    known = np.flatnonzero(d.min(axis=1) <= reach)
    assert len(known) < 180
    part = Medium(prof, 5).run(1, 3, Transmissions(ids[known], pts[known, 0], pts[known, 1],
                                                  np.full(len(known), 100), ready[known]),
                               Receivers(mine, pts[mine, 0], pts[mine, 1]))
    want = {(int(ids[f]), int(r)): (bool(dl), int(c), float(s))
            for f, r, dl, c, s in zip(full.tx, full.receiver, full.delivered, full.cause,
                                      full.start_s, strict=True) if r in set(mine.tolist())}
    got = {(int(ids[known][f]), int(r)): (bool(dl), int(c), float(s))
           for f, r, dl, c, s in zip(part.tx, part.receiver, part.delivered, part.cause,
                                     part.start_s, strict=True)}
    assert {k: v for k, v in want.items() if k[0] in set(ids[known].tolist())} == got
    # and what the host does not know does not reach its receivers
    assert all(not v[0] for k, v in want.items() if k[0] not in set(ids[known].tolist()))


def test_the_compiled_loop_draws_the_keys_of_swarm_rng() -> None:
    from swarm.radio.channel.kernel import keyed_u
    from swarm.rng import key_state, uniform_prefixed

    h0 = np.uint64(key_state(5, "rx-payload", 2, 7))
    want = uniform_prefixed(5, "rx-payload", (2, 7), np.array([3, 0, 91]), np.array([1, 4, 0]),
                            np.array([12, 6, 2**40]))
    got = [keyed_u(h0, a, b, c) for a, b, c in [(3, 1, 12), (0, 4, 6), (91, 0, 2**40)]]
    assert got == want.tolist()


def test_the_grid_finds_exactly_the_stations_within_reach() -> None:
    from swarm.radio.channel.kernel import near

    rng = np.random.default_rng(2)
    # a dense cluster, a far outlier (the grid coarsens rather than span it cell by cell),
    # points exactly at the reach, and queries outside the points' extent
    pts = np.concatenate([rng.uniform(0, 400, (300, 2)), [[1e9, -1e9], [0.0, 50.0]]])
    qs = np.concatenate([pts[:40], [[-60.0, 0.0], [2e9, 0.0], [0.0, 0.0]]])
    for r in (0.0, 50.0, 130.0, 5e9):
        indptr, idx = near(qs[:, 0], qs[:, 1], pts[:, 0], pts[:, 1], r)
        d2 = (qs[:, None, 0] - pts[None, :, 0]) ** 2 + (qs[:, None, 1] - pts[None, :, 1]) ** 2
        for q in range(len(qs)):
            assert idx[indptr[q]:indptr[q + 1]].tolist() == np.flatnonzero(d2[q] <= r * r).tolist()
