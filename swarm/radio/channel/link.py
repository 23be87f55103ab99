"""The link chain, one pure function per effect (docs/channel.md, "The link"):

    path loss -> shadowing -> fading -> received power -> SINR -> error rate

Every function is vectorized and every random effect is a keyed draw
(:func:`swarm.rng.uniform_array`), so the same pair, epoch and frame give the same value
in any process and in any order. Units: metres, dBm, dB, mW, seconds.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.rng import uniform_array

#: Boltzmann's constant as ns-3's InterferenceHelper writes it (J/K), and the noise
#: temperature (K): the noise floor is ``NF * k * T * B``.
BOLTZMANN = 1.3803e-23
NOISE_TEMPERATURE_K = 290.0
#: speed of light (ns-3's ConstantSpeedPropagationDelayModel), m/s
LIGHT_M_S = 299792458.0
#: the tail probability at which a fading draw is clipped (its power gain never exceeds
#: the (1 - FADING_TAIL) quantile, 9.6 dB for Rayleigh), so that a sender has a finite reach
FADING_TAIL = 1e-4

F64 = NDArray[np.float64]


def dbm_to_mw(dbm: ArrayLike) -> F64:
    return np.asarray(10.0 ** (np.asarray(dbm, dtype=np.float64) / 10.0))


def mw_to_dbm(mw: ArrayLike) -> F64:
    with np.errstate(divide="ignore"):
        return np.asarray(10.0 * np.log10(np.asarray(mw, dtype=np.float64)))


def noise_dbm(bandwidth_hz: float, noise_figure_db: float) -> float:
    """Thermal noise plus the receiver's noise figure over the channel: ``NF * k T B``."""
    w = BOLTZMANN * NOISE_TEMPERATURE_K * bandwidth_hz * 10.0 ** (noise_figure_db / 10.0)
    return 10.0 * math.log10(w * 1e3)


# ------------------------------------------------------------------ path loss
def log_distance_loss_db(distance_m: ArrayLike, exponent: float,
                         reference_loss_db: float) -> F64:
    """Log-distance path loss (ns-3 ``LogDistancePropagationLossModel`` with a 1 m
    reference): ``L0 + 10 n log10(d / 1 m)``; closer than 1 m the loss is ``L0``."""
    d = np.maximum(np.asarray(distance_m, dtype=np.float64), 1.0)
    return np.asarray(reference_loss_db + 10.0 * exponent * np.log10(d))


def log_distance_reach_m(margin_db: float, exponent: float, reference_loss_db: float) -> float:
    """The distance at which the log-distance loss equals ``margin_db``: the inverse of
    :func:`log_distance_loss_db` (at least 1 m)."""
    return float(max(1.0, 10.0 ** ((margin_db - reference_loss_db) / (10.0 * exponent))))


# ------------------------------------------------------------------ keyed normal draws
def keyed_normal(seed: int, purpose: str, *ids: int | NDArray[np.integer]) -> F64:
    """Standard normal draws keyed like :func:`swarm.rng.uniform_array` (Box-Muller on two
    keyed uniforms)."""
    u1 = uniform_array(seed, purpose, *ids, 1)
    u2 = uniform_array(seed, purpose, *ids, 2)
    return np.asarray(np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2))


