"""numpy's BLAS in one thread for the ``swarm`` command and every process it starts.

numpy's wheels bring OpenBLAS, which starts a pool of worker threads (one per core) when
numpy is imported, and those threads spin for a while before they sleep, whether or not
anything calls BLAS. Nothing on a run's path does (the world, the agents and the radio
are element-wise numpy and compiled loops; the bounds' solvers are HiGHS), so the spin is
only cost, paid once by every process that imports numpy: the default run in memory
spent about 9 % of its CPU there (0.17 s of 1.93 s, measured on a 2-core machine), and a
run over four host processes pays it five times (its CPU 12.5 -> 11.6 s, its wall 7.2 ->
6.7 s, the same schedule digest).

So the ``swarm`` command (``tools.commands.cli.main``) sets ``OPENBLAS_NUM_THREADS=1``
before numpy is imported, unless the environment already says how many (a value someone
set is kept), and the processes it starts (agent hosts, grid workers, bound solvers)
inherit it. The Python API leaves its caller's environment alone. (A BLAS pool is
threads, and only a process that runs one thread forks its agent hosts instead of
spawning them: :mod:`swarm.infra.processes`.)
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

#: the variable OpenBLAS reads when it is loaded (numpy's and SciPy's bundled builds alike)
VARIABLE = "OPENBLAS_NUM_THREADS"


def one_thread_unless_set(environ: MutableMapping[str, str] = os.environ) -> None:
    """BLAS in one thread for this process (if numpy is not imported yet) and its
    children, unless ``environ`` already names a count."""
    environ.setdefault(VARIABLE, "1")
