"""Agents' errors go to one log file of the run, not to the console.

An algorithm that raises in every phase would otherwise print a traceback per agent and
phase (hundreds). When the run names a log file (``SWARM_AGENT_ERROR_LOG`` in the
environment, which spawned agent hosts inherit), every process of the run appends the
records of :mod:`swarm.runtime.host`'s logger there instead: whole records, one
``write`` each (``O_APPEND``: processes never interleave within a record), up to
:data:`MAX_LOG_BYTES`. ``swarm run`` then prints one summary line and the first
traceback, and names the file for the rest.
"""

from __future__ import annotations

import logging
import os

from swarm.infra import interrupts

#: the environment variable naming the run's agent error log
ENV = "SWARM_AGENT_ERROR_LOG"
#: the log stops growing past this size (the count in result.json stays exact)
MAX_LOG_BYTES = 8 << 20
#: the logger whose records are agents' errors
LOGGER = "swarm.runtime.host"
#: what separates two records in the file
SEPARATOR = "\n----\n"


class _FileHandler(logging.Handler):
    def __init__(self, path: str) -> None:
        super().__init__(logging.WARNING)
        self.path = path
        self.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        try:
            data = (self.format(record) + SEPARATOR).encode("utf-8", "replace")
            os.makedirs(os.path.dirname(self.path) or ".", exist_ok=True)
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                if os.fstat(fd).st_size + len(data) <= MAX_LOG_BYTES:
                    os.write(fd, data)
            finally:
                os.close(fd)
        except Exception:  # a full disk must not break the run: the counts stay exact
            self.handleError(record)


def install(path: str | None = None) -> bool:
    """Send agents' errors of this process to ``path`` (default: ``$SWARM_AGENT_ERROR_LOG``)
    and not to the console. False (nothing changed) when no file is named."""
    path = path or os.environ.get(ENV)
    if not path:
        return False
    logger = logging.getLogger(LOGGER)
    # a Ctrl-C or SIGTERM waits until the handler is whole: one that landed in its
    # __init__ left logging a handler without its lock, and logging's exit callback then
    # printed an AttributeError traceback after the command's one line
    with interrupts.signals_deferred():
        for h in list(logger.handlers):
            if isinstance(h, _FileHandler):
                logger.removeHandler(h)
        logger.addHandler(_FileHandler(path))
        logger.propagate = False
    return True


def uninstall() -> None:
    """Agents' errors of this process go to the console again."""
    logger = logging.getLogger(LOGGER)
    for h in list(logger.handlers):
        if isinstance(h, _FileHandler):
            logger.removeHandler(h)
    logger.propagate = True


def records(path: str | os.PathLike[str]) -> list[str]:
    """The records in a log file (empty if there is none)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            text = f.read()
    except FileNotFoundError:
        return []
    return [r for r in text.split(SEPARATOR) if r.strip()]
