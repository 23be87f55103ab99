"""The one factory of a run's radio: :func:`make_radio` builds the
:class:`~swarm.radio.model.RadioModel` of a :class:`~swarm.radio.model.RadioConfig`."""

from __future__ import annotations

from swarm.radio.air import MediumRadio
from swarm.radio.model import DiscRadio, RadioConfig, RadioModel


def make_radio(config: RadioConfig, seed: int, *, global_range: bool = False) -> RadioModel:
    """The radio of a run's :class:`RadioConfig` and seed. The ``ideal`` profile is the disc
    (:class:`DiscRadio`); every other profile is the shared medium (:class:`MediumRadio`).
    ``global_range``: every agent hears every other, on the disc whatever the profile
    (methods with global knowledge are reference points: their agents know everything,
    the radio included)."""
    profile = config.radio_profile
    if global_range or profile.kind == "ideal":
        return DiscRadio(config, seed, global_range=global_range)
    return MediumRadio(config, seed, profile)
