"""How long the quick experiment sets take: ``swarm experiment radios --quick`` (target: at
most 3 minutes) and ``swarm experiment all --quick`` (target: at most 5 minutes), each
into a fresh temporary folder, as whole processes.

    python -m bench.quick_set [--skip-all] [--jobs N]

Every figure is a whole command's: its **wall time** (what a user waits for, which on a
shared machine follows the load, printed before and after), its **CPU time** (user +
system of the command and its worker processes, which does not depend on the load), and
``CPU / cores``, the wall time the command needs at the least on this machine's cores
when nothing else runs (its workers busy all the time: a floor, not a measurement).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent
SWARM = ([str(BIN / "swarm")] if (BIN / "swarm").is_file() else
         [sys.executable, "-c", "import sys; from tools.commands.entry import main; "
                                "sys.exit(main())"])
TARGET_S = {"radios": 180.0, "all": 300.0}


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _runs(folder: Path) -> int:
    return sum(1 for _ in folder.rglob("result.json"))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.quick_set", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--skip-all", action="store_true", help="time the radios group only")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: the "
                                                          "command's, one per core)")
    a = p.parse_args(argv)
    cores = os.cpu_count() or 1
    for group in ("radios",) if a.skip_all else ("radios", "all"):
        with tempfile.TemporaryDirectory(prefix="bench-quick-") as tmp:
            cmd = [*SWARM, "experiment", group, "--quick", "--quiet", "--out", tmp,
                   *(("--jobs", str(a.jobs)) if a.jobs else ())]
            before = _load()
            cpu0, t0 = _cpu_children(), time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
            wall, cpu = time.perf_counter() - t0, _cpu_children() - cpu0
            print(f"experiment {group} --quick: {_runs(Path(tmp))} runs, wall {wall:.0f} s, "
                  f"CPU {cpu:.0f} s, CPU / {cores} cores {cpu / cores:.0f} s "
                  f"(target {TARGET_S[group]:.0f} s); load {before} -> {_load()}",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
