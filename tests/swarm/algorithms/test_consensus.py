"""Flood: eccentricity from flooded id deltas, and the quiet rule."""

from __future__ import annotations

from swarm.algorithms.consensus import Flood


def _line(n: int) -> dict[int, list[int]]:
    return {i: [j for j in (i - 1, i + 1) if 0 <= j < n] for i in range(n)}


def test_flooded_ids_give_each_agent_its_eccentricity() -> None:
    links = _line(5)  # 0 - 1 - 2 - 3 - 4
    floods = {i: Flood(i, links[i], 1) for i in links}
    for _ in range(6):
        sent = {i: (f.last_active, f.delta) for i, f in floods.items()}
        for i, f in floods.items():
            f.merge(sent[j] for j in links[i])
    assert {i: f.ecc for i, f in floods.items()} == {0: 4, 1: 3, 2: 2, 3: 3, 4: 4}
    assert all(f.settled and f.known == set(range(5)) for f in floods.values())
    assert all(f.diameter_bound >= 4 for f in floods.values())


def test_activity_travels_one_hop_per_phase_and_delays_quiet() -> None:
    links = _line(3)
    floods = {i: Flood(i, links[i], 1) for i in links}
    for phase in range(2, 20):
        if phase == 6:
            floods[0].mark(phase)
        sent = {i: (f.last_active, f.delta) for i, f in floods.items()}
        for i, f in floods.items():  # what was sent in `phase` is merged in `phase + 1`
            f.merge(sent[j] for j in links[i])
        if phase == 6:
            assert floods[1].last_active == 6 and floods[2].last_active == 1
        if phase == 7:
            assert floods[2].last_active == 6
    f = floods[2]  # ecc 2, D <= 4
    assert not f.quiet(6 + 4 + 1, multiple=1) and f.quiet(6 + 4 + 2, multiple=1)
    assert not Flood(9, [], 1).quiet(2, multiple=1)  # not settled before its first merge


def test_every_tenth_merge_sends_the_whole_id_set_so_a_lost_delta_is_repaired() -> None:
    f = Flood(0, [1], 1)
    f.merge([(1, (0, 1, 2))])
    assert f.delta == (2,)
    for _ in range(Flood.FULL_EVERY - 1):
        f.merge([(1, ())])
    assert f.delta == (0, 1, 2)  # merge 10
    f.merge([(1, ())])
    assert f.delta == ()
