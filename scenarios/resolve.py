"""One rule for naming a scenario: a generator, a real-data builder, a file, or a document.

Every entry point (``swarm run``, ``compare``, ``experiment``, the Python API and the
PettingZoo environment) takes a scenario as

- a generator name, ``random_1`` ... ``random_27`` (paper Table 1): one instance per seed;
- a real-data builder name, ``bicycle``, ``taxi``, ``ridehail``, ``napa``: one instance
  per seed, built from the data that ships with the package;
- the path of a scenario file (JSON, ``swarm scenario schema``): the same instance
  whatever the seed;
- a :class:`~scenarios.model.Scenario` object, returned as it is.

and resolves it here, with one error text for a name that is none of these.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

from scenarios.builders import BUILDER_NAMES, FILES, build
from scenarios.datafiles import data_files
from scenarios.generate import GENERATOR_NAMES, generate
from scenarios.model import Scenario, ScenarioError, load_scenario

ScenarioSpec = str | Path | Scenario


@lru_cache(maxsize=16)
def _built(name: str, seed: int) -> Scenario:
    return build(name, seed).scenario  # reading the real data takes a second: once per process


def _not_found(spec: str) -> ScenarioError:
    return ScenarioError(
        f"{spec}: no such scenario file, and not a generator name "
        f"({GENERATOR_NAMES[0]} ... {GENERATOR_NAMES[-1]}) or builder "
        f"({', '.join(BUILDER_NAMES)})")


def scenario_picker(spec: ScenarioSpec) -> Callable[[int], Scenario]:
    """A seed -> :class:`Scenario` function for ``spec``. A file is read (and checked)
    once, here; a name is resolved on each call (a builder's instance is cached)."""
    if isinstance(spec, Scenario):
        fixed = spec
        return lambda _seed: fixed
    text = str(spec)
    key = text.lower()
    if key in GENERATOR_NAMES:
        return lambda seed: generate(key, seed)
    if key in BUILDER_NAMES:
        return lambda seed: _built(key, seed)
    path = Path(text)
    if path.is_dir():
        raise ScenarioError(f"{text}: is a folder; a scenario is a file (or a generator or "
                            f"builder name)")
    if not path.exists():
        raise _not_found(text)
    loaded = load_scenario(path)
    return lambda _seed: loaded


def resolve_scenario(spec: ScenarioSpec, scenario_seed: int) -> Scenario:
    """The scenario ``spec`` names, for ``scenario_seed`` (see the module's docstring)."""
    return scenario_picker(spec)(scenario_seed)


def scenario_label(spec: ScenarioSpec) -> str:
    """How results name the scenario: the document's name, else the spec lower-cased."""
    return spec.name if isinstance(spec, Scenario) else str(spec).lower()


def unavailable(spec: str) -> str | None:
    """Why ``spec`` cannot be had (a builder's data or a file missing), or None; reads no
    file beyond checking that it is there."""
    key = spec.lower()
    if key in GENERATOR_NAMES:
        return None
    if key in BUILDER_NAMES:
        try:
            data_files(FILES[key])
        except ScenarioError as err:
            return str(err)
        return None
    return None if Path(spec).is_file() else f"{spec}: no such scenario file"
