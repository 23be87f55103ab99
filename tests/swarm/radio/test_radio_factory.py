"""The radio of a run comes from one factory and its configuration names the profile: the
disc for ``ideal`` (and for methods with global knowledge), the shared medium for every
other profile; a bad profile is refused naming the field."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from scenarios.generate import generate
from swarm.radio import DiscRadio, RadioConfig, make_radio
from swarm.radio.air import MediumRadio
from swarm.radio.channel.profiles import shipped_document
from swarm.runtime.spec import HostSpec


def test_the_factory_builds_the_disc_for_ideal_and_a_medium_for_every_other_profile() -> None:
    assert RadioConfig().profile == "ideal"
    assert isinstance(make_radio(RadioConfig(), 0), DiscRadio)
    wifi = RadioConfig(profile="wifi")
    assert isinstance(make_radio(wifi, 0), MediumRadio)
    assert make_radio(wifi, 0).needs_frames and not make_radio(RadioConfig(), 0).needs_frames
    # agents with global knowledge hear everyone: the disc, whatever the profile
    assert isinstance(make_radio(wifi, 0, global_range=True), DiscRadio)
    doc = shipped_document("lora-sf7") | {"name": "my-lora", "sf": 9}
    mine = RadioConfig(profile=doc)
    assert isinstance(make_radio(mine, 0), MediumRadio)
    assert mine.radio_profile.sf == 9


@pytest.mark.parametrize(("profile", "field"), [
    ("no-such-radio", "unknown radio profile 'no-such-radio'"),
    (shipped_document("wifi") | {"colour": "blue"}, "colour"),
    (shipped_document("wifi") | {"bandwidth_hz": -20e6}, "bandwidth_hz"),
    (shipped_document("wifi") | {"path_loss": {"exponent": math.nan}}, "path_loss.exponent"),
])
def test_a_bad_profile_is_refused_naming_what_is_wrong(profile: object, field: str) -> None:
    with pytest.raises(ValidationError, match=field.replace(".", r"\.")):
        RadioConfig(profile=profile)  # type: ignore[arg-type]


def test_the_min_range_rule_is_the_discs_only() -> None:
    RadioConfig(range_rule="min")
    with pytest.raises(ValidationError, match="range_rule 'min' is the ideal radio's"):
        RadioConfig(profile="wifi", range_rule="min")


def test_a_profile_travels_in_the_host_spec_and_in_a_scenario() -> None:
    doc = shipped_document("wifi") | {"name": "wifi-far", "rate_mbps": 12.0}
    spec = HostSpec.of("hoas-paln", {}, 3, radio=RadioConfig(profile=doc, loss=0.1))
    back = HostSpec.from_wire(spec.to_wire())
    assert back == spec and back.radio.radio_profile.rate_mbps == 12.0
    s = generate("random_10", 0)
    again = type(s).model_validate(s.model_dump() | {"radio": {"profile": "lora-sf7"}})
    assert again.radio.profile == "lora-sf7"


def test_each_senders_power_puts_half_of_a_lone_frame_through_at_its_radius() -> None:
    radio = make_radio(RadioConfig(profile="wifi"), 0)
    assert isinstance(radio, MediumRadio)
    radio.begin_epoch(0, np.arange(2), np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([8.0, 2.0]))
    assert radio.tx_dbm[0] > radio.tx_dbm[1]  # the farther-reaching radio sends louder
    assert radio.reach_km > 8.0 and radio.knowledge_km >= radio.reach_km
    assert radio.listen_reach_km() == radio.knowledge_km


def test_the_audience_is_the_pairs_within_reception_and_the_agents_within_knowledge() -> None:
    radio = make_radio(RadioConfig(profile="wifi"), 0)
    assert isinstance(radio, MediumRadio)
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 400, (300, 2))  # km: wider than the knowledge range
    ids = np.arange(300) * 3 + 1
    radio.begin_epoch(2, ids, xy, np.full(300, 8.0))
    assert radio.reach_km == radio.medium.reception_range_m() / 1000.0
    mine = ids[:7]
    aud = radio.audience(mine)
    d = np.hypot(xy[:, None, 0] - xy[None, :7, 0], xy[:, None, 1] - xy[None, :7, 1])
    want = {(s, r) for s, r in zip(*np.nonzero(d <= radio.reach_km), strict=True) if s != r}
    assert set(zip(aud.s_rows.tolist(), aud.r_idx.tolist(), strict=True)) == want
    context = np.flatnonzero(d.min(axis=1) <= radio.knowledge_km)
    assert 7 <= len(context) < 300 and aud.context.tolist() == context.tolist()
