"""Keyed randomness (docs/spec.md §5) and run metrics (docs/spec.md §8)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.agent.actions import Action
from swarm.metrics import circle_intersection_area, coupling_strength, schedule_digest
from swarm.rng import generator, uniform, uniform_array


def test_scalar_and_vector_uniform_draws_are_identical() -> None:
    a = np.arange(50)
    vec = uniform_array(3, "loss", a[:, None], a[None, :], 4, 7)
    for i in (0, 7, 49):
        for j in (0, 13, 48):
            assert vec[i, j] == uniform(3, "loss", i, j, 4, 7)


def test_draws_depend_on_every_key_part_and_look_uniform() -> None:
    base = uniform(1, "softmax", 5, 2, 1)
    assert base != uniform(2, "softmax", 5, 2, 1)
    assert base != uniform(1, "loss", 5, 2, 1)
    assert base != uniform(1, "softmax", 5, 2, 2)
    u = uniform_array(0, "x", np.arange(100_000))
    assert u.min() >= 0 and u.max() < 1
    assert abs(u.mean() - 0.5) < 0.005


def test_generators_are_seeded_by_their_key() -> None:
    assert generator(1, "scenario", 3).random() == generator(1, "scenario", 3).random()
    assert generator(1, "scenario", 3).random() != generator(1, "scenario", 4).random()


def test_circle_intersection_matches_known_areas() -> None:
    r = 1.0
    # two unit circles at distance 1: 2*acos(1/2) - sqrt(3)/2
    lens = circle_intersection_area(np.array(1.0), np.array(r), np.array(r))
    assert float(lens) == pytest.approx(2 * math.acos(0.5) - math.sqrt(3) / 2)
    assert float(circle_intersection_area(np.array(0.5), np.array(3.0), np.array(1.0))) == (
        pytest.approx(math.pi))
    assert float(circle_intersection_area(np.array(4.0), np.array(2.0), np.array(2.0))) == 0.0


def test_circle_intersection_agrees_with_monte_carlo() -> None:
    rng = np.random.default_rng(0)
    p = rng.uniform(-3, 5, (400_000, 2))
    d, r1, r2 = 2.5, 2.0, 1.5
    inside = (np.hypot(p[:, 0], p[:, 1]) <= r1) & (np.hypot(p[:, 0] - d, p[:, 1]) <= r2)
    mc = inside.mean() * 64
    assert float(circle_intersection_area(np.array(d), np.array(r1), np.array(r2))) == (
        pytest.approx(mc, rel=0.02))


def test_coupling_strength_is_one_when_colocated_and_zero_when_apart() -> None:
    assert coupling_strength(np.zeros((4, 2)), np.full(4, 8.0)) == pytest.approx(1.0)
    far = np.array([[0, 0], [100, 0], [0, 100]], float)
    assert coupling_strength(far, np.full(3, 8.0)) == 0.0
    two = np.array([[0, 0], [1, 0]], float)
    inter = 2 * math.acos(0.5) - math.sqrt(3) / 2
    assert coupling_strength(two, np.ones(2)) == pytest.approx(inter / (2 * math.pi - inter))


def test_schedule_digest_depends_on_every_commit_not_on_order() -> None:
    c = [(0, 1, Action.task(3)), (0, 2, Action.stay()), (1, 1, Action.charge(0))]
    assert schedule_digest(c) == schedule_digest(list(reversed(c)))
    assert schedule_digest(c) != schedule_digest([*c[:2], (1, 1, Action.charge(1))])
