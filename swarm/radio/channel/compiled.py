"""The medium's compiled loop (``kernel``), loaded once per process and compiled once per
machine.

Numba compiles ``kernel``'s functions on their first call and keeps the machine code in
its cache (``cache=True``): beside the module when its folder is writable (a checkout, a
virtualenv's site-packages: per installation), else in the user's cache folder
(``NUMBA_CACHE_DIR`` moves it). A cold cache costs about 15 s of CPU, once. Two processes
that start on a cold cache at once (two test workers, the hosts of a run) would each
compile it, so :func:`kernel`, when the cache lacks an entry point, takes an exclusive file
lock and calls every entry point of the loop on tiny worlds with the argument types the
medium uses: the first process compiles and writes the cache, the others wait and then
load it. With a warm cache it takes no lock and each entry point loads on its first call.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

_KERNEL: ModuleType | None = None


@contextlib.contextmanager
def _machine_lock() -> Iterator[None]:
    """An exclusive lock shared by every process of this installation on this machine
    (none where the platform or the temporary folder has no such lock)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    here = str(Path(__file__).resolve().parent)
    name = f"swarm-channel-kernel-{hashlib.sha256(here.encode()).hexdigest()[:16]}.lock"
    try:
        fd = os.open(os.path.join(tempfile.gettempdir(), name), os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def kernel(warm: Callable[[], None] | None = None) -> ModuleType:
    """The compiled loop. When numba's cache lacks one of its entry points, ``warm`` (the
    medium's :func:`~swarm.radio.channel.medium.warm_kernel`, which calls every entry point
    on tiny worlds) runs under the machine lock, so that one process compiles."""
    global _KERNEL
    if _KERNEL is not None:
        return _KERNEL
    _array_library_without_scipy()
    from swarm.radio.channel import kernel as k

    if _cached(k):  # each entry point loads from the cache on its first call
        _KERNEL = k
        return k
    with _machine_lock():
        _KERNEL = k  # the warm-up below runs the medium, which asks for it again
        try:
            if warm is not None and not _cached(k):  # (or another process did meanwhile)
                warm()
        except BaseException:
            _KERNEL = None
            raise
    return k


def _array_library_without_scipy() -> None:
    """Load numba's array library (``numba.np.arraymath``) without the SciPy import it
    makes to ask whether a BLAS is there (``scipy.linalg``: about 0.28 s, a tenth of a
    ``swarm channel run``). The answer only picks how numba compiles ``np.convolve`` and
    ``np.correlate`` (a loop of its own without one), which the loop never calls; numba's
    linear algebra asks SciPy again when it is compiled, so another user of numba in the
    process loses nothing. Where SciPy's BLAS or numba's array library is loaded already,
    nothing is done."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg.cython_blas" in sys.modules:
        return
    sys.modules["scipy.linalg.cython_blas"] = None  # type: ignore[assignment]  # import fails
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        del sys.modules["scipy.linalg.cython_blas"]


#: the loop's entry points (the functions the medium calls)
ENTRY_POINTS = ("near", "entries", "simulate", "access_tiles")


def _cached(k: ModuleType) -> bool:
    """Whether numba's cache holds machine code of every entry point for the module's
    current source (its index is stamped with the source's time and size). Read through
    numba's cache objects; any doubt counts as not cached."""
    try:
        return all(bool(getattr(k, name)._cache._cache_file._load_index())
                   for name in ENTRY_POINTS)
    except Exception:
        return False
