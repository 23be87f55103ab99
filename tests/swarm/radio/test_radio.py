"""The radio model: range rule on true positions, keyed loss, partitions, failures."""

from __future__ import annotations

import numpy as np

from swarm.radio import Partition, RadioConfig, RadioFailure, RadioModel, make_radio


def model(cfg: RadioConfig, xy: list[tuple[float, float]], radius: list[float],
          epoch: int = 0) -> RadioModel:
    m = make_radio(cfg, seed=7)
    m.begin_epoch(epoch, np.arange(len(xy)), np.array(xy, float), np.array(radius, float))
    return m


def deliveries(m: RadioModel, senders: np.ndarray, receivers: np.ndarray,
               phase: int) -> tuple[np.ndarray, np.ndarray]:
    """(delivered, heard-but-dropped) as sender x receiver matrices, from the one radio API."""
    h = m.hear(senders, receivers, phase)
    d = np.zeros((len(senders), len(receivers)), dtype=bool)
    lost = np.zeros_like(d)
    si = {int(s): k for k, s in enumerate(senders)}
    ri = {int(r): k for k, r in enumerate(receivers)}
    for s, r, x in zip(h.sender.tolist(), h.receiver.tolist(), h.lost.tolist(), strict=True):
        (lost if x else d)[si[s], ri[r]] = True
    return d, lost


def test_a_frame_one_metre_beyond_the_sender_radius_is_not_delivered() -> None:
    m = model(RadioConfig(), [(0, 0), (8.0, 0), (8.001, 0)], [8, 8, 8])
    delivered, dropped = deliveries(m, np.array([0]), np.array([1, 2]), phase=0)
    assert delivered.tolist() == [[True, False]]
    assert not dropped.any()


def test_range_is_the_senders_radius_unless_the_min_rule_is_chosen() -> None:
    xy, radius = [(0, 0), (6, 0)], [8, 4]
    d, _ = deliveries(model(RadioConfig(), xy, radius), np.array([0, 1]), np.array([0, 1]), 0)
    assert d.tolist() == [[False, True], [False, False]]  # 1's 4 km do not reach 0
    d, _ = deliveries(model(RadioConfig(range_rule="min"), xy, radius),
                      np.array([0, 1]), np.array([0, 1]), 0)
    assert not d.any()


def test_agents_not_on_the_air_neither_send_nor_receive() -> None:
    m = model(RadioConfig(), [(0, 0), (1, 0)], [8, 8])
    d, _ = deliveries(m, np.array([0, 5]), np.array([1, 5]), 0)
    assert d.tolist() == [[True, False], [False, False]]


def test_loss_is_independent_keyed_and_near_its_rate() -> None:
    n = 101
    xy = [(0.0, 0.0)] * n
    m = model(RadioConfig(loss=0.2), xy, [1.0] * n)
    ids = np.arange(n)
    d1, lost1 = deliveries(m, ids, ids, phase=3)
    d2, _ = deliveries(model(RadioConfig(loss=0.2), xy, [1.0] * n), ids, ids, phase=3)
    assert (d1 == d2).all()  # the same frames are lost in every run and runtime
    rate = lost1.sum() / (n * (n - 1))
    assert abs(rate - 0.2) < 0.01
    d3, _ = deliveries(m, ids, ids, phase=4)
    assert (d1 != d3).any()


def test_partitions_cut_agent_sets_during_their_epochs_only() -> None:
    cfg = RadioConfig(partitions=(Partition(from_epoch=2, to_epoch=4, agents=(0, 1)),))
    xy, r = [(0, 0), (1, 0), (2, 0)], [8, 8, 8]
    ids = np.arange(3)
    d, lost = deliveries(model(cfg, xy, r, epoch=2), ids, ids, 0)
    assert d.tolist() == [[False, True, False], [True, False, False], [False, False, False]]
    assert lost[0, 2] and lost[2, 0]
    d, _ = deliveries(model(cfg, xy, r, epoch=4), ids, ids, 0)
    assert d[0, 2] and d[2, 1]


def test_region_partition_uses_true_positions() -> None:
    cfg = RadioConfig(partitions=(Partition(from_epoch=0, to_epoch=1, region=(0, 0, 1, 1)),))
    ids = np.arange(3)
    d, _ = deliveries(model(cfg, [(0.5, 0.5), (0.9, 0.1), (1.5, 0.5)], [8, 8, 8]), ids, ids, 0)
    assert d[0, 1] and not d[0, 2] and not d[2, 1]


def test_a_failed_radio_is_silent_and_deaf() -> None:
    cfg = RadioConfig(failures=(RadioFailure(agent=1, from_epoch=0, to_epoch=5),))
    ids = np.arange(3)
    d, _ = deliveries(model(cfg, [(0, 0), (1, 0), (2, 0)], [8, 8, 8]), ids, ids, 0)
    assert not d[1].any() and not d[:, 1].any() and d[0, 2]


def test_latency_and_jitter_delays_are_keyed_and_bounded() -> None:
    m = model(RadioConfig(latency_ms=5, jitter_ms=2), [(0, 0), (1, 0)], [8, 8])
    ids = np.arange(2)
    h = m.hear(ids, ids, 0)
    assert len(h.delay_s) == 2 and ((h.delay_s >= 0.005) & (h.delay_s <= 0.007)).all()
    assert (h.delay_s == m.hear(ids, ids, 0).delay_s).all()
    assert (h.delay_s != m.hear(ids, ids, 1).delay_s).any()
