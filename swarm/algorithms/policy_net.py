"""The policy network shared by MADL and QMIX's per-agent Q function (PyTorch, CPU).

Imported only when a learned policy is first used: it imports torch, which the
``[learn]`` extra installs. The network scores every candidate slot of an
observation (:mod:`swarm.algorithms.learned`) with the same weights: a small
convolution over the egocentric grid and an encoder of the agent's own state give
a context, and one head scores ``(context, slot features)`` for each slot, so the
score of a point does not depend on which slot it landed in. Masked slots get a
very low score.

Inference runs on one thread with deterministic kernels and one agent at a time,
so every process computes the same bits for the same observation (the schedule
digest is the same in memory and over Zenoh).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from swarm.algorithms.observation import CHANNELS, GRID, N_CAND, N_OWN, OBS_SIZE, SLOTS

MASKED = -1e9
FORMAT = "swarm-policy/1"


class PolicyNet(nn.Module):
    """Scores of the SLOTS candidates of a batch of flat observations."""

    def __init__(self, hidden: int = 64) -> None:
        super().__init__()
        self.hidden = hidden
        self.conv = nn.Sequential(
            nn.Conv2d(CHANNELS, 16, 3, padding=1), nn.ReLU(),
            nn.Conv2d(16, 16, 3, stride=2, padding=1), nn.ReLU(), nn.Flatten())
        conv_out = 16 * ((GRID + 1) // 2) ** 2
        self.grid_enc = nn.Sequential(nn.Linear(conv_out, hidden), nn.ReLU())
        self.own_enc = nn.Sequential(nn.Linear(N_OWN, hidden), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(2 * hidden + N_CAND, hidden), nn.ReLU(),
                                  nn.Linear(hidden, 1))

    def forward(self, obs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``obs`` [B, OBS_SIZE], ``mask`` [B, SLOTS] (nonzero = allowed) -> [B, SLOTS]."""
        b = obs.shape[0]
        own = obs[:, :N_OWN]
        cand = obs[:, N_OWN:N_OWN + SLOTS * N_CAND].reshape(b, SLOTS, N_CAND)
        grid = obs[:, N_OWN + SLOTS * N_CAND:].reshape(b, CHANNELS, GRID, GRID)
        ctx = torch.cat([self.grid_enc(self.conv(grid)), self.own_enc(own)], dim=1)
        ctx = ctx.unsqueeze(1).expand(b, SLOTS, ctx.shape[1])
        q = self.head(torch.cat([ctx, cand], dim=2)).squeeze(2)
        return q.masked_fill(mask == 0, MASKED)


def setup_inference() -> None:
    """One thread, deterministic kernels: the same bits in every process."""
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)


def save(net: PolicyNet, path: Path, meta: dict[str, Any]) -> Path:
    """Write the weights and ``meta`` (the command that made them, figures) to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"format": FORMAT, "hidden": net.hidden, "obs_size": OBS_SIZE, "slots": SLOTS,
           "state_dict": net.state_dict(), "meta": json.dumps(meta)}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(doc, tmp)
    tmp.replace(path)
    return path


def _document(path: Path, method: str | None) -> dict[str, Any]:
    """The checkpoint document in ``path``, checked: ValueError naming the file for one
    that does not read (any file torch cannot load with ``weights_only``: a web page, a
    truncated file), is not ours, was made for other observations, or (``method``) says
    it was trained by another method (one whose metadata names none is taken)."""
    try:
        doc = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # (UnpicklingError, EOFError, zip errors, ...: not a checkpoint)
        why = err.strerror if isinstance(err, OSError) and err.strerror else type(err).__name__
        raise ValueError(f"{path}: not a readable checkpoint (torch.load: {why})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} checkpoint")
    try:
        if doc["obs_size"] != OBS_SIZE or doc["slots"] != SLOTS:
            raise ValueError(f"{path}: made for observations of {doc['obs_size']} values and "
                             f"{doc['slots']} slots, this code builds {OBS_SIZE} and {SLOTS}")
        made_by = json.loads(doc["meta"]).get("method")
    except (KeyError, TypeError, AttributeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: a damaged {FORMAT} checkpoint ({type(err).__name__}: "
                         f"{err})") from None
    if method is not None and made_by is not None and made_by != method:  # (None: unsaid)
        raise ValueError(f"{path}: a {made_by} checkpoint, not {method}'s (`swarm train "
                         f"{method}` makes one)")
    return dict(doc)


def check(path: Path, method: str | None = None) -> None:
    """Raise ValueError naming ``path`` unless it is a checkpoint this code can load
    (of ``method``, when given): what :func:`load` checks, without building the net."""
    setup_inference()
    _document(path, method)


def load(path: Path, method: str | None = None) -> PolicyNet:
    """The network stored in ``path`` (a :func:`save` checkpoint, of ``method`` when
    given), ready for inference."""
    setup_inference()
    doc = _document(path, method)
    net = PolicyNet(int(doc["hidden"]))
    try:
        net.load_state_dict(doc["state_dict"])
    except (KeyError, TypeError, RuntimeError) as err:
        raise ValueError(f"{path}: a damaged {FORMAT} checkpoint ({type(err).__name__})") from None
    net.eval()
    return net


def meta_of(path: Path) -> dict[str, Any]:
    """The metadata stored with a checkpoint."""
    doc = torch.load(path, map_location="cpu", weights_only=True)
    return dict(json.loads(doc["meta"]))


def greedy(net: PolicyNet, vector: NDArray[np.float32], mask: NDArray[np.int8]) -> int:
    """The allowed slot of highest score for one observation (lowest slot on ties)."""
    with torch.inference_mode():
        q = net(torch.from_numpy(vector[None, :]), torch.from_numpy(mask[None, :]))
    return int(torch.argmax(q[0]).item())
