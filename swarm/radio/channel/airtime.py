"""Time on the air of one frame (docs/channel.md, "Airtime").

* 802.11 OFDM (clause 17 of IEEE 802.11-2016, as ns-3's ``OfdmPhy`` computes it):
  ``T = T_preamble + T_signal + N_sym * T_sym (+ 6 us signal extension on 802.11g)``,
  ``N_sym = ceil((16 + 8 * PSDU + 6) / N_DBPS)``. At 20 MHz the preamble, SIGNAL field and
  symbol take 16, 4 and 4 us; at 10 MHz 32, 8, 8; at 5 MHz 64, 16, 16 (the clocks halve
  and quarter, and with them the rates; N_DBPS stays that of the 20 MHz mode).
* LoRa (Semtech AN1200.13): ``T_sym = 2^SF / BW``, preamble ``(n_pre + 4.25) T_sym``,
  payload symbols ``8 + max(ceil((8 PL - 4 SF + 28 + 16 CRC - 20 IH) / (4 (SF - 2 DE)))
  (CR + 4), 0)``, low-data-rate optimisation DE on when ``T_sym > 16 ms`` unless set.
* Plain FSK-style frames are not modelled: every profile is one of these two PHYs.

All functions are vectorized over the byte counts (numpy arrays or ints).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: data bits per OFDM symbol of each 802.11a/g rate (Mbps at 20 MHz)
OFDM_NDBPS = {6.0: 24, 9.0: 36, 12.0: 48, 18.0: 72, 24.0: 96, 36.0: 144, 48.0: 192, 54.0: 216}
#: (constellation size, code rate numerator, denominator) of each rate, for the error model
OFDM_MODULATION = {6.0: (2, 1, 2), 9.0: (2, 3, 4), 12.0: (4, 1, 2), 18.0: (4, 3, 4),
                   24.0: (16, 1, 2), 36.0: (16, 3, 4), 48.0: (64, 2, 3), 54.0: (64, 3, 4)}
#: channel width (MHz) -> (preamble, SIGNAL field, symbol) durations, seconds
OFDM_TIMING = {20: (16e-6, 4e-6, 4e-6), 10: (32e-6, 8e-6, 8e-6), 5: (64e-6, 16e-6, 16e-6)}
OFDM_SERVICE_BITS = 16
OFDM_TAIL_BITS = 6
ERP_SIGNAL_EXTENSION_S = 6e-6


def ofdm_rate_key(rate_mbps: float, width_mhz: int = 20) -> float:
    """The 20 MHz rate of the mode that runs at ``rate_mbps`` on a ``width_mhz`` channel
    (validated): 3 Mbps at 10 MHz is the 6 Mbps mode with its clock halved."""
    r = float(rate_mbps) * 20.0 / float(width_mhz)
    if r not in OFDM_NDBPS:
        rates = ", ".join(f"{k * width_mhz / 20:g}" for k in OFDM_NDBPS)
        raise ValueError(f"rate_mbps: {rate_mbps:g} Mbps is not an OFDM rate on a "
                         f"{width_mhz} MHz channel (one of {rates})")
    return r


def ofdm_symbols(psdu_bytes: ArrayLike, rate_mbps: float, width_mhz: int = 20
                 ) -> NDArray[np.int64]:
    """OFDM data symbols of a PSDU of ``psdu_bytes`` at ``rate_mbps`` (N_DBPS does not
    change with the channel width: the symbols get longer instead)."""
    ndbps = OFDM_NDBPS[ofdm_rate_key(rate_mbps, width_mhz)]
    bits = OFDM_SERVICE_BITS + 8 * np.asarray(psdu_bytes, dtype=np.int64) + OFDM_TAIL_BITS
    return -(-bits // ndbps)  # ceil for non-negative integers


def ofdm_airtime_s(psdu_bytes: ArrayLike, rate_mbps: float, width_mhz: int = 20,
                   erp: bool = False) -> NDArray[np.float64]:
    """Seconds on the air of an 802.11 OFDM PPDU carrying ``psdu_bytes`` (MAC header and FCS
    included): preamble + SIGNAL + data symbols (+ the 6 us ERP signal extension)."""
    if width_mhz not in OFDM_TIMING:
        raise ValueError(f"bandwidth: an OFDM channel is 20, 10 or 5 MHz wide, got {width_mhz}")
    pre, sig, sym = OFDM_TIMING[width_mhz]
    t = pre + sig + ofdm_symbols(psdu_bytes, rate_mbps, width_mhz) * sym
    return np.asarray(t + (ERP_SIGNAL_EXTENSION_S if erp else 0.0), dtype=np.float64)


def ofdm_header_s(width_mhz: int = 20) -> tuple[float, float]:
    """(preamble, SIGNAL field) durations in seconds: the parts before the payload."""
    pre, sig, _ = OFDM_TIMING[width_mhz]
    return pre, sig


def lora_symbol_s(sf: int, bandwidth_hz: float) -> float:
    return float(2 ** sf) / float(bandwidth_hz)


def lora_low_data_rate(sf: int, bandwidth_hz: float, setting: bool | None = None) -> bool:
    """Low-data-rate optimisation: on when a symbol lasts more than 16 ms, unless forced."""
    return bool(lora_symbol_s(sf, bandwidth_hz) > 16e-3) if setting is None else bool(setting)


def lora_payload_symbols(payload_bytes: ArrayLike, sf: int, coding_rate: int = 1,
                         explicit_header: bool = True, crc: bool = True,
                         low_data_rate: bool = False) -> NDArray[np.int64]:
    """Payload symbols (AN1200.13 eq. 4): ``coding_rate`` 1..4 stands for 4/5..4/8."""
    pl = np.asarray(payload_bytes, dtype=np.int64)
    de = 1 if low_data_rate else 0
    ih = 0 if explicit_header else 1
    num = 8 * pl - 4 * sf + 28 + 16 * int(crc) - 20 * ih
    den = 4 * (sf - 2 * de)
    blocks = np.maximum(-(-num // den), 0)
    return 8 + blocks * (coding_rate + 4)


def lora_airtime_s(payload_bytes: ArrayLike, sf: int, bandwidth_hz: float = 125e3,
                   coding_rate: int = 1, preamble_symbols: int = 8, explicit_header: bool = True,
                   crc: bool = True, low_data_rate: bool | None = None) -> NDArray[np.float64]:
    """Seconds on the air of a LoRa frame with ``payload_bytes`` of PHY payload."""
    t_sym = lora_symbol_s(sf, bandwidth_hz)
    de = lora_low_data_rate(sf, bandwidth_hz, low_data_rate)
    n_pay = lora_payload_symbols(payload_bytes, sf, coding_rate, explicit_header, crc, de)
    return np.asarray((preamble_symbols + 4.25) * t_sym + n_pay * t_sym, dtype=np.float64)


def lora_preamble_s(sf: int, bandwidth_hz: float, preamble_symbols: int = 8) -> float:
    return (preamble_symbols + 4.25) * lora_symbol_s(sf, bandwidth_hz)
