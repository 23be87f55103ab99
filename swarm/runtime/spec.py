"""What a host runs: one frozen, validated value from the CLI and the API to the agent host.

A :class:`HostSpec` holds everything an :class:`~swarm.runtime.host.AgentHost` needs
besides its agents: the algorithm and its validated parameters, the seed, the radio,
the cell size, the phase cap and timeout, the CPU scale of the causal clock, the per-hop
cost, whether standing frames are honoured, the decision deadline and the time scale of
the emulated delays. It is built once (:meth:`HostSpec.of`
validates the algorithm's parameters; the constructor checks every number against
:mod:`swarm.limits`) and travels unchanged: the memory runtime hands it to its host, a
networked world sends its one wire form (:meth:`to_wire`, decoded and validated by
:meth:`from_wire` on the host's side) to every host with that host's agent ids.

Adding a host parameter: a field here (its default and bound beside it), a
:class:`~tools.runs.single.RunSpec` field of the same name (copied over by name) and its CLI
option; the host reads ``spec.<name>``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, fields, replace
from typing import Any

from swarm import limits
from swarm.agent.algorithm import Algorithm, Knowledge, Params
from swarm.radio import RadioConfig


def cell_km_of(agents: Iterable[Any]) -> float:
    """The radio cell size of a run: its largest radius (1 km with no agents), so that a
    receiver hears every sender in range from its own cell and the eight around it. The one
    place this default is written (the runner, the bound, the conformance kit and the
    tests call it)."""
    return max((float(a.radius) for a in agents), default=1.0)


@dataclass(frozen=True)
class HostSpec:
    """One run's host settings (every host of the run gets the same)."""

    algorithm: type[Algorithm]  # on the wire: its registered name
    params: Params  # validated against ``algorithm.params_type``
    seed: int = 0
    radio: RadioConfig = field(default_factory=RadioConfig)
    cell_km: float = 1.0  # radio cell size: the largest radius
    max_phases: int = limits.DEFAULT_MAX_PHASES  # phase cap per epoch
    phase_timeout_s: float = limits.DEFAULT_PHASE_TIMEOUT_S  # networked hosts only
    cpu_scale: float = 1.0  # an agent's CPU time counts this many times on the causal clock
    hop_s: float | None = None  # per-hop cost of the causal clock (None: the runtime's floor)
    standing: bool = True  # honour Step.standing (False: call every agent every phase)
    #: emulated seconds after the epoch start by which every agent commits (on the
    #: messaging part of its causal clock; None: no deadline, only the round caps)
    decision_deadline_s: float | None = None
    #: networked hosts hold each frame this many times its emulated delay (1: real time)
    time_scale: float = limits.DEFAULT_TIME_SCALE

    def __post_init__(self) -> None:
        a = self.algorithm
        if not (isinstance(a, type) and issubclass(a, Algorithm)):
            raise ValueError(f"host spec: algorithm must be an Algorithm class, got {a!r:.60}")
        if not isinstance(self.params, a.params_type):
            raise ValueError(f"host spec: params of {a.name!r} must be a "
                             f"{a.params_type.__name__}, got {type(self.params).__name__}")
        limits.check_id("host spec: seed", self.seed)
        if not isinstance(self.radio, RadioConfig):
            raise ValueError("host spec: radio must be a RadioConfig")
        limits.check_radio(self.radio, "radio")
        if not (self.cell_km > 0 and math.isfinite(self.cell_km)):
            raise ValueError(f"host spec: cell_km must be a positive number, got {self.cell_km}")
        limits.check_finite("host spec: cell_km", self.cell_km, 0.0, limits.MAX_KM)
        if type(self.max_phases) is not int or not 1 <= self.max_phases <= limits.MAX_PHASES:
            raise ValueError(f"--max-phases {self.max_phases} is outside "
                             f"[1, {limits.MAX_PHASES}]")
        limits.check_finite("--phase-timeout-ms", self.phase_timeout_s * 1e3, 1e-3,
                            limits.MAX_PHASE_TIMEOUT_S * 1e3)
        if not (0 <= self.cpu_scale < limits.MAX_CPU_SCALE):
            raise ValueError(f"--agent-cpu-scale must be in [0, {limits.MAX_CPU_SCALE:g}), "
                             f"got {self.cpu_scale}")
        if self.hop_s is not None and not (0 <= self.hop_s < limits.MAX_HOP_S):
            raise ValueError(f"--hop-us must be in [0, {limits.MAX_HOP_S * 1e6:g}), got "
                             f"{self.hop_s * 1e6:g}")
        if type(self.standing) is not bool:
            raise ValueError(f"host spec: standing must be a boolean, got {self.standing!r:.40}")
        d = self.decision_deadline_s
        if d is not None and (type(d) not in (int, float) or not 0 < d <= limits.MAX_DEADLINE_S):
            raise ValueError(f"--decision-deadline-s must be in (0, {limits.MAX_DEADLINE_S:g}] "
                             f"seconds or off, got {d!r:.40}")
        t = self.time_scale
        if type(t) not in (int, float) or not 0 <= t <= limits.MAX_TIME_SCALE:
            raise ValueError(f"--time-scale must be in [0, {limits.MAX_TIME_SCALE:g}], got "
                             f"{t!r:.40}")

    @classmethod
    def of(cls, algorithm: str | type[Algorithm], params: Params | dict[str, Any] | None = None,
           seed: int = 0, **settings: Any) -> HostSpec:
        """A spec from an algorithm name (or class) and its parameters as a dict: the one
        place they are validated (an unknown name or parameter is an error naming the
        valid ones)."""
        from swarm.agent.registry import make_params
        from swarm.algorithms import get_algorithm

        algo = get_algorithm(algorithm) if isinstance(algorithm, str) else algorithm
        p = params if isinstance(params, Params) else make_params(algo, dict(params or {}))
        return cls(algo, p, seed, **settings)

    @property
    def global_knowledge(self) -> bool:
        """Whether every agent hears every frame (reference methods)."""
        return self.algorithm.knowledge == Knowledge.GLOBAL

    @property
    def hop(self) -> float:
        """The per-hop cost, 0 where the runtime measured none."""
        return self.hop_s or 0.0

    def with_hop(self, hop_s: float) -> HostSpec:
        return replace(self, hop_s=hop_s)

    # ------------------------------------------------------------------ wire
    def to_wire(self) -> dict[str, Any]:
        """Plain data (msgpack / JSON): the algorithm by its registered name."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = (v.name if f.name == "algorithm" else
                           v.model_dump(mode="json") if f.name in ("params", "radio") else v)
        return out

    @classmethod
    def from_wire(cls, d: Any) -> HostSpec:
        """The spec of :meth:`to_wire`'s data; raises ValueError (or the registry's
        AlgorithmError, a ValueError) naming what is wrong."""
        if not isinstance(d, dict) or not isinstance(d.get("algorithm"), str):
            raise ValueError("not a map with an algorithm name")
        names = {f.name for f in fields(cls)}
        if set(d) != names:
            missing, extra = sorted(names - set(d)), sorted(set(d) - names)
            raise ValueError(f"host spec fields: missing {missing}, unknown {extra[:5]}")
        if not isinstance(d["params"], dict) or not isinstance(d["radio"], dict):
            raise ValueError("params and radio must be maps")
        for k in ("cell_km", "phase_timeout_s", "cpu_scale", "time_scale"):
            if type(d[k]) not in (int, float):
                raise ValueError(f"{k} must be a number")
        for k in ("hop_s", "decision_deadline_s"):
            if d[k] is not None and type(d[k]) not in (int, float):
                raise ValueError(f"{k} must be a number or nil")
        rest = {k: d[k] for k in names - {"algorithm", "params", "radio"}}
        for k in ("cell_km", "phase_timeout_s", "cpu_scale", "time_scale"):
            rest[k] = float(rest[k])
        return cls.of(d["algorithm"], d["params"], radio=RadioConfig.model_validate(d["radio"]),
                      **rest)
