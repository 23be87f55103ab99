"""The radio channel: airtime, link budget, fading, error models, bursts and the shared
medium, as pure keyed functions (docs/channel.md). Imports nothing above ``swarm.rng``."""

from swarm.radio.channel.medium import CAUSES, Medium, Outcome, Receivers, Transmissions
from swarm.radio.channel.profiles import RadioProfile, load_profile, profile_names

__all__ = ["CAUSES", "Medium", "Outcome", "RadioProfile", "Receivers", "Transmissions",
           "load_profile", "profile_names"]
