"""The medium's compiled loop (``kernel``), loaded once per process and built once per
installation, in one of two forms.

**Built** (the default): the loop's four entry points compiled ahead of time by numba
(``numba.pycc``) into an extension module of their own, once per installation and source:
``__pycache__`` beside this module when its folder is writable, else the user's cache
folder (``SWARM_CHANNEL_LOOP_DIR`` moves it). A process that finds it loads it like any
extension, without importing numba at all (about 0.9 s of numba's own start-up saved in
every process that runs a radio: ``swarm channel run``, a run under wifi, each host of
one). Building it takes about 20-40 s of CPU, once; it runs in a child process (the
compiler's output stays out of the command's) under an exclusive file lock, so of several
processes that start at once the first builds and the others wait and load it. Where it
cannot be built (numba without ``pycc``, no C compiler) a note of why is left beside it, and
the loop runs in the JIT form; every later process reads the note and goes straight there.

**JIT** (``SWARM_CHANNEL_LOOP=jit``, and the fall-back): numba compiles ``kernel``'s functions
on their first call and keeps the machine code in its cache (``cache=True``): beside the
module when its folder is writable, else in the user's cache folder (``NUMBA_CACHE_DIR``
moves it). A cold cache costs about 15 s of CPU, once. Two processes that start on a cold
cache at once would each compile it, so :func:`kernel`, when the cache lacks an entry point,
takes the same lock and calls every entry point of the loop on tiny worlds with the
argument types the medium uses: the first process compiles and writes the cache, the
others wait and then load it. With a warm cache it takes no lock and each entry point
loads on its first call.

Both forms are the same numba compilation of the same source (no fast-math in either):
the same outcomes to the bit (``tests/swarm/radio/test_channel_cache.py``).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import re
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

_KERNEL: ModuleType | None = None

#: the loop's form: "built" (the default: the extension, or the JIT where it cannot be
#: built) or "jit"
FORM_ENV = "SWARM_CHANNEL_LOOP"
#: where the built extension is kept (default: ``__pycache__`` beside this module when
#: writable, else the user's cache folder)
DIR_ENV = "SWARM_CHANNEL_LOOP_DIR"
#: the whole build's bound (a compiler that hangs must not hang the run)
BUILD_TIMEOUT_S = 900.0
#: whether this process built the extension (rather than finding it built)
BUILT_HERE = False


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
    """The compiled loop: the built extension (built first under the machine lock if this
    installation has none for the current source), or, where it cannot be built or the
    JIT form is asked for, numba's JIT. In the JIT form, when numba's cache lacks one of
    its entry points, ``warm`` (the medium's :func:`~swarm.radio.channel.medium.warm_kernel`,
    which calls every entry point on tiny worlds) runs under the machine lock, so that one
    process compiles."""
    global _KERNEL
    if _KERNEL is not None:
        return _KERNEL
    if os.environ.get(FORM_ENV, "built") != "jit":
        loop = _built()
        if loop is not None:
            _KERNEL = loop
            return loop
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


# ---------------------------------------------------------------------- the built form
#: each entry point's arguments and results, as the medium passes them: a lower-case
#: code is a C-contiguous array of one dimension, an upper-case one a scalar, of int64
#: (i), float64 (f), uint64 (u), bool (b) or int8 (c). The built form is compiled for
#: exactly these, and its wrapper (:func:`_guarded`) refuses anything else; the JIT form
#: would compile another version for other types.
ARGS: dict[str, tuple[str, str]] = {
    "near": ("ffffF", "ii"),
    "entries": ("iiiifiiiffUBFFBFFF", "iiff"),
    "simulate": ("ifuiiiifffbfiibiiffbcb", "I"),
    "access_tiles": ("ifuiiiifffiiffffiiiiiiFFfb", "I"),
}
_DTYPES = {"i": "int64", "f": "float64", "u": "uint64", "b": "bool", "c": "int8"}


def _signatures() -> dict[str, Any]:
    """The entry points' numba types, from :data:`ARGS`."""
    from numba import types as t

    def one(code: str) -> Any:
        scalar = getattr(t, "boolean" if code.lower() == "b" else _DTYPES[code.lower()])
        return scalar if code.isupper() else t.Array(scalar, 1, "C")

    def result(codes: str) -> Any:
        if len(codes) == 1:
            return one(codes)
        if len(set(codes)) == 1:
            return t.UniTuple(one(codes[0]), len(codes))
        return t.Tuple(tuple(one(c) for c in codes))

    return {fn: result(out)(*(one(c) for c in args)) for fn, (args, out) in ARGS.items()}


