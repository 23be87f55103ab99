"""The mean delivery ratio of a link between two nodes alone, and the link budget that
puts its 50 % point at a given distance (docs/channel.md, "Link budget").

The mean is over the profile's shadowing (a clipped normal, by Gauss-Hermite quadrature)
and fading (the power gain's quantiles at the midpoints of a fine grid), of the chance
that the preamble is detected and the header and payload pass the error model at that
received power, without interference. Bursts (a Gilbert-Elliott chain) come on top.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.radio.channel import airtime
from swarm.radio.channel.link import (
    dbm_to_mw,
    fading_gain,
    log_distance_loss_db,
    log_distance_reach_m,
    nist_chunk_success,
    noise_dbm,
)
from swarm.radio.channel.profiles import RadioProfile

F64 = NDArray[np.float64]
#: the frame size the default link budget is calibrated on (the emulator's mean body)
CALIBRATION_BYTES = 27
_FADE_POINTS = 2000


@lru_cache(maxsize=64)
def _fade_nodes(m: float | None) -> tuple[F64, F64]:
    if m is None:
        return np.zeros(1), np.ones(1)
    u = (np.arange(_FADE_POINTS) + 0.5) / _FADE_POINTS
    g = fading_gain(u, m)
    return 10.0 * np.log10(g), np.full(_FADE_POINTS, 1.0 / _FADE_POINTS)


@lru_cache(maxsize=64)
def _shadow_nodes(sigma: float, clip: float) -> tuple[F64, F64]:
    if sigma <= 0:
        return np.zeros(1), np.ones(1)
    x, w = np.polynomial.hermite_e.hermegauss(48)
    w = w / w.sum()
    return np.clip(x, -clip, clip) * sigma, w


def success_at_dbm(profile: RadioProfile, body_bytes: int, rx_dbm: ArrayLike) -> F64:
    """Chance that a lone frame of ``body_bytes`` received at ``rx_dbm`` is delivered."""
    rx = np.asarray(rx_dbm, dtype=np.float64)
    n_db = noise_dbm(profile.bandwidth_hz, profile.noise_figure_db)
    snr = dbm_to_mw(rx - n_db)
    ok = rx >= profile.sensitivity_dbm
    if profile.kind == "lora":
        return np.asarray((ok & (10 * np.log10(snr) >= profile.lora_floor_db)).astype(float))
    pd = profile.preamble_detection
    if pd is not None:
        ok = ok & (rx >= pd.min_rssi_dbm) & (snr >= 10 ** (pd.threshold_db / 10))
    width = profile.width_mhz
    _pre, sig = airtime.ofdm_header_s(width)
    hdr_bits = math.floor(6e6 * width / 20 * sig + 1e-6)
    key = airtime.ofdm_rate_key(profile.rate_mbps, width)
    mod = airtime.OFDM_MODULATION[key]
    t_pay = float(profile.airtime_s(body_bytes)) - airtime.ofdm_header_s(width)[0] - sig
    pay_bits = math.floor(profile.rate_mbps * 1e6 * t_pay + 1e-6)
    p = nist_chunk_success(snr, hdr_bits, 2, (1, 2)) * nist_chunk_success(
        snr, pay_bits, mod[0], (mod[1], mod[2]))
    return np.asarray(np.where(ok, p, 0.0))


def mean_rx_dbm(profile: RadioProfile, distance_m: ArrayLike,
                tx_power_dbm: float | None = None) -> F64:
    """Mean received power (path loss only, no shadowing or fading)."""
    tx = profile.tx_power_dbm if tx_power_dbm is None else tx_power_dbm
    pl = log_distance_loss_db(distance_m, profile.path_loss.exponent,
                              profile.path_loss.reference_loss_db)
    return np.asarray(tx + profile.tx_gain_db + profile.rx_gain_db - pl)


def delivery_ratio(profile: RadioProfile, distance_m: ArrayLike, body_bytes: int = CALIBRATION_BYTES,
                   tx_power_dbm: float | None = None) -> F64:
    """Mean delivery ratio of a lone frame between two nodes ``distance_m`` apart."""
    base = mean_rx_dbm(profile, distance_m, tx_power_dbm)
    sx, sw = _shadow_nodes(profile.shadowing.sigma_db, profile.shadowing.clip_sigma)
    fx, fw = _fade_nodes(profile.fading.shape)
    rx = base[..., None, None] + sx[:, None] + fx[None, :]
    p = success_at_dbm(profile, body_bytes, rx)
    return np.asarray((p * sw[:, None] * fw[None, :]).sum(axis=(-2, -1)))


def tx_power_for_radius(profile: RadioProfile, radius_km: float,
                        body_bytes: int = CALIBRATION_BYTES) -> float:
    """The transmit power (dBm) at which a lone ``body_bytes`` frame is delivered half the
    time at ``radius_km`` (the default link budget: the Radius keeps its meaning)."""
    if not (radius_km > 0 and math.isfinite(radius_km)):
        raise ValueError(f"radius must be a positive number of km, got {radius_km}")
    d = np.asarray([radius_km * 1000.0])
    lo, hi = -100.0, 300.0
    if delivery_ratio(profile, d, body_bytes, hi)[0] < 0.5:
        raise ValueError(f"{profile.name}: no transmit power delivers half the frames at "
                         f"{radius_km:g} km")
    for _ in range(32):
        mid = 0.5 * (lo + hi)
        if delivery_ratio(profile, d, body_bytes, mid)[0] >= 0.5:
            hi = mid
        else:
            lo = mid
    return round(hi, 6)


@lru_cache(maxsize=256)
def scaled_to_radius(profile: RadioProfile, radius_km: float) -> RadioProfile:
    """The profile with its link budget fixed: for ``link_budget = "radius"`` the transmit
    power of :func:`tx_power_for_radius`, and ``link_budget`` then ``absolute``; an absolute
    profile is returned as it is."""
    if profile.kind == "ideal" or profile.link_budget == "absolute":
        return profile
    return profile.model_copy(update={"tx_power_dbm": tx_power_for_radius(profile, radius_km),
                                      "link_budget": "absolute"})


def max_gain_db(profile: RadioProfile) -> float:
    """The most shadowing and fading ever add to the mean received power."""
    from swarm.radio.channel.link import fading_cap

    g = profile.shadowing.sigma_db * profile.shadowing.clip_sigma
    m = profile.fading.shape
    if m is not None:
        g += 10.0 * math.log10(fading_cap(m))
    return g


def reach_m(profile: RadioProfile, threshold_dbm: float, tx_power_dbm: float | None = None,
            fading: bool = True) -> float:
    """The farthest distance at which a frame can arrive at ``threshold_dbm`` or more (with
    the most shadowing and, unless ``fading`` is False, fading add)."""
    tx = profile.tx_power_dbm if tx_power_dbm is None else tx_power_dbm
    gain = max_gain_db(profile) if fading else \
        profile.shadowing.sigma_db * profile.shadowing.clip_sigma
    margin = tx + profile.tx_gain_db + profile.rx_gain_db + gain - threshold_dbm
    return log_distance_reach_m(margin, profile.path_loss.exponent,
                                profile.path_loss.reference_loss_db)


def fading_cap_db(profile: RadioProfile) -> float:
    """The most fading ever adds to a frame's power, dB (0 without fading)."""
    from swarm.radio.channel.link import fading_cap

    m = profile.fading.shape
    return 0.0 if m is None else 10.0 * math.log10(fading_cap(m))


def reception_threshold_dbm(profile: RadioProfile) -> float:
    """The weakest power at which a frame can be received (or, under CSMA, sensed): the
    sensitivity, preamble detection's floors (its minimum power, and its SINR threshold over
    the noise alone), LoRa's demodulation floor over the noise, the CCA threshold."""
    n = noise_dbm(profile.bandwidth_hz, profile.noise_figure_db)
    thr = profile.sensitivity_dbm
    pd = profile.preamble_detection
    if profile.kind == "lora":
        thr = max(thr, n + profile.lora_floor_db)
    elif pd is not None:
        thr = max(thr, pd.min_rssi_dbm, n + pd.threshold_db)
    if profile.mac == "csma":
        thr = max(min(thr, profile.csma.cca_dbm), profile.sensitivity_dbm)
    return thr


def interference_floor_dbm(profile: RadioProfile) -> float:
    """A frame whose mean power at a station (before fading) is below this is neither
    received nor interference there: ``interference_margin_db`` below the sensitivity, or
    the fading clip's (the exact cut) when the margin is null or larger."""
    cap = fading_cap_db(profile)
    m = profile.interference_margin_db
    return profile.sensitivity_dbm - (cap if m is None else min(m, cap))
