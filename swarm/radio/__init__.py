"""The radio: who hears a frame and when (the model), and the cell key space."""

from swarm.radio.cells import Cell, CellListener, cell_of, cells_around, radio_key, radio_prefix
from swarm.radio.factory import make_radio
from swarm.radio.model import (
    Audience,
    DiscRadio,
    Fate,
    Heard,
    Partition,
    PhaseFrames,
    RadioConfig,
    RadioFailure,
    RadioModel,
)

__all__ = ["Audience", "Cell", "CellListener", "DiscRadio", "Fate", "Heard", "Partition",
           "PhaseFrames", "RadioConfig", "RadioFailure", "RadioModel", "cell_of", "cells_around",
           "make_radio", "radio_key", "radio_prefix"]
