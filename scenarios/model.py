"""The scenario document: a validated, versioned description of one instance.

A scenario fixes the area, the task and charge points, and every agent with its
start position, speed, radio radius and online window (docs/spec.md §1). Units: km,
minutes, km of flight range for energy, km of range per minute for charging.

Agents carry one integer ``id`` that is unique across kinds; frames, arrays and
results use it. Task and charge point ids are unique within their kind.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from swarm import limits as L
from swarm.infra.atomic_files import atomic_write_text
from swarm.infra.names import shown
from swarm.infra.textfiles import FileFormatError, check_depth, decode, parse_json
from swarm.radio import RadioConfig
from swarm.radio.model import strict_int, strict_number

SCHEMA_VERSION = 1


def _num(**bounds: Any) -> Any:
    return (Field(allow_inf_nan=False, **bounds), BeforeValidator(strict_number))


# every number of the document is finite and bounded (swarm/limits.py, docs/model.md "Limits")
# and typed strictly, so `swarm schema scenario` says exactly what the reader accepts (the
# Field first: its bounds then show in the JSON Schema as minimum / maximum)
Id = Annotated[int, Field(ge=0, le=L.MAX_ID), BeforeValidator(strict_int)]
Km = Annotated[float, *_num(gt=0, le=L.MAX_KM)]
Coord = Annotated[float, *_num(ge=-L.MAX_KM, le=L.MAX_KM)]
Minutes = Annotated[float, *_num(ge=0, le=L.MAX_MINUTES)]
Speed = Annotated[float, *_num(gt=0, le=L.MAX_SPEED_KM_PER_MIN)]
PositiveEnergy = Annotated[float, *_num(gt=0, le=L.MAX_ENERGY_KM)]
Energy = Annotated[float, *_num(ge=0, le=L.MAX_ENERGY_KM)]
Weight = Annotated[float, *_num(gt=0, le=L.MAX_WEIGHT)]


def control_character(text: str) -> str | None:
    """Why ``text`` cannot be a name, if it holds a control character (C0, DEL, C1) or a
    bidirectional override (it reorders what a terminal shows: U+202A-202E, U+2066-2069)."""
    bad = next((c for c in text if ord(c) < 32 or 127 <= ord(c) < 160
                or 0x202A <= ord(c) <= 0x202E or 0x2066 <= ord(c) <= 0x2069), None)
    return None if bad is None else f"must not hold control characters (found U+{ord(bad):04X})"


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a scenario's name (its length, a control character), or None."""
    if not 1 <= len(name) <= L.MAX_NAME_CHARS:
        return f"must be 1 to {L.MAX_NAME_CHARS} characters, not {len(name):,}"
    return control_character(name)


def printable_name(v: Any) -> Any:
    """A name with no control character (:func:`control_character`); its length and type
    are left to the field's own checks."""
    if isinstance(v, str) and (why := control_character(v)) is not None:
        raise ValueError(why)
    return v


