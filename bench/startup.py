"""How long a command takes to answer: the ``swarm`` command's start-up, side by side with
a bare Python interpreter, and the default run in memory as a whole process.

    python -m bench.startup [--rounds 9] [--run-rounds 5] [--skip-run] [--imports]

Every figure is the emulator machine's **wall time of a whole process**, start to exit
(what a user waits for), the median over the rounds; the commands alternate round by
round, so a change of the machine's load falls on all of them alike (the load is printed
beside them). The rows:

* ``python -c pass``: the interpreter alone, the floor no command can go below;
* ``swarm --version``, ``swarm --help``, ``swarm algos`` (target: at most 0.3 s each);
* ``swarm run --transport memory``: the default run (HoAs-PALN on Random_1, 36 epochs)
  in memory, written to a temporary folder (target: at most 2.5 s); ``cpu s`` beside it
  is that process's user + system CPU time, which does not depend on the load.

``--imports`` also prints where the start-up of each command goes: the import time of
each top-level package it loads (``python -X importtime``, self time summed by package;
one run, so read it for proportions).
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

BIN = Path(sys.executable).parent
#: the installed console script where there is one (what a user runs), else its entry
SWARM = ([str(BIN / "swarm")] if (BIN / "swarm").is_file() else
         [sys.executable, "-c", "import sys; from tools.commands.entry import main; "
                                "sys.exit(main())"])
TARGET_S = {"--version": 0.3, "--help": 0.3, "algos": 0.3, "run": 2.5}


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds of ``cmd`` as a whole process (its output discarded)."""
    cpu0, t0 = _cpu_children(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0, _cpu_children() - cpu0


def _load() -> str:
    return "load " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def _imports(cmd: list[str]) -> str:
    """Self import time by top-level package of one run of ``cmd`` (``-X importtime``)."""
    env = {**os.environ, "PYTHONPROFILEIMPORTTIME": "1"}
    err = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         env=env).stderr
    by: dict[str, int] = defaultdict(int)
    for line in err.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+\d+ \|\s*(\S+)", line)
        if m:
            by[m.group(2).split(".")[0]] += int(m.group(1))
    total = sum(by.values())
    top = sorted(by.items(), key=lambda kv: -kv[1])[:12]
    return (f"{total / 1e6:.3f} s of imports: " +
            ", ".join(f"{k} {v / 1e3:.0f} ms" for k, v in top))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.startup", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=9, help="rounds of the quick commands")
    p.add_argument("--run-rounds", type=int, default=5, help="rounds of the default run")
    p.add_argument("--skip-run", action="store_true", help="leave the default run out")
    p.add_argument("--imports", action="store_true",
                   help="also print each command's import time by package")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        commands = {"python -c pass": [sys.executable, "-c", "pass"],
                    "swarm --version": [*SWARM, "--version"],
                    "swarm --help": [*SWARM, "--help"],
                    "swarm algos": [*SWARM, "algos"]}
        if not a.skip_run:
            commands["swarm run --transport memory"] = [
                *SWARM, "run", "--transport", "memory", "--quiet", "--out",
                str(Path(tmp) / "run")]
        walls: dict[str, list[float]] = {k: [] for k in commands}
        cpus: dict[str, list[float]] = {k: [] for k in commands}
        print(f"# bench.startup: {_load()} at the start", flush=True)
        for cmd in commands.values():  # one warm-up each: the files in the page cache
            _timed(cmd)
        for r in range(max(a.rounds, a.run_rounds)):
            for name, cmd in commands.items():
                if r >= (a.run_rounds if name.startswith("swarm run") else a.rounds):
                    continue
                wall, cpu = _timed(cmd)
                walls[name].append(wall)
                cpus[name].append(cpu)
        floor = statistics.median(walls["python -c pass"])
        print(f"# {_load()} at the end; wall and CPU of whole processes, medians")
        print(f"{'command':32s} {'n':>3s} {'wall s':>8s} {'min s':>7s} {'x python':>8s} "
              f"{'cpu s':>7s} {'target':>7s}")
        for name in commands:
            w = statistics.median(walls[name])
            key = name.split()[1] if name.startswith("swarm ") else ""
            target = TARGET_S.get(key)
            mark = "" if target is None else f"{'<=' if w <= target else '> '} {target:g}"
            print(f"{name:32s} {len(walls[name]):3d} {w:8.3f} {min(walls[name]):7.3f} "
                  f"{w / floor:8.1f} {statistics.median(cpus[name]):7.3f} {mark:>7s}")
        if a.imports:
            print()
            for name, cmd in commands.items():
                if name != "python -c pass":
                    print(f"{name}: {_imports(cmd)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