def shadowing_db(seed: int, a: ArrayLike, b: ArrayLike, epoch: int, sigma_db: float,
                 clip_sigma: float) -> F64:
    """Log-normal shadowing in dB for the unordered pair (a, b) in ``epoch``: the same
    value both ways and for every frame of the epoch; ``N(0, sigma)`` clipped to
    ``+-clip_sigma * sigma``."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    if sigma_db <= 0:
        return np.zeros(np.broadcast_shapes(a.shape, b.shape))
    z = keyed_normal(seed, "shadowing", np.minimum(a, b), np.maximum(a, b), epoch)
    return np.asarray(np.clip(z, -clip_sigma, clip_sigma) * sigma_db)


# ------------------------------------------------------------------ fading
def fading_cap(m: float) -> float:
    """The largest power gain a Nakagami-m draw takes (its ``1 - FADING_TAIL`` quantile)."""
    if m == 1.0:
        return -math.log(FADING_TAIL)
    from scipy.special import gammaincinv  # here: only profiles with m != 1 need it

    return float(gammaincinv(m, 1.0 - FADING_TAIL) / m)


def fading_gain(u: ArrayLike, m: float) -> F64:
    """Power gain of Nakagami-m fading (mean 1; ``Gamma(m, 1/m)``, as ns-3's
    ``NakagamiPropagationLossModel`` draws it; m = 1 is Rayleigh) from uniforms ``u``,
    clipped at :func:`fading_cap`."""
    u = np.asarray(u, dtype=np.float64)
    if m == 1.0:
        g = -np.log1p(-u)
    else:
        from scipy.special import gammaincinv

        g = gammaincinv(m, u) / m
    return np.asarray(np.minimum(g, fading_cap(m)))


# ------------------------------------------------------------------ error models
# The NIST model (ns-3 nist-error-rate-model.cc; Miller and Cutlip, NIST): uncoded BER
# of the constellation, then the union bound of the convolutional code's first event
# error probability from the distance spectrum (d, a_d) of each puncturing.
_NIST_SPECTRA = {
    1: (0.5, [(10, 36.0), (12, 211.0), (14, 1404.0), (16, 11633.0), (18, 77433.0),
              (20, 502690.0), (22, 3322763.0), (24, 21292910.0), (26, 134365911.0)]),
    2: (1.0 / 4.0, [(6, 3.0), (7, 70.0), (8, 285.0), (9, 1276.0), (10, 6160.0),
                    (11, 27128.0), (12, 117019.0), (13, 498860.0), (14, 2103891.0),
                    (15, 8784123.0)]),
    3: (1.0 / 6.0, [(5, 42.0), (6, 201.0), (7, 1492.0), (8, 10469.0), (9, 62935.0),
                    (10, 379644.0), (11, 2253373.0), (12, 13073811.0), (13, 75152755.0),
                    (14, 428005675.0)]),
}
#: code rate -> the b value ns-3 keys the spectra by
_B_VALUE = {(1, 2): 1, (2, 3): 2, (3, 4): 3}


def _erfc(x: F64) -> F64:
    """The C library's erfc, element by element: the one the compiled loop calls
    (``kernel.chunk_success``), so the link budget and the medium agree to the last bit
    (and no SciPy import, a quarter of a second, for a handful of values)."""
    a = np.asarray(x, dtype=np.float64)
    return np.fromiter(map(math.erfc, a.ravel().tolist()), np.float64, a.size).reshape(a.shape)


def uncoded_ber(snr: ArrayLike, constellation: int) -> F64:
    """Uncoded bit error rate at linear SNR ``snr`` (NIST's formulas)."""
    s = np.maximum(np.asarray(snr, dtype=np.float64), 0.0)
    if constellation == 2:
        return 0.5 * _erfc(np.sqrt(s))
    if constellation == 4:
        return 0.5 * _erfc(np.sqrt(s / 2.0))
    z = np.sqrt(s / ((2 * (constellation - 1)) // 3))
    bps = math.isqrt(constellation)
    return np.asarray((bps - 1) / (bps * math.log2(bps)) * _erfc(z))


def nist_chunk_success(snr: ArrayLike, nbits: ArrayLike, constellation: int,
                       code: tuple[int, int]) -> F64:
    """Probability that ``nbits`` bits at linear SNR ``snr`` all decode (ns-3's NIST
    ``GetChunkSuccessRate``: ``(1 - min(Pe, 1))^nbits``)."""
    p = uncoded_ber(snr, constellation)
    scale, spectrum = _NIST_SPECTRA[_B_VALUE[code]]
    d = np.sqrt(4.0 * p * (1.0 - p))
    # the union bound sum a_d D^d by Horner's rule (the distances step by 1 or 2)
    step = spectrum[1][0] - spectrum[0][0]
    dd = d ** step
    pe = np.full_like(d, spectrum[-1][1])
    for _dist, a in reversed(spectrum[:-1]):
        pe = pe * dd + a
    pe = np.minimum(scale * pe * d ** spectrum[0][0], 1.0)
    nb = np.asarray(nbits, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(p == 0.0, 1.0, np.exp(nb * np.log1p(-pe)))
    return np.asarray(np.where(nb <= 0, 1.0, np.nan_to_num(out, nan=0.0)))


#: LoRa demodulation floor (SNR, dB) by spreading factor (Semtech SX1272/SX1276
#: datasheets, "SNR" of the spreading-factor table: -7.5 dB at SF7 to -20 dB at SF12)
LORA_SNR_FLOOR_DB = {7: -7.5, 8: -10.0, 9: -12.5, 10: -15.0, 11: -17.5, 12: -20.0}
#: LoRa receiver sensitivity (dBm) at 125 kHz by spreading factor (SX1272 datasheet)
LORA_SENSITIVITY_DBM = {7: -124.0, 8: -127.0, 9: -130.0, 10: -133.0, 11: -135.0, 12: -137.0}


def lora_success(snr_db: ArrayLike, floor_db: float) -> F64:
    """LoRa's error model: a frame decodes iff its SNR reaches the spreading factor's
    demodulation floor (a step, as the lorawan module of ns-3 applies it)."""
    return np.asarray((np.asarray(snr_db, dtype=np.float64) >= floor_db).astype(np.float64))