Name = Annotated[str, Field(min_length=1, max_length=L.MAX_NAME_CHARS),
                 BeforeValidator(printable_name)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class _AgentBase(_Strict):
    id: Id
    x: Coord
    y: Coord
    speed: Speed = Field(description="km per minute")
    radius: Km = Field(description="radio and sensing range, km")
    uptime: Minutes = Field(description="minute the agent comes online")
    downtime: Minutes = Field(description="minute the agent goes offline")

    @model_validator(mode="after")
    def _window(self) -> _AgentBase:
        if self.downtime <= self.uptime:
            raise ValueError(
                f"downtime ({self.downtime}) must be later than uptime ({self.uptime})"
            )
        return self


class Uav(_AgentBase):
    """A UAV: carries the sensor, needs a worker to fly a task and a vehicle to charge."""

    kind: Literal["uav"] = "uav"
    full_power: PositiveEnergy = Field(description="Fullpower: km of flight when fully charged")
    power: Energy = Field(description="uPow: km of flight left at the start")

    @model_validator(mode="after")
    def _power(self) -> Uav:
        if self.power > self.full_power:
            raise ValueError(
                f"power ({self.power}) must not exceed full_power ({self.full_power})"
            )
        return self


class Worker(_AgentBase):
    """A ground worker who pilots a UAV through a task."""

    kind: Literal["worker"] = "worker"


class Vehicle(_AgentBase):
    """A charging vehicle that recharges UAVs at charge points."""

    kind: Literal["vehicle"] = "vehicle"
    charge_rate: PositiveEnergy = Field(description="V_chargePow: km of range added per minute")


class TaskPoint(_Strict):
    id: Id
    x: Coord
    y: Coord
    cost: PositiveEnergy = Field(description="T_costPow: km of flight the task uses")
    weight: Weight = Field(1.0, description="importance, e.g. shaking intensity")


class ChargePoint(_Strict):
    id: Id
    x: Coord
    y: Coord


class Scenario(_Strict):
    """One instance: area, points and agents. Serialized as JSON."""

    schema_version: Literal[1] = 1
    name: Name
    width: Km = Field(description="area width, km")
    height: Km = Field(description="area height, km")
    uavs: list[Uav]
    workers: list[Worker]
    vehicles: list[Vehicle]
    tasks: list[TaskPoint]
    charges: list[ChargePoint]
    radio: RadioConfig = RadioConfig()
    meta: dict[str, Any] = Field(default_factory=dict, description="provenance, generator")

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        L.check_radio(self.radio)
        seen: dict[int, str] = {}
        groups: tuple[tuple[str, Sequence[_AgentBase]], ...] = (
            ("uavs", self.uavs), ("workers", self.workers), ("vehicles", self.vehicles))
        for group, agents in groups:
            for i, a in enumerate(agents):
                where = f"{group}[{i}]"
                if a.id in seen:
                    raise ValueError(f"{where}.id: {a.id} is already used by {seen[a.id]}")
                seen[a.id] = where
                self._inside(where, a.x, a.y)
        pgroups: tuple[tuple[str, Sequence[TaskPoint | ChargePoint]], ...] = (
            ("tasks", self.tasks), ("charges", self.charges))
        for group, points in pgroups:
            ids: set[int] = set()
            for i, p in enumerate(points):
                if p.id in ids:
                    raise ValueError(f"{group}[{i}].id: {p.id} is used twice")
                ids.add(p.id)
                self._inside(f"{group}[{i}]", p.x, p.y)
        return self

    def _inside(self, where: str, x: float, y: float) -> None:
        if not (0 <= x <= self.width and 0 <= y <= self.height):
            raise ValueError(
                f"{where}: position ({x}, {y}) lies outside the area "
                f"[0, {self.width}] x [0, {self.height}]"
            )

    @property
    def agents(self) -> list[Uav | Worker | Vehicle]:
        """All agents, sorted by id."""
        return sorted([*self.uavs, *self.workers, *self.vehicles], key=lambda a: a.id)

    def with_radius(self, radius: float) -> Scenario:
        """The same scenario with every agent's radius set to ``radius`` km (a run's
        ``--radius`` is applied by the one resolver, ``scenarios.resolve.resolve_run``)."""
        if not 0 < radius <= L.MAX_KM:  # also NaN and infinity
            raise ScenarioError(f"radius must be > 0 km and at most {L.MAX_KM:g} km, got {radius}")
        return self.model_copy(update={
            "uavs": [a.model_copy(update={"radius": radius}) for a in self.uavs],
            "workers": [a.model_copy(update={"radius": radius}) for a in self.workers],
            "vehicles": [a.model_copy(update={"radius": radius}) for a in self.vehicles],
        })

    def summary(self) -> dict[str, Any]:
        """Counts and ranges that ``swarm scenario show`` prints."""
        agents = self.agents

        def span(vals: list[float]) -> str:
            lo, hi = round(min(vals), 6), round(max(vals), 6)
            return f"{lo:g}" if lo == hi else f"[{lo:g}, {hi:g}]"

        return {
            "name": self.name,
            "area_km": f"{self.width:g} x {self.height:g}",
            "tasks": len(self.tasks),
            "charges": len(self.charges),
            "agents (workers, uavs, vehicles)": (
                len(self.workers), len(self.uavs), len(self.vehicles)),
            "online_min": span([a.downtime - a.uptime for a in agents]) if agents else "-",
            "task_cost_km": span([t.cost for t in self.tasks]) if self.tasks else "-",
            "task_weight": span([t.weight for t in self.tasks]) if self.tasks else "-",
            "charge_rate_km_per_min": (
                span([v.charge_rate for v in self.vehicles]) if self.vehicles else "-"),
            "radius_km": span([a.radius for a in agents]) if agents else "-",
            "meta": self.meta,
        }


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names the field and the value."""


def _format_errors(source: str, err: ValidationError) -> str:
    lines = [f"{source}: invalid scenario ({err.error_count()} problem(s))"]
    for e in err.errors():
        loc = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e["loc"]).lstrip(".")
        value = e.get("input")
        got = shown(json.dumps(value)) if isinstance(value, int | float | str | bool) else None
        msg = e["msg"].removeprefix("Value error, ")
        lines.append(f"  {loc or '<document>'}: {msg}" + (f" (got {got})" if got else ""))
    return "\n".join(lines)


def _count_check(data: dict[str, Any], source: str) -> None:
    """Refuse a huge document before pydantic builds it: the counts of its agents, task
    points and charge points against the limits, and the nesting of its free-form ``meta``
    (every other field has a fixed shape)."""
    counts = (("agents", ("uavs", "workers", "vehicles"), L.MAX_AGENTS),
              ("task points", ("tasks",), L.MAX_TASKS),
              ("charge points", ("charges",), L.MAX_CHARGES))
    for what, keys, limit in counts:
        n = sum(len(v) for k in keys if isinstance(v := data.get(k), list))
        if n > limit:
            raise ScenarioError(f"{source}: the scenario has {n:,} {what}; the limit is "
                                f"{limit:,}")
    try:
        check_depth(data.get("meta"), f"{source}: meta")
    except FileFormatError as err:
        raise ScenarioError(str(err)) from None


def parse_scenario(data: Any, source: str = "<scenario>") -> Scenario:
    """Validate a decoded JSON document; raise :class:`ScenarioError` naming what is wrong."""
    if isinstance(data, dict) and data.get("schema_version", SCHEMA_VERSION) != SCHEMA_VERSION:
        raise ScenarioError(
            f"{source}: schema_version {data.get('schema_version')!r} is not supported "
            f"(this build reads version {SCHEMA_VERSION})"
        )
    if isinstance(data, dict):
        _count_check(data, source)
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_errors(source, err)) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; every failure is a :class:`ScenarioError` that
    starts with the file name. The file's size is checked before it is read
    (:data:`swarm.limits.MAX_SCENARIO_BYTES`) and its counts before it is validated."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > L.MAX_SCENARIO_BYTES:
            raise ScenarioError(f"{p}: {size:,} bytes; a scenario file is at most "
                                f"{L.MAX_SCENARIO_BYTES:,} bytes")
        raw = p.read_bytes()
    except OSError as err:
        raise ScenarioError(f"{p}: cannot read scenario file ({err.strerror})") from None
    try:
        data = parse_json(decode(raw, p), p, max_depth=None)
    except FileFormatError as err:
        raise ScenarioError(str(err)) from None
    try:
        return parse_scenario(data, str(p))
    except RecursionError:  # (the nesting is checked: kept for a validator's own recursion)
        raise ScenarioError(f"{p}: JSON nested too deeply to validate") from None


def save_scenario(scenario: Scenario, path: str | Path) -> Path:
    """Write a scenario atomically (a half-written file never appears under ``path``)."""
    return atomic_write_text(Path(path), scenario.model_dump_json(indent=1) + "\n")


def json_schema() -> dict[str, Any]:
    """The JSON Schema of the scenario document."""
    return Scenario.model_json_schema()
