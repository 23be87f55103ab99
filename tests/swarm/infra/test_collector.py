"""A run holds the cyclic garbage collector at fewer collections, what existed before it
frozen, and gives the collector back as it found it, however the run ends; a big import
(torch's) runs no collection and is never scanned after it."""

from __future__ import annotations

import gc
import subprocess
import sys

import pytest

from swarm.infra.collector import YOUNG_THRESHOLD, big_import, few_collections
from swarm.simulation import RunConfig, simulate
from tests.helpers import REPO_ROOT, world_of


def test_the_block_sets_the_collector_and_gives_it_back_however_it_ends() -> None:
    before = gc.get_threshold()
    assert gc.get_freeze_count() == 0
    with few_collections():
        assert gc.get_threshold() == (YOUNG_THRESHOLD, *before[1:])
        frozen = gc.get_freeze_count()
        assert frozen > 0  # what existed is frozen: never scanned during the block
        with few_collections():  # a nested block keeps the outer one's setting
            assert gc.get_freeze_count() == frozen
        assert gc.get_freeze_count() == frozen and gc.get_threshold()[0] == YOUNG_THRESHOLD
    assert gc.get_threshold() == before and gc.get_freeze_count() == 0
    with pytest.raises(RuntimeError), few_collections():
        raise RuntimeError("a run that fails")
    assert gc.get_threshold() == before and gc.get_freeze_count() == 0


def test_cycles_made_during_the_block_are_still_collected() -> None:
    class Node:
        def __init__(self) -> None:
            self.me = self

    with few_collections():
        import weakref

        ref = weakref.ref(Node())  # a cycle, unreachable at once
        assert ref() is not None  # (reference counting alone cannot free it)
        for _ in range(3):
            gc.collect()
        assert ref() is None


def test_a_run_is_held_so_and_leaves_the_collector_as_it_was() -> None:
    from swarm.runtime.memory import MemoryRuntime
    from tests.helpers import host_spec, ids_of

    before = gc.get_threshold()
    seen: list[tuple[int, int, int]] = []
    setup = world_of("random_10", 1)
    rt = MemoryRuntime(host_spec("hoas-paln", 1), ids_of(setup))
    simulate(setup, RunConfig(limit_time=20.0), rt,
             progress=lambda *_: seen.append(gc.get_threshold()))
    assert seen and all(t[0] == YOUNG_THRESHOLD for t in seen)
    assert gc.get_threshold() == before and gc.get_freeze_count() == 0


def test_a_big_import_runs_no_collection_and_is_frozen_after_it() -> None:
    try:
        with big_import():
            assert not gc.isenabled()
            made = [[k] for k in range(1000)]  # (what an import makes, and keeps)
        assert gc.isenabled() and gc.get_freeze_count() >= len(made)
        gc.unfreeze()
        gc.disable()  # a caller that had the collector off keeps it off
        with pytest.raises(ImportError), big_import():
            raise ImportError("a library that fails to import")
        assert not gc.isenabled() and gc.get_freeze_count() > 0
    finally:
        gc.enable()
        gc.unfreeze()
    with few_collections(), big_import():  # in a run's block: its end unfreezes them
        pass
    assert gc.get_freeze_count() == 0


@pytest.mark.slow  # (a process that imports torch)
def test_the_learned_rows_network_imports_torch_without_a_collection() -> None:
    # torch's import, and the compiler packages its deterministic mode imports, made the
    # collector run 5 full collections among 660 (0.6 s) and scan the same objects after
    code = """
import gc
full = []  # the collections during the import
from swarm.algorithms import learned
gc.callbacks.append(lambda phase, info: phase == "stop" and full.append(info["generation"]))
learned.policy_net()
assert "torch" in __import__("sys").modules and gc.isenabled()
print(len(full), gc.get_freeze_count())
"""
    out = subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO_ROOT,
                         capture_output=True, text=True).stdout.split()
    assert out[0] == "0" and int(out[1]) > 100_000, out
