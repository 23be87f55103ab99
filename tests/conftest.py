"""What every test folder shares: the fixtures here, the builders in ``tests/helpers.py``.

The tests are laid out by the layer they exercise, as the code is (tools -> scenarios ->
swarm -> transport): ``tests/transport``, ``tests/swarm/<room>``, ``tests/scenarios``,
``tests/tools``; the repository's own checks (layout, self-containment) stay at the top.
Each test is also marked with its layer, so ``pytest -m transport`` runs one layer
wherever its files are, and ``pytest -m "not slow"`` (``make test-fast``) leaves out the
multi-process and long-running ones.

Shared fixtures:

* ``small_world``: Random_10's instance 2 as a world setup (the conformance kit's world);
* ``finished_run``: the folder of one finished run (Random_10, 40 minutes, in memory),
  made once per session and only read by the tests that take it;
* ``scripted_llm``: the scripted chat-completions server (``tests/llm_server.py``, seed
  0), one per test module;
* ``browser``: one headless chromium (``tests/browser.py``, a 1280 x 1000 window) for the
  page tests of a session; they skip where chromium is not installed.

The builders (``tests/helpers.py``): ``SWARM`` (the command as a process), ``swarm_here``
(the command in this process), ``world_of`` (a named scenario's world, made once),
``host_spec``, ``begun_host``, ``virtual_bus`` and ``net_in_virtual_time``, the
hand-built agents, worlds and views, and ``free_port``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from swarm.infra.blas import one_thread_unless_set
from swarm.world import WorldSetup
from tests.helpers import world_of
from tests.llm_server import Scripted

if TYPE_CHECKING:
    from tests.browser import Browser

HERE = Path(__file__).resolve().parent
LAYERS = ("transport", "swarm", "scenarios", "tools")


def pytest_configure(config: pytest.Config) -> None:
    # the processes the tests start run numpy's BLAS in one thread, as the swarm
    # command's do (swarm.infra.blas: its idle threads' spin is a tenth of a short run's CPU)
    one_thread_unless_set()
    for layer in LAYERS:
        config.addinivalue_line("markers", f"{layer}: a test of the {layer} layer (by its folder)")


#: the modules of the longest tests, collected first, longest first: over two processes a
#: long test or module that starts last is the whole suite's tail. README.md's recipes
#: (4-9 minutes) lead ``make test``'s slow part; the modules of the not-slow part whose
#: tests take longest together (5-11 s each; they go to the processes a module at a time)
#: lead that part.
LONGEST_FIRST = ("tests/tools/test_docs_recipes.py",
                 "tests/tools/test_viewer.py",
                 "tests/swarm/algorithms/test_algorithm_conformance.py",
                 "tests/tools/test_compare_experiment.py",
                 "tests/swarm/analysis/test_bounds.py",
                 "tests/scenarios/test_env.py",
                 "tests/tools/test_hostile_pages.py",
                 "tests/swarm/runtime/test_runtime_equivalence.py")


def _rank(item: pytest.Item) -> int:
    for k, prefix in enumerate(LONGEST_FIRST):
        if item.nodeid.startswith(prefix):
            return k
    return len(LONGEST_FIRST)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        rel = Path(str(item.fspath)).resolve().relative_to(HERE).parts
        if len(rel) > 1 and rel[0] in LAYERS:
            item.add_marker(getattr(pytest.mark, rel[0]))
    items.sort(key=_rank)  # (stable)


@pytest.fixture(scope="session")
def small_world() -> WorldSetup:
    return world_of("random_10", 2)


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished run's folder (read it, never write into it: other tests share it)."""
    from tools.commands.cli import main

    out = tmp_path_factory.mktemp("run")
    assert main(["run", "random_10", "--transport", "memory", "--limit-time", "40", "--quiet",
                 "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def scripted_llm(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Scripted]:
    server = Scripted(tmp_path_factory.mktemp("llm"), "--seed", "0")
    yield server
    server.stop()


@pytest.fixture(scope="session")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Browser]:
    """One chromium for every page test of the session (imported here, not above: most
    sessions open no page)."""
    from tests.browser import Browser, chromium_or_skip

    b = Browser(chromium_or_skip(), tmp_path_factory.mktemp("profile"), size=(1280, 1000))
    try:
        yield b
    finally:
        b.close()
