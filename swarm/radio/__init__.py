"""The radio: who hears a frame and when (the model), and the cell key space."""

from swarm.radio.cells import Cell, CellListener, cell_of, cells_around, radio_key, radio_prefix
from swarm.radio.model import Heard, Partition, RadioConfig, RadioFailure, RadioModel

__all__ = ["Cell", "CellListener", "Heard", "Partition", "RadioConfig", "RadioFailure",
           "RadioModel", "cell_of", "cells_around", "radio_key", "radio_prefix"]
