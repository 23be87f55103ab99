"""What the exact-optimum checks (``bench.bounds_check``, ``bench.hindsight_check``) share:
their options for a series of small random instances."""

from __future__ import annotations

import argparse


def instance_options(ap: argparse.ArgumentParser, instances: int) -> None:
    """``--instances`` (default ``instances``), ``--first-seed``, and the short mission the
    exact search can still enumerate (``--limit-time`` 40, ``--interval`` 10)."""
    ap.add_argument("--instances", type=int, default=instances)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--limit-time", type=float, default=40.0)
    ap.add_argument("--interval", type=float, default=10.0)
