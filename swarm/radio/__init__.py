"""The radio: who hears a frame and when (the model), and the cell key space."""

from swarm.radio.cells import Cell, cell_of, cells_around, radio_key, radio_prefix
from swarm.radio.model import Partition, RadioConfig, RadioFailure, RadioModel

__all__ = ["Cell", "Partition", "RadioConfig", "RadioFailure", "RadioModel", "cell_of",
           "cells_around", "radio_key", "radio_prefix"]
