"""The medium against closed forms: pure and slotted ALOHA, Bianchi's broadcast collision
probability, the hidden-terminal overlap, Gilbert-Elliott's stationary loss and burst
length, and the link's own identities (shadowing symmetry, the 50 % point)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.radio.channel import budget
from swarm.radio.channel.bursts import burst_delivered, mean_loss
from swarm.radio.channel.link import shadowing_db
from swarm.radio.channel.medium import Medium, Receivers, Transmissions
from swarm.radio.channel.profiles import Bursts, load_profile
from swarm.rng import uniform_array


def _close(n: int, radius_m: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return radius_m * np.cos(a), radius_m * np.sin(a)


def _aloha_profile() -> object:
    # LoRa at SF7, strong links, no capture: any overlap destroys both frames
    return load_profile("lora-sf7").model_copy(update={
        "capture": None, "fading": load_profile("ns3-80211a").fading, "link_budget": "absolute"})


def test_pure_aloha_success_is_exp_minus_2g() -> None:
    prof = _aloha_profile()
    t_air = float(prof.airtime_s(20))
    g = 0.5
    n_tx, n_frames = 8, 1600
    rate = g / t_air / n_tx
    ids = np.arange(n_tx + 1)        # the last node only listens
    x, y = _close(n_tx + 1)
    k = np.arange(n_frames // n_tx)
    sender = np.repeat(np.arange(n_tx), len(k))
    u = uniform_array(7, "test-poisson", sender, np.tile(k, n_tx))
    gaps = -np.log1p(-u) / rate
    ready = np.concatenate([np.cumsum(gaps[sender == s]) for s in range(n_tx)])
    tx = Transmissions(sender, x[sender], y[sender], np.full(len(sender), 20), ready)
    rx = Receivers(ids[-1:], x[-1:], y[-1:])
    out = Medium(prof, 1).run(0, 0, tx, rx)
    # judge the frames of the stationary middle of the streams only
    mid = (ready[out.tx] > 0.1 * ready.max()) & (ready[out.tx] < 0.9 * ready.max())
    assert out.delivered[mid].mean() == pytest.approx(math.exp(-2 * g), abs=0.04)


def test_slotted_aloha_success_is_one_sender_per_slot() -> None:
    prof = _aloha_profile()
    t_air = float(prof.airtime_s(20))
    n_tx, slots, q = 10, 300, 0.1
    ids = np.arange(n_tx + 1)
    x, y = _close(n_tx + 1)
    s, k = np.meshgrid(np.arange(n_tx), np.arange(slots), indexing="ij")
    send = uniform_array(3, "test-slot", s, k) < q
    sender, slot = s[send], k[send]
    ready = slot * 2.0 * t_air  # slots of twice the airtime: only same-slot frames meet
    tx = Transmissions(sender, x[sender], y[sender], np.full(len(sender), 20), ready)
    out = Medium(prof, 1).run(0, 0, tx, Receivers(ids[-1:], x[-1:], y[-1:]))
    # a frame gets through iff no other sender used its slot: (1 - q)^(n - 1)
    assert out.delivered.mean() == pytest.approx((1 - q) ** (n_tx - 1), abs=0.05)


@pytest.mark.parametrize("n", [2, 5, 10])
def test_saturated_broadcast_matches_bianchi(n: int) -> None:
    prof = load_profile("ns3-80211a")
    prof = prof.model_copy(update={"csma": prof.csma.model_copy(
        update={"eifs": False, "queue_delay_s": 3600.0, "queue_frames": 100000})})
    per = 600 // n
    ids = np.arange(n)
    x, y = _close(n)
    sender = np.repeat(ids, per)
    tx = Transmissions(sender, x[sender], y[sender], np.full(len(sender), 1000),
                       np.zeros(len(sender)))
    # a listener at the centre receives every sender at the same power: two frames in one
    # slot are lost both (SINR 0 dB), as Bianchi's model has it
    listener = Receivers(np.array([n]), np.zeros(1), np.zeros(1))
    out = Medium(prof, 2).run(0, 0, tx, listener)
    tau = 2.0 / (prof.csma.cw_min + 2)
    # the saturated middle: leave out the start and the drain
    t_lo, t_hi = np.quantile(out.start_s, 0.1), np.quantile(out.start_s, 0.7)
    mid = (out.start_s > t_lo) & (out.start_s < t_hi)
    assert out.delivered[mid].mean() == pytest.approx((1 - tau) ** (n - 1), abs=0.04)


def test_hidden_terminals_collide_as_poisson_overlap() -> None:
    prof = load_profile("ns3-80211a")
    # A and C 90 m apart cannot hear each other (-89 dBm < -82); B between hears both
    xs = np.array([0.0, 45.0, 90.0])
    ys = np.zeros(3)
    t_air = float(prof.airtime_s(200))
    rho, n = 0.1, 700
    rate = rho / t_air
    out_rows = []
    k = np.arange(n)
    ready = {s: np.cumsum(-np.log1p(-uniform_array(5, "test-hidden", s, k)) / rate)
             for s in (0, 2)}
    sender = np.concatenate([np.zeros(n, dtype=np.int64), np.full(n, 2)])
    rd = np.concatenate([ready[0], ready[2]])
    tx = Transmissions(sender, xs[sender], ys[sender], np.full(2 * n, 200), rd)
    out = Medium(prof, 3).run(0, 0, tx, Receivers(np.array([1]), xs[1:2], ys[1:2]))
    out_rows.append(out.delivered.mean())
    assert out.delivered.mean() == pytest.approx(math.exp(-2 * rho), abs=0.04)
    # and a sender that hears the other defers instead: nothing collides
    close = Transmissions(sender, np.where(sender == 0, 0.0, 30.0), np.zeros(2 * n),
                          np.full(2 * n, 200), rd)
    out = Medium(prof, 3).run(0, 0, close, Receivers(np.array([1]), np.array([15.0]),
                                                     np.zeros(1)))
    assert out.delivered.mean() > 0.97


@pytest.mark.parametrize(("bursts", "loss", "burst_len"), [
    (Bursts(mean_loss=0.1, mean_burst=5.0, step_s=0.01), 0.1, 5.0),
    (Bursts(p=0.05, r=0.25, k=1.0, h=0.0, step_s=0.01), 0.05 / 0.3, 4.0),
])
def test_gilbert_elliott_stationary_loss_and_burst_length(bursts: Bursts, loss: float,
                                                          burst_len: float) -> None:
    n = 200_000
    ok = burst_delivered(bursts, 11, 0, 0, np.zeros(n, dtype=np.int64), np.ones(n, dtype=np.int64),
                         np.arange(n), np.arange(n) * bursts.step_s)
    assert mean_loss(bursts) == pytest.approx(loss)
    assert 1 - ok.mean() == pytest.approx(loss, rel=0.05)
    lost = ~ok
    starts = lost[1:] & ~lost[:-1]
    assert lost.sum() / max(starts.sum(), 1) == pytest.approx(burst_len, rel=0.07)


def _start_bad_one_phase_at_a_time(b: Bursts, seed: int, s: np.ndarray, r: np.ndarray,
                                   epoch: int, phase: int) -> np.ndarray:
    """The chain's state at a phase's start, walked back one phase at a time (the form
    the blocked walk replaced): the draw at the latest phase whose step redrew it."""
    p, rr = b.chain
    keep, pb = 1.0 - p - rr, p / (p + rr)
    bad = np.zeros(len(s), dtype=bool)
    for i in range(len(s)):
        j = phase
        while j > 0 and uniform_array(seed, "burst-step", s[i:i + 1], r[i:i + 1], epoch,
                                      j)[0] < keep:
            j -= 1
        bad[i] = uniform_array(seed, "burst-state", s[i:i + 1], r[i:i + 1], epoch, j)[0] < pb
    return bad


@pytest.mark.parametrize("bursts", [Bursts(mean_loss=0.1, mean_burst=5.0),
                                    Bursts(p=0.001, r=0.002),  # keeps its state ~all epoch
                                    Bursts(p=0.5, r=0.49)])  # redraws almost every phase
@pytest.mark.parametrize("phase", [0, 1, 8, 9, 23, 100])
def test_a_links_state_at_a_phase_start_is_the_one_phase_at_a_time_walks(
        bursts: Bursts, phase: int, monkeypatch: pytest.MonkeyPatch) -> None:
    from swarm.radio.channel import bursts as module

    rng = np.random.default_rng(phase)
    s = rng.integers(0, 60, 150)
    r = rng.integers(0, 60, 150)
    want = _start_bad_one_phase_at_a_time(bursts, 7, s, r, 3, phase)
    got = module._phase_start_bad(bursts, 7, s, r, 3, phase)
    assert got.dtype == bool and got.shape == s.shape and (got == want).all()
    assert module._phase_start_bad(bursts, 7, s[:0], r[:0], 3, phase).shape == (0,)
    # blocks held to fewer draws than links x 8 (a large swarm's call): the same states
    monkeypatch.setattr(module, "BLOCK_DRAWS", 200)
    assert (module._phase_start_bad(bursts, 7, s, r, 3, phase) == want).all()


def test_gilbert_elliott_steps_in_time_not_in_frames() -> None:
    b = Bursts(mean_loss=0.2, mean_burst=10.0, step_s=0.01)
    n = 100_000
    z = np.zeros(n, dtype=np.int64)
    # frames 10 steps apart: consecutive losses are much less correlated than 1 step apart
    near = ~burst_delivered(b, 1, 0, 0, z, z + 1, np.arange(n), np.arange(n) * 0.01)
    far = ~burst_delivered(b, 1, 0, 0, z, z + 1, np.arange(n), np.arange(n) * 0.1)
    c_near = np.corrcoef(near[1:], near[:-1])[0, 1]
    c_far = np.corrcoef(far[1:], far[:-1])[0, 1]
    # a two-state chain's correlation after t is (1 - p - r)^(t / step); Gilbert: the
    # loss indicator is the state; p = r x / (1 - x) = 0.025, r = 0.1
    assert c_near == pytest.approx(0.875, abs=0.03)
    assert c_far == pytest.approx(0.875 ** 10, abs=0.03)
    assert near.mean() == pytest.approx(0.2, abs=0.02)
    assert far.mean() == pytest.approx(0.2, abs=0.02)


def test_shadowing_is_symmetric_and_holds_for_an_epoch() -> None:
    a, b = np.arange(50), np.arange(50)[::-1] + 100
    ab = shadowing_db(4, a, b, 3, 6.0, 3.0)
    assert np.array_equal(ab, shadowing_db(4, b, a, 3, 6.0, 3.0))
    assert not np.array_equal(ab, shadowing_db(4, a, b, 4, 6.0, 3.0))
    many = shadowing_db(4, np.arange(20000), np.arange(20000) + 20000, 0, 6.0, 3.0)
    assert abs(many.mean()) < 0.15 and many.std() == pytest.approx(6.0, rel=0.05)
    assert np.abs(many).max() <= 18.0 + 1e-9


@pytest.mark.parametrize("name", ["wifi", "wifi-10mhz", "lora-sf7", "lora-sf12"])
def test_the_default_budget_puts_half_delivery_at_the_radius(name: str) -> None:
    p = budget.scaled_to_radius(load_profile(name), 8.0)
    ratio = budget.delivery_ratio(p, np.array([800.0, 8000.0, 16000.0]), 27)
    assert ratio[1] == pytest.approx(0.5, abs=1e-3)
    assert ratio[0] > 0.9 > 0.2 > ratio[2]
