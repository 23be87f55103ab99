"""Atomic file output: an interrupted run never leaves a half-written result.

The temporary file comes from :func:`tempfile.mkstemp`, which creates it mode 0600;
before the rename it gets the mode an ordinary ``open(path, "w")`` would give
(0666 less the process umask), so results stay readable by the user's group -- or the
mode asked for (``mode=0o600`` for a secret: it is never readable by others, not even
for the moment between writing and renaming).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import stat
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path


def _umask() -> int:
    """The process umask, read without changing it where the system allows."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)  # no way to read it without setting it: set it straight back
    os.umask(old)
    return old


def _destination(path: Path) -> Path | None:
    """Where a write to ``path`` is renamed into place: ``path``, or the file a symlink
    there names (the link stays a link); None for what exists and is not a regular file
    or a folder (a terminal, a pipe, ``/dev/stdout``, ``/dev/null``): a stream, written
    straight, never replaced by a file (as root, a rename onto ``/dev/null`` replaces
    the device)."""
    try:
        st = os.stat(path)  # (through symlinks)
    except (FileNotFoundError, NotADirectoryError):
        return Path(os.path.realpath(path)) if os.path.islink(path) else path
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    if stat.S_ISREG(st.st_mode):
        return Path(os.path.realpath(path))
    return None


def _write_stream(path: Path, data: bytes) -> None:
    """``data`` written straight to the stream at ``path``; a failure names ``path``."""
    try:
        with open(path, "wb") as f:
            f.write(data)
    except OSError as err:
        raise OSError(err.errno, err.strerror, str(path)) from None


def _stage(path: Path, data: bytes, mode: int | None = None) -> str:
    """``data`` in a temporary file beside ``path``, flushed to disk; its name. A failed
    write (a full disk) removes it and names ``path`` in the error. ``mode``: the file's
    mode (default: an ordinary new file's, 0666 less the umask)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, (0o666 & ~_umask()) if mode is None else mode)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException as err:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(err, OSError) and err.errno is not None:
            raise OSError(err.errno, err.strerror, str(path)) from None  # name the file
        raise
    return tmp


def atomic_write_bytes(path: Path, data: bytes, *, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename;
    ``mode``: its mode from the first byte on (default: an ordinary new file's). A
    symlink's file is replaced and the link kept; a stream (``/dev/stdout``, a pipe) is
    written straight (:func:`_destination`)."""
    path = Path(path)
    dest = _destination(path)
    if dest is None:
        _write_stream(path, data)
        return path
    tmp = _stage(dest, data, mode)
    try:
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def atomic_write_set(folder: Path, files: Sequence[tuple[str, bytes]]) -> list[Path]:
    """Write several files of one folder as a set: every file is staged (written and
    flushed in full) before the first is renamed into place, in the order given (put the
    one that names the others last). A write that fails, a full disk for one, leaves
    the folder as it was: the earlier set whole. Only a kill between two renames (a few
    microseconds) can mix two sets, and a reader finds that out from the last file's
    checksums of the others (``tools.outputs.runfolder``)."""
    folder = Path(folder)
    staged: list[tuple[str, Path]] = []
    try:
        for name, data in files:
            if (dest := _destination(folder / name)) is None:
                raise OSError(errno.EINVAL, "not a regular file (a folder's files are "
                              "written as a set)", str(folder / name))
            staged.append((_stage(dest, data), dest))
        for tmp, dest in staged:
            os.replace(tmp, dest)
    except BaseException:
        for tmp, _ in staged:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise
    return [folder / name for name, _ in files]


def atomic_write_text(path: Path, text: str) -> Path:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def check_folder(path: Path) -> None:
    """An output folder given as ``path``: NotADirectoryError naming it if something else
    is there (a file), before anything is run or written, not at the first write into it."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(path))
    if os.path.islink(path) and not os.path.exists(path):  # (mkdir would say "File exists")
        raise FileNotFoundError(errno.ENOENT, f"a symbolic link to {os.readlink(path)}, "
                                              f"which is not there", str(path))


@contextlib.contextmanager
def hold_folder(path: Path, busy: str) -> Iterator[None]:
    """The folder ``path`` (it exists) held by this process for the block: a lock on the
    folder itself (``flock`` on its descriptor: no file is made in it, and the lock goes
    however the process ends). Another process holding it: ValueError ``busy``."""
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(busy) from None
        yield
    finally:
        os.close(fd)  # (the lock goes with it)
