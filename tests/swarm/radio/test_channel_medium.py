"""The medium's contract: keyed and order-free, the post-idle rule, half duplex, and the
locality rule (a host that knows the frames within knowledge_range_m of its receivers gets
the outcomes of one that knows them all)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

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
    # the loop the medium runs (the built extension; the JIT form where it is asked for):
    # importing the JIT source's function would compile it here, 4-5 s on a fresh checkout.
    # The entry points take C-contiguous arrays, as the medium gives them (the built form
    # refuses a column view of an (n, 2) array: the test below)
    from swarm.radio.channel.compiled import kernel

    def near(qx: Any, qy: Any, px: Any, py: Any, r: float) -> Any:
        c = np.ascontiguousarray
        return kernel().near(c(qx), c(qy), c(px), c(py), r)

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


def test_the_loop_refuses_arrays_it_was_not_compiled_for_naming_the_argument() -> None:
    # the built form reads every array as C-contiguous of one type: a strided view would be
    # read wrongly (its rows out of place) and another type could crash the process, so
    # its entry points check their arguments (ARGS), and ARGS agrees with the source
    import ast

    from swarm.radio.channel import compiled

    src = ast.parse((Path(compiled.__file__).parent / "kernel.py").read_text())
    arity = {f.name: len(f.args.args) for f in src.body if isinstance(f, ast.FunctionDef)}
    assert {n: len(a) for n, (a, _) in compiled.ARGS.items()} == {
        n: arity[n] for n in compiled.ENTRY_POINTS}
    seen: list[tuple[Any, ...]] = []

    def loop_near(*a: Any) -> str:
        seen.append(a)
        return "ran"

    near = compiled._guarded("near", loop_near)
    x = np.arange(8, dtype=np.float64)
    assert near(x, x, x, x, 2.0) == "ran" and len(seen) == 1
    for args, says in (((x[::2], x[:4], x, x, 2.0), "argument 1 must be a C-contiguous 1-d "
                                                     "float64 array, not a 1-d float64 array view"),
                       ((x, x.astype(np.float32), x, x, 2.0), "argument 2 must be a C-contiguous "
                                                             "1-d float64 array, not a 1-d float32"),
                       ((x, x, x.reshape(2, 4), x, 2.0), "argument 3 must be a C-contiguous 1-d "
                                                         "float64 array, not a 2-d float64"),
                       ((x, x, x, list(x), 2.0), "argument 4 must be a C-contiguous 1-d float64 "
                                                 "array, not list"),
                       ((x, x, x, x), "near takes 5 arguments, not 4")):
        with pytest.raises(TypeError, match=re.escape(says)):
            near(*args)
    assert len(seen) == 1  # nothing refused reached the loop
    loop = compiled.kernel()
    if str(getattr(loop, "__file__", "")).endswith(".so"):  # the built form is guarded
        with pytest.raises(TypeError, match="argument 1 must be a C-contiguous"):
            loop.near(x[::2], x[:4], x, x, 2.0)


def _crowd(seed: int, n: int, side_m: float, frames: int, spread_s: float
           ) -> tuple[Transmissions, Receivers]:
    """n stations over a square, each with 1..frames frames of mixed sizes ready within
    spread_s (queues fill, some frames wait, some are dropped)."""
    rng = np.random.default_rng(seed)
    ids = rng.choice(10 * n, n, replace=False)
    x, y = rng.uniform(0, side_m, n), rng.uniform(0, side_m, n)
    per = rng.integers(1, frames + 1, n)
    s = np.repeat(np.arange(n), per)
    tx = Transmissions(ids[s], x[s], y[s], rng.integers(20, 1500, len(s)),
                       rng.uniform(0, spread_s, len(s)))
    return tx, Receivers(ids, x, y)


def _small_rayleigh() -> Medium:
    # ns3-80211a-rayleigh at 0 dBm: preamble detection, EIFS and fading, tiles of a few
    # hundred metres; short queues, so that some frames are dropped
    prof = load_profile("ns3-80211a-rayleigh")
    csma = prof.csma.model_copy(update={"queue_frames": 2, "queue_delay_s": 4e-3})
    return Medium(prof.model_copy(update={"tx_power_dbm": 0.0, "csma": csma}), 7)


def test_each_access_window_is_the_exact_simulation_of_its_frames(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The access rule, against a reference written from its definition: each frame's start
    (and drop) is the one of the full simulation (every reception decided) of the frames
    whose senders lie in its tile grown by the halo, with their entries at those senders
    only. The compiled windows leave out the receptions that cannot change a start."""
    from swarm.radio.channel import compiled
    from swarm.radio.channel.engine import Engine, WorldInput
    from swarm.radio.channel.medium import warm_kernel

    compiled.kernel(warm_kernel)  # (a cold JIT cache warms up on tiny worlds: not spied on)
    med = _small_rayleigh()
    tile, halo = med.access_tile_m(), med.access_halo_m()
    tx, rx = _crowd(3, 160, 3.2 * tile, 3, 4e-3)
    seen: list[tuple[Engine, WorldInput, np.ndarray, np.ndarray]] = []
    real = Engine.access_tiles

    def spy(self: Engine, w: WorldInput, tile_m: float, halo_m: float
            ) -> tuple[np.ndarray, np.ndarray]:
        start, dropped = real(self, w, tile_m, halo_m)
        seen.append((self, w, start, dropped))
        return start, dropped

    monkeypatch.setattr(Engine, "access_tiles", spy)
    med.run(0, 0, tx, rx)
    (eng, w, start, dropped), = seen
    fx, fy = w.station_x[w.sender], w.station_y[w.sender]
    tkx, tky = np.floor(fx / tile), np.floor(fy / tile)
    want_start, want_drop = np.full(len(fx), np.inf), np.zeros(len(fx), dtype=bool)
    tiles = sorted(set(zip(tkx.tolist(), tky.tolist(), strict=True)))
    assert len(tiles) >= 9
    for cx, cy in tiles:
        fr = np.flatnonzero((fx >= cx * tile - halo) & (fx <= (cx + 1) * tile + halo)
                            & (fy >= cy * tile - halo) & (fy <= (cy + 1) * tile + halo))
        st = np.unique(w.sender[fr])
        loc = np.full(len(w.station_id), -1)
        loc[st] = np.arange(len(st))
        ks = [np.arange(w.indptr[f], w.indptr[f + 1]) for f in fr]
        ks = [k[loc[w.indices[k]] >= 0] for k in ks]
        kk = np.concatenate(ks).astype(np.int64)
        sub = WorldInput(loc[w.sender[fr]], w.sender_id[fr], w.seq[fr], w.ready[fr],
                         w.airtime[fr], w.station_id[st],
                         np.concatenate([[0], np.cumsum([len(k) for k in ks])]).astype(np.int64),
                         loc[w.indices[kk]].astype(np.int64), w.power_mw[kk], w.prop_s[kk],
                         None, np.ones(len(st), dtype=bool), w.station_x[st], w.station_y[st])
        res = eng.run(sub)
        core = (tkx[fr] == cx) & (tky[fr] == cy)
        want_start[fr[core]] = res.start[core]
        want_drop[fr[core]] = res.dropped[core]
    assert 0 < want_drop.sum() < len(fx) // 2  # queues overflowed somewhere
    assert np.array_equal(start, want_start) and np.array_equal(dropped, want_drop)


