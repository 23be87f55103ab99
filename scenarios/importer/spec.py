"""What an import is asked to build (:class:`ImportSpec`) and what it built."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from scenarios import defaults
from scenarios.importer.records import WeightAgg
from scenarios.model import Scenario, ScenarioError, name_problem
from swarm.infra.names import shown


@dataclass(frozen=True)
class ImportSpec:
    """How to turn events into a scenario. Sizes are targets: the data may allow fewer.

    ``agents`` is (workers, UAVs, vehicles) as in Table 1. ``box`` is
    ``(lat_min, lon_min, lat_max, lon_max)``. ``window_km`` is ``(W, H)``: the
    area is that window, centred on ``centre`` (lat, lon) if given, else placed
    (on the cell grid) where it holds the most demand; if the data fit in it,
    it is centred on the data's extent. ``crs`` names a projected CRS to use
    instead of the local transverse Mercator; its grid is then aligned to
    multiples of ``cell_km`` (useful when the data are cells of that CRS).
    """

    name: str = "imported"
    cell_km: float = 1.0
    tasks: int = 80
    charges: int = 20
    agents: tuple[int, int, int] = (50, 30, 20)
    online_min: float = 60.0
    online_max: float | None = None
    box: tuple[float, float, float, float] | None = None
    window_km: tuple[float, float] | None = None
    centre: tuple[float, float] | None = None
    crs: str | None = None
    weight_agg: WeightAgg = "sum"
    task_cost: float = 3.0
    charge_rate: float = 10.0
    span_min: float = defaults.SPAN_MIN
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ScenarioError(f"import: {what}")

        why = name_problem(self.name)
        need(why is None, f"the name {shown(repr(self.name))} {why} (give one with --name)")
        need(self.cell_km > 0 and math.isfinite(self.cell_km), f"cell_km must be > 0, got {self.cell_km}")
        need(self.tasks >= 1, f"tasks must be >= 1, got {self.tasks}")
        need(self.charges >= 0, f"charges must be >= 0, got {self.charges}")
        need(len(self.agents) == 3 and all(a >= 0 for a in self.agents),
             f"agents must be three counts >= 0 (workers, uavs, vehicles), got {self.agents}")
        hi = self.online_hi
        need(0 < self.online_min <= hi < self.span_min,
             f"online times must satisfy 0 < online_min ({self.online_min}) <= online_max ({hi}) "
             f"< span ({self.span_min})")
        need(self.task_cost > 0 and self.charge_rate > 0,
             f"task_cost and charge_rate must be > 0, got {self.task_cost}, {self.charge_rate}")
        need(self.weight_agg in ("sum", "max", "mean"),
             f"weight_agg must be sum, max or mean, got {self.weight_agg!r}")
        if self.box is not None:
            s, w, n, e = self.box
            # lon_min > lon_max is a box across the antimeridian (e.g. 170 .. -170)
            need(-90 <= s < n <= 90 and -180 <= w <= 180 and -180 <= e <= 180 and w != e,
                 f"box must be lat_min,lon_min,lat_max,lon_max with lat_min < lat_max, "
                 f"got {self.box}")
        if self.window_km is not None:
            need(len(self.window_km) == 2 and all(v > 0 for v in self.window_km),
                 f"window_km must be two sizes > 0, got {self.window_km}")
            need(self.box is None, "give a box or a window, not both")
        if self.centre is not None:
            need(-90 < self.centre[0] < 90 and -180 <= self.centre[1] <= 180,
                 f"centre must be a lat,lon, got {self.centre}")

    @property
    def online_hi(self) -> float:
        return self.online_min if self.online_max is None else self.online_max


@dataclass(frozen=True)
class ImportResult:
    """The scenario and what the import did (also stored in ``scenario.meta['import']``)."""

    scenario: Scenario
    summary: dict[str, Any]
