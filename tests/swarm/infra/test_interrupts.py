"""A Ctrl-C or SIGTERM is never lost (swarm.infra.interrupts): numpy swallows an interrupt
raised inside an attribute lookup it makes for itself, and the run loop raises it again."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm.infra import interrupts
from swarm.simulation import RunConfig, simulate_in_memory
from tests.helpers import host_spec, world_of


class _Lookup(type):
    """A class whose missing attributes are looked up in Python, as Python 3.11's
    ``EnumType.__getattr__`` is: numpy looks up ``__array_ufunc__`` and friends on it."""

    def __getattr__(cls, name: str) -> Any:
        if name.startswith("__array"):
            signal.raise_signal(signal.SIGTERM)  # the signal lands in this lookup
        raise AttributeError(name)


class _Odd(metaclass=_Lookup):
    pass


def _swallowed_sigterm() -> None:
    """SIGTERM's exception, raised where numpy clears it: nothing propagates."""
    assert (np.int8(1) == _Odd()) is not None


def test_numpy_swallows_the_interrupt_and_raise_pending_raises_it_again() -> None:
    with interrupts.installed():
        _swallowed_sigterm()  # the exception is gone ...
        assert interrupts.pending() is interrupts.Terminated  # ... but remembered
        with pytest.raises(interrupts.Terminated):
            interrupts.raise_pending()
    assert interrupts.pending() is None  # the block's end forgets it
    interrupts.raise_pending()  # and outside the block it is a no-op


def test_a_run_ends_at_the_epoch_after_a_swallowed_interrupt() -> None:
    setup = world_of("random_1", 0)
    spec = host_spec("hoas-paln", 0, setup=setup)
    seen: list[int] = []

    def observe(epoch: int, _views: Any, _outcome: Any) -> None:
        seen.append(epoch)
        if epoch == 2:
            _swallowed_sigterm()

    with interrupts.installed(), pytest.raises(interrupts.Terminated):
        simulate_in_memory(setup, spec, RunConfig(limit_time=60.0), observe=observe)
    assert seen[-1] == 2  # not one epoch more


def test_the_handlers_before_come_back() -> None:
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with interrupts.installed():
        assert signal.getsignal(signal.SIGTERM) is interrupts.on_sigterm
        assert signal.getsignal(signal.SIGINT) is interrupts.on_sigint
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


def test_an_interrupt_in_a_finalizer_is_raised_again_without_a_word(
        capsys: pytest.CaptureFixture[str]) -> None:
    class Finalized:
        def __del__(self) -> None:
            signal.raise_signal(signal.SIGINT)  # the signal lands in a finalizer

    with interrupts.installed():
        Finalized()  # (collected at once: "Exception ignored in ..." without the hook)
        assert interrupts.pending() is KeyboardInterrupt
        with pytest.raises(KeyboardInterrupt):
            interrupts.raise_pending()
    assert capsys.readouterr().err == ""


def test_after_an_interrupt_a_finalizers_error_is_not_printed() -> None:
    """An asyncio loop whose ``__init__`` an interrupt cut short fails in its ``__del__``
    (``AttributeError: ... '_ssock'``), which Python prints as "Exception ignored in" with a
    traceback; a command's process and its children hush such errors once an interrupt has
    come, and only then (the hook is process-wide: a process of its own)."""
    code = """
import sys
from swarm.infra import interrupts

class Broken:
    def __del__(self):
        raise AttributeError("cut short: " + self.tag)

interrupts.hush_finalizers()
b = Broken(); b.tag = "before"; del b
interrupts.note_interrupt()
b = Broken(); b.tag = "after"; del b
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, cwd=Path(__file__).resolve().parents[3])
    assert done.returncode == 0, done.stderr
    assert "cut short: before" in done.stderr  # a finalizer's error before any interrupt
    assert "cut short: after" not in done.stderr, done.stderr


def test_an_interrupt_while_the_error_log_is_installed_leaves_no_half_built_handler(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # the signal lands inside logging.Handler.__init__, after logging has listed the
    # handler and before it has its lock: logging's exit callback would fail on it
    import logging

    from swarm.infra import errorlog

    real = logging._addHandlerRef  # type: ignore[attr-defined]

    def listed_then_signalled(handler: logging.Handler) -> None:
        real(handler)
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(logging, "_addHandlerRef", listed_then_signalled)
    try:
        with interrupts.installed(), pytest.raises(interrupts.Terminated):
            errorlog.install(str(tmp_path / "agent-errors.log"))
        handlers = [h for h in logging.getLogger(errorlog.LOGGER).handlers
                    if isinstance(h, errorlog._FileHandler)]
        assert len(handlers) == 1 and handlers[0].lock is not None  # whole
    finally:
        errorlog.uninstall()
