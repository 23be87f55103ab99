"""`swarm view`: a finished run as one self-contained HTML replay page."""

from __future__ import annotations

import argparse
from pathlib import Path

from tools.viewer import write_viewer


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    v = sub.add_parser("view", help="write a replay page (one HTML file) of a finished run",
                       description="Write one self-contained HTML file that plays a finished "
                                   "run: agents moving epoch by epoch, task points open and "
                                   "done, charge points, radio ranges, per-epoch negotiation "
                                   "figures and the completion curve. Open it in any browser; "
                                   "it needs no network. RUN_DIR#epoch=N opens it at epoch N.")
    v.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a `swarm run --out` folder")
    v.add_argument("--out", type=Path, default=None, help="HTML file (default RUN_DIR/replay.html)")
    v.set_defaults(func=_view)


def _view(a: argparse.Namespace) -> int:
    out = write_viewer(a.run_dir, a.out or a.run_dir / "replay.html")
    print(f"wrote {out} (open it in a browser; add #epoch=N to start at epoch N)")
    return 0
