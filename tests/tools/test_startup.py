"""Commands that answer at once: the command line imports heavy libraries only where a
command uses them, so ``swarm --version``, ``--help`` and ``algos`` load none of them
(their wall time is bench/startup.py's figure, never a test's)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from swarm.algorithms import catalogue, registered
from tests.helpers import REPO_ROOT

#: what no command pays for unless it uses it
HEAVY = ("matplotlib", "scipy", "torch", "aiohttp", "openai", "tqdm", "pyproj", "zenoh",
         "pandas", "PIL", "numba", "llvmlite")
#: what the quick commands need not even import
BASE = ("numpy", "pydantic", "msgpack", "asyncio")


def _loaded(code: str) -> set[str]:
    """The modules a fresh interpreter has loaded after ``code`` (run to its end, a
    SystemExit included)."""
    probe = (f"import sys, json\ntry:\n    {code}\nexcept SystemExit:\n    pass\n"
             f"finally:\n    sys.stdout.write('\\n' + json.dumps(sorted(sys.modules)))\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         cwd=REPO_ROOT, timeout=120, check=True).stdout
    return set(json.loads(out.rsplit("\n", 1)[-1]))


def _of(loaded: set[str], roots: tuple[str, ...]) -> list[str]:
    return sorted(m for m in loaded if m.split(".")[0] in roots)


def test_importing_the_command_line_loads_no_heavy_library() -> None:
    # what `python -X importtime -c "import tools.commands.cli"` shows, as a list
    loaded = _loaded("import tools.commands.cli")
    assert _of(loaded, HEAVY + BASE) == []
    assert not [m for m in loaded if m.startswith(("scenarios.", "tools.outputs", "tools.viewer",
                                                   "swarm.algorithms.", "swarm.world"))]


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["run", "--help"], ["algos"]])
def test_the_quick_commands_load_no_heavy_library(argv: list[str]) -> None:
    code = (f"sys.argv = ['swarm', *{argv!r}]; from tools.commands.entry import main; "
            f"sys.exit(main())")
    loaded = _loaded(code)
    assert _of(loaded, HEAVY + BASE) == []
    # `swarm algos` lists every algorithm from the catalogue: no algorithm module loaded
    assert [m for m in loaded if m.startswith("swarm.algorithms.")] in (
        [], ["swarm.algorithms.catalogue"])


def test_swarm_algos_lists_every_algorithm_with_its_parameters() -> None:
    out = subprocess.run([sys.executable, "-c", "import sys; from tools.commands.entry import "
                          "main; sys.exit(main())", "algos"], capture_output=True, text=True,
                         cwd=REPO_ROOT, timeout=120, check=True).stdout
    expected = [catalogue.Entry.of(cls).line() for cls in registered().values()]
    assert out.splitlines() == expected


def test_the_shipped_catalogue_is_what_the_classes_say() -> None:
    # a changed default, a new parameter or algorithm: `python -m swarm.algorithms` again
    assert catalogue._read() == catalogue.from_classes(), "run: python -m swarm.algorithms"


def test_finding_an_algorithm_imports_its_module_only() -> None:
    loaded = _loaded("from swarm.algorithms import get_algorithm; get_algorithm('hoas-paln')")
    mine = {m for m in loaded if m.startswith("swarm.algorithms.")}
    assert mine == {"swarm.algorithms.catalogue", "swarm.algorithms.common",
                    "swarm.algorithms.hoas"}
    assert _of(loaded, HEAVY) == []


def test_the_python_api_loads_no_heavy_library_until_it_is_used() -> None:
    loaded = _loaded("import swarm; swarm.run, swarm.compare, swarm.build")
    assert _of(loaded, HEAVY) == []
