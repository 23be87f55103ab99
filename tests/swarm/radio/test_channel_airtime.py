"""Airtime against published vectors: ns-3's tx-duration-test.cc for 802.11a/g OFDM and
Semtech's LoRa time-on-air formula (AN1200.13)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.radio.channel.airtime import lora_airtime_s, ofdm_airtime_s
from swarm.radio.channel.profiles import load_profile


def test_ofdm_54mbps_matches_ns3_vectors() -> None:
    us = np.round(ofdm_airtime_s([1536, 76, 14], 54.0) * 1e6, 9)
    assert us.tolist() == [248.0, 32.0, 24.0]


def test_erp_ofdm_adds_the_signal_extension() -> None:
    us = np.round(ofdm_airtime_s([1536, 76, 14], 54.0, erp=True) * 1e6, 9)
    assert us.tolist() == [254.0, 38.0, 30.0]


def test_ofdm_6mbps_and_narrow_channels() -> None:
    assert np.round(ofdm_airtime_s([200, 1000], 6.0) * 1e6, 9).tolist() == [292.0, 1360.0]
    # half and quarter clocks: the same symbols, twice and four times as long
    assert float(ofdm_airtime_s(200, 3.0, 10)) == pytest.approx(2 * 292e-6)
    assert float(ofdm_airtime_s(200, 1.5, 5)) == pytest.approx(4 * 292e-6)


def test_ofdm_rate_must_exist_on_the_channel() -> None:
    with pytest.raises(ValueError, match="rate_mbps: 7 Mbps is not an OFDM rate"):
        ofdm_airtime_s(10, 7.0)


def test_lora_time_on_air() -> None:
    assert float(lora_airtime_s(13, 9, 125e3)) * 1e3 == pytest.approx(164.864)
    assert np.round(lora_airtime_s([50, 200], 7) * 1e3, 1).tolist() == [97.5, 317.7]
    # SF12 at 125 kHz: symbols of 32.8 ms, so the low-data-rate optimisation is on
    assert np.round(lora_airtime_s([50, 200], 12) * 1e3).tolist() == [2302.0, 7217.0]


def test_profiles_add_their_header_and_security_bytes() -> None:
    wifi = load_profile("wifi")
    assert wifi.header_bytes == 36
    # the emulator's mean body of 27 B: 63 B of PSDU at 6 Mbps
    assert float(wifi.airtime_s(27)) == pytest.approx(108e-6)
    secured = wifi.model_copy(update={"security_bytes": 16})
    assert float(secured.airtime_s(27)) == float(ofdm_airtime_s(27 + 36 + 16, 6.0))