def _guarded(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` (an entry point of the built extension), refusing with a TypeError naming
    the argument what it was not compiled for: its machine code reads an array as
    C-contiguous of its one type, so a strided view would be read wrongly and another
    type could crash the process. (About 0.1 us an array.)"""
    import numpy as np

    codes = ARGS[name][0]
    arrays = tuple((i, np.dtype(_DTYPES[c])) for i, c in enumerate(codes) if c.islower())
    n = len(codes)

    def call(*args: Any) -> Any:
        if len(args) != n:
            raise TypeError(f"the channel loop's {name} takes {n} arguments, not {len(args)}")
        for i, dt in arrays:
            a = args[i]
            if not (isinstance(a, np.ndarray) and a.dtype == dt and a.ndim == 1
                    and a.flags.c_contiguous):
                what = (f"a {a.ndim}-d {a.dtype} array{'' if a.flags.c_contiguous else ' view'}"
                        if isinstance(a, np.ndarray) else type(a).__name__)
                raise TypeError(f"the channel loop's {name}: argument {i + 1} must be a "
                                f"C-contiguous 1-d {dt} array, not {what}")
        return fn(*args)

    call.__name__ = call.__qualname__ = name
    call.__doc__ = getattr(fn, "__doc__", None)
    return call


def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "-"


def _built_path() -> Path | None:
    """The extension's file for this source, this numba and this interpreter (None: no
    folder to keep it in)."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in ("kernel.py", "slots.py"):
        h.update((here / f).read_bytes())
    for part in (_version("numba"), _version("llvmlite"), _version("numpy"), sys.version,
                 sysconfig.get_platform()):
        h.update(part.encode())
    name = f"swarm_channel_loop_{h.hexdigest()[:16]}"
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    folder = os.environ.get(DIR_ENV)
    if folder:
        candidates = [Path(folder)]
    else:
        cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        candidates = [here / "__pycache__", cache / "swarm" / "channel-loop"]
    for d in candidates:
        with contextlib.suppress(OSError):
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK) or (d / (name + suffix)).exists():
                return d / (name + suffix)
    return None


def _module_name(path: Path) -> str:
    """The built extension's module name (its file name without the extension suffix)."""
    return path.name.split(".")[0]


def _failed(path: Path) -> Path:
    return path.with_name(_module_name(path) + ".failed.txt")


def _built() -> ModuleType | None:
    """The built extension, built first if this installation has none for this source
    (None: it cannot be built here, or its file does not load: the JIT form then)."""
    global BUILT_HERE
    path = _built_path()
    if path is None:
        return None
    if not path.exists() and not _failed(path).exists():
        with _machine_lock():
            if not path.exists() and not _failed(path).exists():  # (or another process did)
                BUILT_HERE = True
                _build(path)
    if not path.exists():
        return None
    try:
        return _load(path)
    except Exception as err:  # a damaged file: noted, and the JIT from now on
        _note_failure(path, f"the built loop {path} does not load: {type(err).__name__}: {err}")
        return None


def _note_failure(path: Path, why: str) -> None:
    with contextlib.suppress(OSError):
        tmp = _failed(path).with_suffix(".tmp")
        tmp.write_text(why.strip() + "\n")
        os.replace(tmp, _failed(path))


def _build(path: Path) -> None:
    """Build the extension in a child process (its compiler's output captured), written
    to ``path`` whole or not at all; a failure leaves the note :func:`_failed` instead.
    (A plain subprocess waited for here, like a compiler run, not one of the workers of
    ``swarm.infra.processes``: a Ctrl-C reaches it with the process group and ends it,
    and an interrupted build leaves no note, so the next process tries again.)"""
    root = str(Path(__file__).resolve().parents[3])
    code = ("import sys; sys.path.insert(0, sys.argv[1]); "
            "from swarm.radio.channel.compiled import _build_here; _build_here(sys.argv[2])")
    try:
        out = subprocess.run([sys.executable, "-c", code, root, str(path)],
                             capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        _note_failure(path, f"building the loop took over {BUILD_TIMEOUT_S:g} s")
        return
    if out.returncode < 0 or out.returncode in (130, 143):
        return  # the build was interrupted, not refused: the next process tries again
    if out.returncode != 0 or not path.exists():
        lines = [ln.strip() for ln in (out.stderr or out.stdout).splitlines() if ln.strip()]
        errors = [ln for ln in lines if re.match(r"[\w.]+(Error|Exception)\b", ln)]
        _note_failure(path, f"building the loop failed (exit {out.returncode}): "
                            + (errors or lines or ["no output"])[-1])
        return
    if path.parent == Path(__file__).resolve().parent / "__pycache__":
        # this installation's own folder holds one source's loop: the older ones go (a
        # shared cache folder keeps every one, other installations may use them)
        for old in path.parent.glob("swarm_channel_loop_*"):
            if not old.name.startswith(_module_name(path) + "."):
                with contextlib.suppress(OSError):
                    old.unlink()


def _build_here(target: str) -> None:
    """(In the build's child process.) Compile the entry points with numba's ahead-of-time
    compiler into a temporary folder beside ``target``, then move the file into place."""
    import warnings

    path = Path(target)
    _array_library_without_scipy()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's pending deprecation
        from numba.pycc import CC

        from swarm.radio.channel import kernel as k

        name = _module_name(path)
        with tempfile.TemporaryDirectory(dir=path.parent, prefix=".build-") as tmp:
            cc = CC(name)
            cc.output_dir = tmp
            cc.verbose = False
            for fn, sig in _signatures().items():
                cc.export(fn, sig)(getattr(k, fn).py_func)
            cc.compile()
            [made] = [p for p in Path(tmp).iterdir() if p.name.startswith(name + ".")]
            os.replace(made, path)


def _load(path: Path) -> ModuleType:
    """Import the built extension, with the loop's codes and parameter slots beside its
    four functions (what the JIT form's module has), each function behind its check of
    its arguments (:func:`_guarded`)."""
    from swarm.radio.channel import slots

    name = _module_name(path)
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"no loader for {path}")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for key in ENTRY_POINTS:
        if not callable(getattr(mod, key, None)):
            raise ImportError(f"{path} has no {key}")
        setattr(mod, key, _guarded(key, getattr(mod, key)))
    for key in dir(slots):
        if key.isupper():
            setattr(mod, key, getattr(slots, key))
    return mod
