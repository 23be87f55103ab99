"""Learning in the emulator: the PettingZoo environment (:mod:`swarm.learn.env`) and the
MADL and QMIX trainers (:mod:`swarm.learn.madl`, :mod:`swarm.learn.qmix`).

Everything here needs the ``[learn]`` extra (torch, pettingzoo, gymnasium, torchrl);
nothing else in the package imports it. The networks and the observation builder
that execution shares live in :mod:`swarm.algorithms` (``observation``, ``policy_net``).
:func:`learning_available` says whether the extra is there, importing none of it.
"""

from __future__ import annotations

import importlib.util


def learning_available() -> bool:
    """True when torch (the ``[learn]`` extra) is installed."""
    return importlib.util.find_spec("torch") is not None
