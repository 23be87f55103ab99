"""Radio profiles: the shipped documents load, and a bad document gets one line naming
the field."""

from __future__ import annotations

import math

import pytest

from swarm.radio.channel.profiles import load_profile, profile_names, shipped_document


def test_the_shipped_profiles() -> None:
    names = profile_names()
    for need in ("ideal", "wifi", "wifi-10mhz", "lora-sf7", "lora-sf12", "ns3-80211a",
                 "ns3-80211a-rayleigh"):
        assert need in names
    assert names == sorted(names)
    for n in names:
        assert load_profile(n).name == n
        assert load_profile(shipped_document(n)) == load_profile(n)


def test_ns3_profiles_reproduce_its_defaults() -> None:
    p = load_profile("ns3-80211a")
    assert (p.tx_power_dbm, p.path_loss.exponent, p.path_loss.reference_loss_db) == (
        16.0206, 3.0, 46.6777)
    assert p.sensitivity_dbm == -101.0 and p.csma.cca_dbm == -82.0
    assert p.preamble_detection is not None
    assert (p.preamble_detection.threshold_db, p.preamble_detection.min_rssi_dbm) == (4.0, -82.0)
    assert p.header_bytes == 36 and p.link_budget == "absolute" and p.capture is None
    assert load_profile("ns3-80211a-rayleigh").fading.shape == 1.0


@pytest.mark.parametrize(("change", "field"), [
    ({"colour": "red"}, "colour"),
    ({"bandwidth_hz": -20e6}, "bandwidth_hz"),
    ({"path_loss": {"exponent": math.nan}}, "path_loss.exponent"),
    ({"tx_power_dbm": math.inf}, "tx_power_dbm"),
    ({"csma": {"cw_min": -1}}, "csma.cw_min"),
    ({"bandwidth_hz": 22e6}, "bandwidth_hz"),
])
def test_a_bad_profile_names_the_field(change: dict[str, object], field: str) -> None:
    doc = shipped_document("wifi") | change
    with pytest.raises(ValueError) as err:
        load_profile(doc)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(field), msg


def test_an_unknown_name_lists_the_shipped_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown radio profile 'wlan'.*wifi"):
        load_profile("wlan")
