"""`swarm view`: a finished run (or two, side by side) as one self-contained HTML replay
page; `swarm view --live`: a running run, followed over Zenoh, on a local web page."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    v = sub.add_parser(
        "view", help="replay page of a finished run (one HTML file), or --live: follow a run",
        description="Write one self-contained HTML file that plays a finished run: agents "
                    "moving epoch by epoch on a zoomable km map, task points open and done, "
                    "charge points, radio ranges, per-epoch negotiation figures, who heard "
                    "whom and each agent's proposal per round (--negotiation), and the "
                    "completion curve. Two run folders play side by side on one timeline. "
                    "Open it in any browser; it needs no network. FILE#epoch=N opens it at "
                    "epoch N. With --live: follow a running Zenoh run and serve a page at "
                    "http://127.0.0.1:PORT (docs/viewer.md).")
    v.add_argument("run_dirs", type=Path, nargs="*", metavar="RUN_DIR",
                   help="a `swarm run --out` folder, or two to compare (none with --live)")
    v.add_argument("--out", type=Path, default=None,
                   help="HTML file (default: RUN_DIR/replay.html for one run; for two, "
                        "A-vs-B.html beside them, in the first one's parent folder)")
    v.add_argument("--label", action="append", default=None, metavar="NAME",
                   help="a name per run folder, in order (default: the folder names when "
                        "there are two)")
    v.add_argument("--negotiation", action="store_true",
                   help="record the negotiation first where a folder has no negotiation.json "
                        "(the run is repeated in memory and must give the same schedule "
                        "digest; default: show it only where it is recorded)")
    lv = v.add_argument_group("live view")
    lv.add_argument("--live", action="store_true",
                    help="follow a running run instead of replaying one (default: replay)")
    lv.add_argument("--connect", default=None, metavar="ENDPOINT",
                    help="--live: the run's Zenoh endpoint, e.g. tcp/127.0.0.1:7447 (its "
                         "--listen or --connect; no default)")
    lv.add_argument("--run-id", default=None, metavar="ID",
                    help="--live: the run's id (its --run-id; no default)")
    lv.add_argument("--key-file", type=Path, default=None, metavar="FILE",
                    help="--live: the run's key, to verify what the world signs (default: "
                         "none; then epochs are shown unverified, and the page says so)")
    lv.add_argument("--port", type=int, default=8765,
                    help="--live: the local page's port on 127.0.0.1 (default 8765; 0: any "
                         "free port, printed)")
    v.set_defaults(func=_view)


def default_out(run_dirs: list[Path]) -> Path:
    """Where the page goes without ``--out``: one run's page in its folder
    (``RUN_DIR/replay.html``); two runs' page beside them, in no run's folder
    (``PARENT/A-vs-B.html``, in the first run's parent): a run folder holds one run."""
    if len(run_dirs) == 2:
        a, b = (Path(d) for d in run_dirs)
        return a.resolve().parent / f"{a.resolve().name}-vs-{b.resolve().name}.html"
    return Path(run_dirs[0]) / "replay.html"


def _view(a: argparse.Namespace) -> int:
    if a.live:
        if a.run_dirs:
            raise ValueError("--live follows a running run: give --connect and --run-id, "
                             "not a run folder")
        if a.connect is None or a.run_id is None:
            raise ValueError("--live needs --connect ENDPOINT and --run-id ID")
        try:
            from tools.viewer.live import serve_live
        except ImportError as err:
            raise ValueError(f"swarm view --live needs the 'live' extra ({err.name} is "
                             f"missing): pip install -e '.[live]'") from None

        return serve_live(a.connect, a.run_id, key_file=a.key_file, port=a.port)
    if not a.run_dirs:
        raise ValueError("give a run folder (or two), or --live")
    from tools.viewer.replay import write_viewer

    out = a.out or default_out(a.run_dirs)
    out = write_viewer(a.run_dirs, out, negotiation=a.negotiation, labels=a.label)
    print(f"wrote {out} (open it in a browser; add #epoch=N to start at epoch N)")
    return 0
