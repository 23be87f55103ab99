"""The medium's compiled loop is compiled once per machine: a process that starts after
another has made it ready loads every entry point from numba's cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

PROBE = """
import json
from swarm.radio.channel import compiled
from swarm.radio.channel.medium import warm_kernel
k = compiled.kernel(warm_kernel)  # on a cold cache: compiles, under the lock
warm_kernel()  # every entry point called once
print(json.dumps({n: [sum(getattr(k, n).stats.cache_hits.values()),
                      sum(getattr(k, n).stats.cache_misses.values())]
                  for n in ("simulate", "access_tiles", "near")}))
"""


@pytest.mark.slow
def test_a_second_process_loads_the_compiled_loop_from_the_cache() -> None:
    def probe() -> dict[str, list[int]]:
        out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                             check=True, timeout=600)
        return dict(json.loads(out.stdout.strip().splitlines()[-1]))

    probe()  # compiles on a cold cache (under the machine lock), else loads
    again = probe()
    assert all(hits >= 1 and misses == 0 for hits, misses in again.values()), again


@pytest.mark.slow
def test_two_processes_on_a_cold_cache_compile_the_loop_once(tmp_path: Path) -> None:
    """Two processes that start at once on an empty numba cache (``NUMBA_CACHE_DIR``):
    one compiles under the machine lock, which takes seconds; the other waits for it and
    loads every entry point from the cache it wrote."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    procs = [subprocess.Popen([sys.executable, "-c", PROBE], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for _ in range(2)]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=900)
        assert p.returncode == 0, err[-2000:]
        outs.append(dict(json.loads(out.strip().splitlines()[-1])))
    compiled = [any(misses for _, misses in o.values()) for o in outs]
    assert compiled.count(True) == 1, outs  # one compiled, the other only loaded
    loaded = outs[compiled.index(False)]
    assert all(hits >= 1 for hits, _ in loaded.values()), loaded


def test_the_loop_loads_without_scipy_and_numbas_linear_algebra_still_works() -> None:
    """numba asks SciPy whether a BLAS is there when its array library loads (0.28 s of
    SciPy); the medium loads that library without it, and numba's own linear algebra,
    compiled afterwards in the same process, still finds SciPy's BLAS."""
    code = """
import sys
import numpy as np
from swarm.radio.channel.medium import warm_kernel
warm_kernel()
assert "scipy.linalg" not in sys.modules, "scipy.linalg was imported"
from numba import njit
dot = njit(lambda a, b: np.dot(a, b))
assert dot(np.ones(3), np.arange(3.0)) == 3.0
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