def test_the_pairs_asked_get_their_rows_of_the_whole_answer() -> None:
    """Receptions nobody asks for, too weak to be detected, are left undecided: what the
    asked pairs get is what they get when every pair is asked (several tiles, fading, EIFS,
    weak pairs among those asked)."""
    med = _small_rayleigh()
    tx, rx = _crowd(5, 120, 2.5 * med.access_tile_m(), 2, 3e-3)
    full = med.run(4, 1, tx, rx)
    # every frame at every receiver: most pairs are out of range (cause 1); ask for 400 of
    # those that were in range and 400 others
    near = np.flatnonzero(full.delivered | (full.cause != 1))
    assert full.delivered.sum() > 100 and (full.cause == 2).sum() > 100
    rng = np.random.default_rng(6)
    pick = np.concatenate([rng.choice(near, 400, replace=False),
                           rng.choice(len(full.tx), 400, replace=False)])
    some = _small_rayleigh().run(4, 1, tx, rx, (full.tx[pick], _index(rx, full.receiver[pick])))
    for a, b in zip(some, full, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b)[pick], equal_nan=True)
    # and an asked weak pair is decided, not left out: under ns3-80211a (no fading, preamble
    # detection at -82 dBm, about 51 m) a receiver at 0 m, a strong sender at 10 m and a
    # weak one at 100 m (-90 dBm there) that cannot sense each other send at one instant;
    # the weak frame is lost at the receiver to the strong one (cause 2), asked alone or
    # with every pair
    x, y = np.array([10.0, 100.0]), np.zeros(2)
    pair = Transmissions(np.array([1, 2]), x, y, np.full(2, 100), np.full(2, 0.5))
    r0 = Receivers(np.array([0]), np.zeros(1), np.zeros(1))
    for asked in (None, (np.array([1]), np.array([0]))):
        out = Medium("ns3-80211a", 0).run(0, 0, pair, r0, asked)
        weak = int(np.flatnonzero(out.tx == 1)[0])
        assert not out.delivered[weak] and out.cause[weak] == 2, out


def _index(rx: Receivers, ids: np.ndarray) -> np.ndarray:
    pos = {int(r): i for i, r in enumerate(rx.receiver)}
    return np.array([pos[int(i)] for i in ids], dtype=np.int64)


def test_a_medium_asked_again_in_an_epoch_answers_as_a_fresh_one() -> None:
    """The stations near each sender are kept from one call to the next (the phases of an
    epoch ask the same): kept only while the epoch, the stations, their places and the
    senders are the same."""
    tx, rx = _crowd(8, 60, 2.0 * _small_rayleigh().access_tile_m(), 2, 3e-3)
    moved = Transmissions(tx.sender, tx.x_m + (tx.sender == tx.sender[0]) * 90.0, tx.y_m,
                          tx.nbytes, tx.ready_s)
    rx_moved = Receivers(rx.receiver, rx.x_m + (rx.receiver == tx.sender[0]) * 90.0, rx.y_m)
    fewer = Transmissions(tx.sender[5:], tx.x_m[5:], tx.y_m[5:], tx.nbytes[5:], tx.ready_s[5:])
    kept = _small_rayleigh()
    for epoch, phase, t, r in [(2, 0, tx, rx), (2, 1, tx, rx), (2, 2, moved, rx_moved),
                               (2, 3, fewer, rx), (3, 0, tx, rx), (2, 4, tx, rx)]:
        a, b = kept.run(epoch, phase, t, r), _small_rayleigh().run(epoch, phase, t, r)
        assert all(np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
                   for x, y in zip(a, b, strict=True))
