"""What every test folder shares.

The tests are laid out by the layer they exercise, as the code is (tools -> scenarios ->
swarm -> transport): ``tests/transport``, ``tests/swarm/<room>``, ``tests/scenarios``,
``tests/tools``; the repository's own checks (layout, self-containment) stay at the top.
Each test is also marked with its layer, so ``pytest -m transport`` runs one layer
wherever its files are, and ``pytest -m "not slow"`` (``make test-fast``) leaves out the
multi-process and long-running ones.
"""

from __future__ import annotations

from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
LAYERS = ("transport", "swarm", "scenarios", "tools")


def pytest_configure(config: pytest.Config) -> None:
    for layer in LAYERS:
        config.addinivalue_line("markers", f"{layer}: a test of the {layer} layer (by its folder)")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        rel = Path(str(item.fspath)).resolve().relative_to(HERE).parts
        if len(rel) > 1 and rel[0] in LAYERS:
            item.add_marker(getattr(pytest.mark, rel[0]))
