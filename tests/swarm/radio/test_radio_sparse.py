"""The one radio API (sparse pairs, drawn per (sender, receiver, epoch, phase)) against a
brute-force reading of the rule, pair by pair in plain Python."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.radio import Partition, RadioConfig, RadioFailure, make_radio
from swarm.rng import uniform_array


@pytest.mark.parametrize("rule", ["sender", "min"])
@pytest.mark.parametrize("global_range", [False, True])
def test_hear_equals_the_rule_applied_pair_by_pair(rule: str, global_range: bool) -> None:
    rng = np.random.default_rng(5)
    n = 120
    ids = rng.permutation(1000)[:n].astype(np.int64)
    xy = rng.uniform(0, 40, (n, 2))
    radius = rng.choice([4.0, 8.0], n)
    failed = int(ids[3])
    cfg = RadioConfig(loss=0.3, range_rule=rule,  # type: ignore[arg-type]
                      partitions=(Partition(from_epoch=0, to_epoch=5, region=(0, 0, 20, 40)),),
                      failures=(RadioFailure(agent=failed, from_epoch=0, to_epoch=9),))
    m = make_radio(cfg, seed=11, global_range=global_range)
    m.begin_epoch(2, ids, xy, radius)
    receivers = np.sort(ids[rng.choice(n, 40, replace=False)])
    senders = ids[rng.choice(n, 70, replace=False)]
    h = m.hear(senders, receivers, phase=3)
    got = {(s, r): lost for s, r, lost in zip(h.sender.tolist(), h.receiver.tolist(),
                                              h.lost.tolist(), strict=True)}
    row = {int(a): k for k, a in enumerate(ids)}
    want = {}
    for s in senders.tolist():
        for r in receivers.tolist():
            if s == r:
                continue
            i, j = row[s], row[r]
            reach = radius[i] if rule == "sender" else min(radius[i], radius[j])
            if not global_range and math.dist(xy[i], xy[j]) > reach:
                continue
            inside = [x <= 20 for x in (xy[i][0], xy[j][0])]
            u = float(uniform_array(11, "loss", np.array([s]), np.array([r]), 2, 3)[0])
            want[(s, r)] = inside[0] != inside[1] or failed in (s, r) or u < 0.3
    assert got == want
    assert any(want.values()) and not all(want.values())
