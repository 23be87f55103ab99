"""One run, resolved once: what a user asks for (:class:`RunSpec`) and the one frozen,
validated value that everything below the command line executes (:class:`ResolvedRun`).

The resolver, ``scenarios.resolve.resolve_run`` (one floor up: it knows scenario names),
turns a :class:`RunSpec` into a :class:`ResolvedRun`: the scenario document and its
digest, the world it sets up, the algorithm with its validated parameters, the radio,
the epoch times, the host spec, the setting key and the run key. Runs, grids, resumes,
bounds, the viewer's re-run and the shipped tables take that value; nothing below the
place where user input arrives resolves a scenario again.

Adding a run parameter touches at most three places: a :class:`RunSpec` field (its
default); if the hosts use it, a :class:`~swarm.runtime.spec.HostSpec` field of the same
name (copied over by name, validated there); and its command-line option. The keys and
the result's ``params`` follow from the fields: a field decides the schedule (it enters
the setting key) unless it is listed in :data:`CARRIAGE`, and every field but the
secrets' paths is recorded.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm import limits
from transport.networks import NETWORKS

if TYPE_CHECKING:  # (imported where used: the command line builds a RunSpec at once)
    from swarm.agent.algorithm import Params
    from swarm.runtime.base import Runtime
    from swarm.runtime.host import TraceHook
    from swarm.runtime.security import Security
    from swarm.runtime.spec import HostSpec
    from swarm.simulation import RunConfig
    from swarm.world import WorldSetup

DEFAULT_SCENARIO = "random_1"

#: The one rule for the default transport, the same in the CLI and the API: a single run
#: (``swarm run``, ``swarm.run``) moves its frames over Zenoh, real messaging in one
#: process with nothing else to start; a grid of runs (``swarm compare``, ``swarm
#: experiment``, ``swarm.compare``) runs in memory, the same schedule and faster sweeps.
#: A :class:`RunSpec` is also a grid's cell, so it takes the grid's default.
RUN_TRANSPORT = "zenoh"
GRID_TRANSPORT = "memory"
#: ``memory``, the lockstep runtime, and every networked transport
#: (:data:`transport.networks.NETWORKS`), which the networked runtime runs over
TRANSPORTS = ("memory", *NETWORKS)


@dataclass(frozen=True)
class RunSpec:
    """Everything a user says about one run (the CLI's options, the API's arguments, a
    grid's cell). Built only where user input arrives; :func:`scenarios.resolve.resolve_run`
    turns it into a :class:`ResolvedRun`.

    ``scenario`` is a scenario reference: a generator or builder name, a file path, or a
    ``scenarios.model.Scenario`` document (this floor does not know the document type)."""

    scenario: object = DEFAULT_SCENARIO
    algorithm: str = "hoas-paln"
    seed: int = 0
    scenario_seed: int | None = None
    interval: float = 5.0
    limit_time: float = 180.0
    radius: float | None = None
    algo_params: Mapping[str, Any] = field(default_factory=dict)
    radio: Mapping[str, Any] = field(default_factory=dict)
    transport: str = GRID_TRANSPORT  # a single run's entry points pass RUN_TRANSPORT
    max_phases: int = limits.DEFAULT_MAX_PHASES
    processes: int = 0  # zenoh: spawned agent-host processes (0: hosts in this process)
    local_hosts: int = 1  # zenoh, processes == 0: hosts as objects in this process
    remote_hosts: int = 0  # zenoh: hosts to wait for from elsewhere (`swarm host`)
    listen: str | None = None  # zenoh: where this process's router listens
    connect: str | None = None  # zenoh: join an existing router instead
    run_id: str | None = None  # zenoh key-space name (default: random)
    phase_timeout_ms: float = limits.DEFAULT_PHASE_TIMEOUT_S * 1e3
    #: zenoh: how long the world waits for its hosts to join (spawned and remote), seconds
    join_timeout_s: float = limits.DEFAULT_JOIN_TIMEOUT_S
    hop_us: float | None = None  # causal clock's per-hop cost (None: zenoh floor; memory 0)
    agent_cpu_scale: float = 1.0  # agents' CPU time on the causal clock, times this
    key_file: Path | None = None  # zenoh: the run key (read, or written there if missing)
    tls_cert: str | None = None  # zenoh: TLS certificate / key of the listener (PEM files)
    tls_key: str | None = None
    tls_ca: str | None = None  # zenoh: the CA that signed the listener's certificate
    auth_user: str | None = None  # zenoh: user/password authentication of the links
    auth_password_file: Path | None = None
    authenticate: bool = True  # sign frames (False only to measure what the MAC costs)
    standing: bool = True  # honour standing frames (False: call every agent every phase)
    #: emulated seconds after the epoch start by which every agent commits: a number,
    #: "interval" (the epoch interval, the default) or "off" / None (only the round caps)
    decision_deadline_s: float | str | None = "interval"
    #: "instant" (the paper's model: commits take effect at the epoch start) or "world"
    #: (each at the epoch start plus its agent's decision time, messaging part)
    decision_time: str = "instant"
    #: networked runtimes hold each frame this many times its emulated delay (1: real time)
    time_scale: float = limits.DEFAULT_TIME_SCALE

    @property
    def resolved_scenario_seed(self) -> int:
        """The generated instance: ``scenario_seed``, else the run seed."""
        return self.seed if self.scenario_seed is None else self.scenario_seed


#: RunSpec fields that say how a run is carried, not what it is: they never change the
#: schedule, so they stay out of the setting key (they do enter the run key)
CARRIAGE = frozenset({
    "transport", "processes", "local_hosts", "remote_hosts", "listen", "connect", "run_id",
    "phase_timeout_ms", "join_timeout_s", "hop_us", "agent_cpu_scale", "key_file", "tls_cert", "tls_key",
    "tls_ca", "auth_user", "auth_password_file", "authenticate", "time_scale"})
#: carriage that does not enter the run key either: how long the world waits for its hosts
#: at the start changes nothing of a run that starts
_UNKEYED = frozenset({"join_timeout_s"})
#: fields kept out of the result's ``params``: where secrets live, and what the resolved
#: value records in resolved form (the scenario document, parameters, radio)
_UNRECORDED = frozenset({"scenario", "key_file", "tls_cert", "tls_key", "tls_ca",
                         "auth_user", "auth_password_file", "algo_params", "radio"})

def same_as_host() -> frozenset[str]:
    """RunSpec fields that are HostSpec fields by the same name and meaning: copied over."""
    from swarm.runtime.spec import HostSpec

    return frozenset(f.name for f in fields(HostSpec)) & frozenset(f.name for f in fields(RunSpec))


@dataclass(frozen=True)
class ResolvedRun:
    """One run, resolved and validated once (see the module's docstring)."""

    spec: RunSpec  # as asked (its scenario as named: the label of bound and plan tables)
    scenario_name: str
    scenario_json: str  # the document, exactly as ``scenario.json`` holds it
    scenario_digest: str  # SHA-256 of ``scenario_json``
    scenario_seed: int
    scenario_warnings: tuple[str, ...]  # e.g. an imported area that is too large
    setup: WorldSetup
    config: RunConfig
    host: HostSpec  # the algorithm, its validated parameters, the radio, every host setting
    setting_key: str  # what decides the schedule (not how the run is carried)
    run_key: str  # the setting and how it is carried: the same key is the same run

    @property
    def algorithm(self) -> str:
        return self.spec.algorithm

    @property
    def transport(self) -> str:
        return self.spec.transport

    def params_record(self, hop_s: float) -> dict[str, Any]:
        """The result's ``params``: every setting of the run, resolved (the algorithm's
        parameters and the radio as validated), with the per-hop cost the run used."""
        spec = self.spec
        rec = {f.name: getattr(spec, f.name) for f in fields(spec)
               if f.name not in _UNRECORDED and f.name not in ("hop_us", "seed")}
        rec.update(scenario_seed=self.scenario_seed,
                   algorithm=self.host.params.model_dump(mode="json"),
                   radio=self.host.radio.model_dump(mode="json"), hop_s=float(hop_s),
                   scenario_digest=self.scenario_digest,
                   decision_deadline_s=self.host.decision_deadline_s)
        return rec

    def security(self) -> Security | None:
        """The run's key and link security; ``None``: a fresh key, no TLS."""
        from swarm.runtime.security import Security, key_from_file, read_secret_file
        from transport.auth import new_key

        s = self.spec
        links = (s.tls_cert, s.tls_key, s.tls_ca, s.auth_user, s.auth_password_file)
        if s.key_file is None and not any(v is not None for v in links) and s.authenticate:
            return None
        if s.key_file is None and any(v is not None for v in links):
            raise ValueError("TLS and --auth-user options need --key-file too")
        key = key_from_file(s.key_file) if s.key_file is not None else new_key()
        password = (None if s.auth_password_file is None
                    else read_secret_file(s.auth_password_file, "--auth-password-file"))
        return Security(key, tls_cert=s.tls_cert, tls_key=s.tls_key, tls_ca=s.tls_ca,
                        auth_user=s.auth_user, auth_password=password,
                        authenticate=s.authenticate)


def resolve_params(algorithm: str, values: Mapping[str, Any], limit_time: float) -> Params:
    """An algorithm's validated parameters. A reference method with global knowledge that
    takes ``limit_time`` is told the run's LimitTime (agents of local methods are not)."""
    from swarm.agent.algorithm import Knowledge
    from swarm.agent.registry import make_params
    from swarm.algorithms import get_algorithm

    algo = get_algorithm(algorithm)
    given = dict(values)
    if (algo.knowledge == Knowledge.GLOBAL and "limit_time" in algo.params_type.model_fields
            and "limit_time" not in given):
        given["limit_time"] = limit_time
    return make_params(algo, given)


def host_settings(spec: RunSpec) -> dict[str, Any]:
    """The HostSpec settings a RunSpec gives, besides algorithm, parameters and radio."""
    same = {k: getattr(spec, k) for k in same_as_host() - {"algorithm", "radio"}}
    return same | {"phase_timeout_s": spec.phase_timeout_ms / 1000.0,
                   "cpu_scale": spec.agent_cpu_scale,
                   "hop_s": None if spec.hop_us is None else spec.hop_us * 1e-6,
                   "decision_deadline_s": deadline_s(spec.decision_deadline_s, spec.interval)}


#: the values of ``decision_time``
DECISION_TIMES = ("instant", "world")


def deadline_s(value: float | str | None, interval_min: float) -> float | None:
    """The decision deadline in seconds: ``"interval"`` is the epoch interval, ``"off"``
    (or None) none; a number is seconds (ValueError naming the option otherwise)."""
    if value is None or value == "off":
        return None
    if value == "interval":
        return float(interval_min) * 60.0
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"--decision-deadline-s must be a number of seconds, 'interval' or "
                         f"'off', got {value!r:.40}")
    return float(value)


def keys_of(spec: RunSpec, scenario_digest: str, host: HostSpec) -> tuple[str, str]:
    """The setting key (what decides the schedule: the scenario document, the algorithm
    and its resolved parameters, the seed, the radio as resolved, the mission and every
    other field not in :data:`CARRIAGE`) and the run key (the setting and its carriage).
    Floats enter by their exact repr, so 180.0000004 is not 180."""
    rest = {k: v for k, v in dataclasses.asdict(spec).items()
            if k not in ("scenario", "scenario_seed", "algo_params", "radio", "radius")}
    setting = {"scenario": scenario_digest, "params": host.params.model_dump(mode="json"),
               "radio": host.radio.model_dump(mode="json"),
               **{k: v for k, v in rest.items() if k not in CARRIAGE}}
    carriage = {k: v for k, v in rest.items() if k in CARRIAGE and k not in _UNKEYED}
    skey = _digest(setting)
    return skey, _digest({"setting": skey, "carriage": carriage})


def _digest(doc: Any) -> str:
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False,
                      default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def make_runtime(run: ResolvedRun, host: HostSpec | None = None,
                 trace: TraceHook | None = None) -> Runtime:
    """The runtime that executes ``run`` (its transport), with ``host`` in place of the
    resolved host spec where execution refined it (a planned reference row)."""
    spec = run.spec
    host = host or run.host
    ids = [a.id for a in run.setup.agents]
    if spec.transport == "memory":
        if spec.processes or spec.remote_hosts or spec.listen or spec.connect:
            raise ValueError("--processes, --remote-hosts, --listen and --connect need "
                             "--transport zenoh")
        from swarm.runtime.memory import MemoryRuntime

        if trace is not None:
            # a recorded negotiation shows the whole protocol: every agent called in every
            # phase and every link it listens on (the schedule is the same either way)
            host = dataclasses.replace(host, standing=False)
        return MemoryRuntime(host, ids, trace=trace)
    if trace is not None:
        raise ValueError("recording the negotiation needs --transport memory")
    if spec.transport in NETWORKS:
        from swarm.runtime.worldnode import NetRuntime

        return NetRuntime(host, ids, network=spec.transport, processes=spec.processes,
                          local_hosts=spec.local_hosts, remote_hosts=spec.remote_hosts,
                          listen=spec.listen, connect=spec.connect, run_id=spec.run_id,
                          join_timeout_s=spec.join_timeout_s,
                          positions={a.id: (a.x, a.y) for a in run.setup.agents},
                          security=run.security())
    raise ValueError(f"unknown transport {spec.transport!r}; valid: {', '.join(TRANSPORTS)}")
