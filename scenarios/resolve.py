"""One rule for naming a scenario (a generator, a real-data builder, a file, or a
document), and the one resolver of a run (:func:`resolve_run`).

Every entry point (``swarm run``, ``compare``, ``experiment``, the Python API and the
PettingZoo environment) takes a scenario as

- a generator name, ``random_1`` ... ``random_27`` (paper Table 1): one instance per seed;
- a real-data builder name, ``bicycle``, ``taxi``, ``ridehail``, ``napa``: one instance
  per seed, built from the data that ships with the package;
- the path of a scenario file (JSON, ``swarm scenario schema``): the same instance
  whatever the seed;
- a :class:`~scenarios.model.Scenario` object, returned as it is.

and resolves it here, with one error text for a name that is none of these.

:func:`resolve_run` turns what a user asks for (a
:class:`~swarm.runtime.run.RunSpec`: the CLI's options, the API's arguments, a grid's
cell, a resume) into the one frozen :class:`~swarm.runtime.run.ResolvedRun` that runs,
grids, resumes, bounds, the viewer's re-run and the shipped tables take. It is the only
place a run's scenario is resolved and given its radius.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

from pydantic import ValidationError

from scenarios.convert import world_setup
from scenarios.datafiles import BUILDER_FILES, BUILDER_NAMES, data_files
from scenarios.generate import GENERATOR_NAMES, generate
from scenarios.model import Scenario, ScenarioError, load_scenario
from swarm import limits
from swarm.algorithms import get_algorithm
from swarm.infra.names import shown
from swarm.radio import RadioConfig
from swarm.runtime.backplane import check_name
from swarm.runtime.run import (
    ResolvedRun,
    RunSpec,
    host_settings,
    keys_of,
    resolve_params,
)
from swarm.runtime.security import LinkSecurity, is_loopback, read_key_file, read_secret_file
from swarm.runtime.spec import HostSpec, cell_km_of
from swarm.simulation import RunConfig
from transport.networks import NETWORKS

ScenarioSpec = str | Path | Scenario


@lru_cache(maxsize=16)
def _built(name: str, seed: int) -> Scenario:
    from scenarios.builders import build  # (the importer, and pyproj, only when building)

    return build(name, seed).scenario  # reading the real data takes a second: once per process


def _not_found(spec: str) -> ScenarioError:
    from swarm.infra.names import did_you_mean

    hint = did_you_mean(spec, (*GENERATOR_NAMES, *BUILDER_NAMES))
    return ScenarioError(
        f"{spec}: no such scenario file{hint}, and not a generator name "
        f"({GENERATOR_NAMES[0]} ... {GENERATOR_NAMES[-1]}) or builder "
        f"({', '.join(BUILDER_NAMES)})")


def scenario_picker(spec: ScenarioSpec, radius: float | None = None
                    ) -> Callable[[int], Scenario]:
    """A seed -> :class:`Scenario` function for ``spec``, every agent's radius set to
    ``radius`` km when it is given. A file is read (and checked) once, here; a name is
    resolved on each call (a builder's instance is cached)."""
    if radius is not None:
        pick = scenario_picker(spec)
        return lambda seed: pick(seed).with_radius(radius)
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


def resolve_scenario(spec: ScenarioSpec, scenario_seed: int = 0, radius: float | None = None
                     ) -> Scenario:
    """The scenario ``spec`` names, for ``scenario_seed`` (see the module's docstring),
    with every agent's radius ``radius`` km when it is given."""
    return scenario_picker(spec, radius)(scenario_seed)


def resolve_run(spec: RunSpec) -> ResolvedRun:
    """The one resolved, validated value of the run ``spec`` asks for: its scenario (for
    the scenario seed, with the radius), the radio (the scenario's, with the run's fields
    over it), the algorithm's parameters, the epoch times, the host spec and the keys.
    Raises ValueError (or ScenarioError / AlgorithmError, both ValueErrors) naming what is
    wrong, before anything is built or spawned."""
    _check_numbers(spec)
    sseed = spec.resolved_scenario_seed
    if not isinstance(spec.scenario, str | Path | Scenario):
        raise ScenarioError(f"a scenario is a name, a file or a Scenario document, got "
                            f"{type(spec.scenario).__name__}")
    scenario = resolve_scenario(spec.scenario, sseed, spec.radius)
    config = RunConfig(interval=spec.interval, limit_time=spec.limit_time,
                       decision_time=spec.decision_time)
    try:
        radio = RadioConfig.model_validate({**scenario.radio.model_dump(), **spec.radio})
    except ValidationError as err:
        e = err.errors()[0]
        raise ValueError(f"radio setting {'.'.join(map(str, e['loc']))}: {e['msg']} "
                         f"(got {shown(repr(e.get('input')))})") from None
    limits.check_radio(radio, "radio")
    host = HostSpec(get_algorithm(spec.algorithm),
                    resolve_params(spec.algorithm, spec.algo_params, spec.limit_time), radio=radio,
                    cell_km=cell_km_of(scenario.agents), **host_settings(spec))
    # refused before anything is built or spawned: the figure and the limit
    limits.check_run_size(len(scenario.agents), config.epochs, spec.processes,
                          spec.remote_hosts)
    text = scenario.model_dump_json(indent=1) + "\n"
    digest = hashlib.sha256(text.encode()).hexdigest()
    setting_key, run_key = keys_of(spec, digest, host)
    meta = scenario.meta or {}
    warnings = tuple(str(w) for w in (meta.get("import") or {}).get("warnings", []))
    return ResolvedRun(spec=spec, scenario_name=scenario.name, scenario_json=text,
                       scenario_digest=digest, scenario_seed=sseed,
                       scenario_warnings=warnings, setup=world_setup(scenario), config=config,
                       host=host, setting_key=setting_key, run_key=run_key)


#: RunSpec fields by the kind of value each takes (the API passes them as given; the
#: command line's parser has made them so already): checked first, so that a wrong kind
#: is one line naming the field, not a TypeError from deep inside
_WHOLE = ("max_phases", "processes", "local_hosts", "remote_hosts")
_NUMBERS = ("interval", "limit_time", "phase_timeout_ms", "join_timeout_s", "agent_cpu_scale",
            "time_scale")
_NUMBERS_OR_NONE = ("radius", "hop_us")
_FLAGS = ("authenticate", "standing")
_TEXTS_OR_NONE = ("algorithm", "transport", "listen", "connect", "run_id", "tls_cert",
                  "tls_key", "tls_ca", "auth_user", "decision_time")
_PATHS_OR_NONE = ("key_file", "auth_password_file")


def _check_kinds(spec: RunSpec) -> None:
    """Each field of ``spec`` of the kind it takes (ValueError naming the field)."""
    def wrong(name: str, want: str) -> ValueError:
        return ValueError(f"{name} must be {want}, got {getattr(spec, name)!r:.40}")

    for name in _WHOLE:
        v = getattr(spec, name)
        if not isinstance(v, int) or isinstance(v, bool):
            raise wrong(name, "a whole number")
    for name in (*_NUMBERS, *_NUMBERS_OR_NONE):
        v = getattr(spec, name)
        if v is None and name in _NUMBERS_OR_NONE:
            continue
        if not isinstance(v, int | float) or isinstance(v, bool):
            raise wrong(name, "a number")
    for name in _FLAGS:
        if not isinstance(getattr(spec, name), bool):
            raise wrong(name, "True or False")
    for name in _TEXTS_OR_NONE:
        v = getattr(spec, name)
        if v is not None and not isinstance(v, str):
            raise wrong(name, "a text")
    for name in _PATHS_OR_NONE:
        v = getattr(spec, name)
        if v is not None and not isinstance(v, str | Path):
            raise wrong(name, "a file path")


def _check_numbers(spec: RunSpec) -> None:
    """The run-level numbers a scenario does not check: finite and within the limits."""
    _check_kinds(spec)
    for name, seed in (("seed", spec.seed), ("scenario seed", spec.scenario_seed)):
        if seed is None:
            continue
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise ValueError(f"{name} must be an integer, got {seed!r}")
        if seed < 0:
            raise ValueError(f"{name} must be >= 0, got {seed}")
        if seed > limits.MAX_ID:
            raise ValueError(f"seeds must be at most {limits.MAX_ID}")
    if spec.processes < 0 or spec.remote_hosts < 0:
        raise ValueError("--processes and --remote-hosts must be >= 0")
    if spec.run_id is not None:
        check_name("--run-id", spec.run_id)
    _check_carriage(spec)


def _check_carriage(spec: RunSpec) -> None:
    """How the run is carried, checked before anything is built or said: the transport and
    the options only it takes, the endpoints' form, a listener beyond loopback without a
    key, the link security's files (the run key itself is read, or written, when the run
    starts)."""
    known = ("memory", *NETWORKS)  # (read now: a networked transport may be added late)
    if spec.transport not in known:
        raise ValueError(f"unknown transport {spec.transport!r}; valid: {', '.join(known)}")
    if spec.transport == "memory" and (spec.processes or spec.remote_hosts or spec.listen
                                       or spec.connect):
        raise ValueError("--processes, --remote-hosts, --listen and --connect need "
                         "--transport zenoh")
    for ep in (spec.listen, spec.connect):
        if ep is not None and (ep.count("/") < 1 or not ep.split("/", 1)[1]
                               or not ep.split("/", 1)[0]):
            raise ValueError(f"zenoh endpoint {ep!r} is not of the form <protocol>/<address>, "
                             f"e.g. tcp/127.0.0.1:7447")
    if spec.key_file is not None:
        if Path(spec.key_file).is_dir():
            raise ValueError(f"--key-file {spec.key_file}: is a folder, expected a file")
        if Path(spec.key_file).exists():  # (a missing one is written when the run starts)
            read_key_file(Path(spec.key_file), warn=False)
    links = (spec.tls_cert, spec.tls_key, spec.tls_ca, spec.auth_user, spec.auth_password_file)
    if any(v is not None for v in links):
        if spec.key_file is None:
            raise ValueError("TLS and --auth-user options need --key-file too")
        if spec.auth_password_file is not None:
            read_secret_file(Path(spec.auth_password_file), "--auth-password-file", warn=False)
    link = LinkSecurity(tls_cert=spec.tls_cert, tls_key=spec.tls_key, tls_ca=spec.tls_ca,
                        auth_user=spec.auth_user,
                        auth_password=None if spec.auth_password_file is None else "unread")
    if spec.listen is not None:
        link.check_listen(spec.listen)
    if (spec.listen is not None and not is_loopback(spec.listen) and spec.key_file is None):
        raise ValueError(f"--listen {spec.listen} is not a loopback address: anyone who "
                         f"reaches it joins the run; give --key-file FILE (and "
                         f"--tls-cert/--tls-key for a tls/ endpoint)")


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
            data_files(BUILDER_FILES[key])
        except ScenarioError as err:
            return str(err)
        return None
    return None if Path(spec).is_file() else f"{spec}: no such scenario file"
