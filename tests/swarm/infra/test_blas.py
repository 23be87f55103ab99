"""The swarm command runs numpy's BLAS in one thread unless the environment says otherwise."""

from __future__ import annotations

import os
import subprocess
import sys

from swarm.infra.blas import VARIABLE, one_thread_unless_set

#: the command's entry point (``swarm --version``), then numpy imported as a run imports it:
#: the variable as the process has it and the threads the process then has
PROBE = """
import os, sys
sys.argv = ["swarm", "--version"]
from tools.commands import entry
try:
    entry.main()
except SystemExit:  # (--version's own exit)
    pass
import numpy
print(os.environ.get("OPENBLAS_NUM_THREADS"), len(os.listdir("/proc/self/task")))
"""


def _probe(**env: str) -> list[str]:
    clean = {k: v for k, v in os.environ.items() if k != VARIABLE}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**clean, **env},
                         capture_output=True, text=True, check=True, timeout=120)
    return out.stdout.split()[-2:]


def test_the_command_starts_numpy_with_no_blas_thread_of_its_own() -> None:
    assert _probe() == ["1", "1"]  # the variable set, and numpy started no thread pool


def test_a_count_someone_set_is_kept() -> None:
    assert _probe(**{VARIABLE: "2"})[0] == "2"
    env: dict[str, str] = {VARIABLE: "3"}
    one_thread_unless_set(env)
    assert env == {VARIABLE: "3"}
    empty: dict[str, str] = {}
    one_thread_unless_set(empty)
    assert empty == {VARIABLE: "1"}
