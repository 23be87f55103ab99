"""From events (and stations) to a :class:`Scenario`: the area, tasks, charges, agents."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scenarios import defaults
from scenarios.geo import LocalProjection
from scenarios.importer.records import FloatArray, Points, Stations, WeightAgg
from scenarios.model import ChargePoint, Scenario, ScenarioError, TaskPoint, Uav, Vehicle, Worker
from swarm.rng import generator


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
            need(-90 <= s < n <= 90 and -180 <= w < e <= 180,
                 f"box must be lat_min,lon_min,lat_max,lon_max with min < max, got {self.box}")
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


@dataclass(frozen=True)
class _Area:
    x0: float
    y0: float
    width: float
    height: float


def _choose_window(x: FloatArray, y: FloatArray, w: FloatArray, spec: ImportSpec,
                   proj: LocalProjection) -> _Area:
    ww, wh = spec.window_km  # type: ignore[misc]
    c = spec.cell_km
    if spec.centre is not None:
        cx, cy = proj.forward([spec.centre[0]], [spec.centre[1]])
        x0, y0 = float(cx[0]) - ww / 2, float(cy[0]) - wh / 2
        if spec.crs is not None:
            x0, y0 = math.floor(x0 / c) * c, math.floor(y0 / c) * c
        return _Area(x0, y0, ww, wh)

    def offsets(v: FloatArray, size: float) -> FloatArray:
        lo, hi = float(v.min()), float(v.max())
        if hi - lo <= size:  # the data fit: centre the window on them
            return np.array([(lo + hi) / 2 - size / 2])
        # windows may stick out past the extent: a cluster at the data's edge can then
        # still sit in the middle of its window
        base = lo - size
        if spec.crs is not None:
            base = math.floor(base / c) * c
        n = math.ceil((hi - base) / c) + 1
        return (base + c * np.arange(max(n, 1))).astype(np.float64)

    ox, oy = offsets(x, ww), offsets(y, wh)
    if len(ox) * len(oy) == 1:
        return _Area(float(ox[0]), float(oy[0]), ww, wh)
    # demand in every window: prefix sums over a fine grid would be exact only on
    # grid-aligned data, so count directly; the candidate count is small (extent / cell).
    xs = np.sort(x)
    order = np.argsort(x, kind="stable")
    ys, ws = y[order], w[order]
    best, ties = -1.0, [(float(ox[0]), float(oy[0]))]
    eps = 1e-9
    for a in ox:
        lo_i, hi_i = np.searchsorted(xs, [a, a + ww], side="left")
        yy, wwts = ys[lo_i:hi_i], ws[lo_i:hi_i]
        if len(yy) == 0:
            continue
        yo = np.argsort(yy, kind="stable")
        ysorted, csum = yy[yo], np.concatenate([[0.0], np.cumsum(wwts[yo])])
        lo_j = np.searchsorted(ysorted, oy, side="left")
        hi_j = np.searchsorted(ysorted, oy + wh, side="left")
        tot = csum[hi_j] - csum[lo_j]
        m = float(tot.max())
        if m > best + eps:
            best, ties = m, []
        if m >= best - eps:
            ties += [(float(a), float(oy[j])) for j in np.flatnonzero(tot >= m - eps)]
    # several placements hold the same demand (a compact cluster fits in many): take the
    # middle one, so the cluster sits in the middle of the area rather than at its edge
    tx = np.array([t[0] for t in ties])
    ty = np.array([t[1] for t in ties])
    k = int(np.argmin((tx - tx.mean()) ** 2 + (ty - ty.mean()) ** 2))
    best_xy = ties[k]
    return _Area(best_xy[0], best_xy[1], ww, wh)


def _kmeans_depots(px: FloatArray, py: FloatArray, w: FloatArray, k: int, seed: int) -> list[int]:
    """Indices of ``k`` demand events acting as depots: weighted k-means, snapped to events."""
    pts = np.column_stack([px, py])
    uniq, inv = np.unique(pts, axis=0, return_inverse=True)
    uw = np.bincount(inv.ravel(), weights=w, minlength=len(uniq))
    k = min(k, len(uniq))
    rng = generator(seed, "import-charges", k)
    # k-means++ seeding on the distinct positions, weighted by demand
    centres = [uniq[int(rng.choice(len(uniq), p=uw / uw.sum()))]]
    d2 = ((uniq - centres[0]) ** 2).sum(axis=1)
    for _ in range(1, k):
        p = uw * d2
        if p.sum() <= 0:
            break
        centres.append(uniq[int(rng.choice(len(uniq), p=p / p.sum()))])
        d2 = np.minimum(d2, ((uniq - centres[-1]) ** 2).sum(axis=1))
    cen = np.array(centres)
    for _ in range(30):  # Lloyd iterations; converges in a handful on these sizes
        lab = np.argmin(((uniq[:, None, :] - cen[None, :, :]) ** 2).sum(axis=2), axis=1)
        new = cen.copy()
        for j in range(len(cen)):
            m = lab == j
            if m.any():
                new[j] = (uniq[m] * uw[m, None]).sum(axis=0) / uw[m].sum()
        if np.allclose(new, cen):
            break
        cen = new
    chosen: list[int] = []
    for c in cen:  # snap each depot to the nearest distinct demand position not taken yet
        d = ((uniq - c) ** 2).sum(axis=1)
        d[chosen] = np.inf
        chosen.append(int(np.argmin(d)))
    first_event = {int(u): int(i) for i, u in reversed(list(enumerate(inv.ravel())))}
    return [first_event[u] for u in chosen]


def build_scenario(points: Points, stations: Stations | None, spec: ImportSpec,
                   seed: int = 0) -> ImportResult:
    """Turn demand events (and stations) into a :class:`Scenario` following ``spec``."""
    if seed < 0:
        raise ScenarioError(f"import: seed must be >= 0, got {seed}")
    if len(points) == 0:
        raise ScenarioError("import: no demand events")
    lat, lon = points.lat, points.lon
    keep = np.ones(len(points), dtype=bool)
    if spec.box is not None:
        s, w_, n, e = spec.box
        keep = (lat >= s) & (lat <= n) & (lon >= w_) & (lon <= e)
        if not keep.any():
            raise ScenarioError(f"import: no event lies inside the box {spec.box}")
    if spec.crs is not None:
        proj = LocalProjection.from_crs(spec.crs)
    else:
        if spec.centre is not None:
            lat0, lon0 = spec.centre
        elif spec.box is not None:
            lat0, lon0 = (spec.box[0] + spec.box[2]) / 2, (spec.box[1] + spec.box[3]) / 2
        else:
            lat0 = (float(lat.min()) + float(lat.max())) / 2
            lon0 = (float(lon.min()) + float(lon.max())) / 2
        proj = LocalProjection.centred(lat0, lon0)
    x, y = proj.forward(lat, lon)
    weights = points.weight if points.weight is not None else np.ones(len(points))
    c = spec.cell_km

    if spec.window_km is not None:
        area = _choose_window(x[keep], y[keep], weights[keep], spec, proj)
        if spec.centre is None and spec.crs is None:
            # re-centre the projection on the chosen window: the data's extent may be far
            # larger than the window, and the projection is exact near its centre
            clat, clon = proj.inverse([area.x0 + area.width / 2], [area.y0 + area.height / 2])
            proj = LocalProjection.centred(float(clat[0]), float(clon[0]))
            x, y = proj.forward(lat, lon)
            area = _Area(-area.width / 2, -area.height / 2, area.width, area.height)
    elif spec.box is not None:
        s, w_, n, e = spec.box
        blat = np.array([s, s, n, n, s, n, (s + n) / 2, (s + n) / 2])
        blon = np.array([w_, e, w_, e, (w_ + e) / 2, (w_ + e) / 2, w_, e])
        bx, by = proj.forward(blat, blon)
        area = _Area(float(bx.min()), float(by.min()), float(bx.max() - bx.min()),
                     float(by.max() - by.min()))
    else:
        kx, ky = x[keep], y[keep]
        x0, y0 = float(kx.min()), float(ky.min())
        if spec.crs is not None:
            x0, y0 = math.floor(x0 / c) * c, math.floor(y0 / c) * c
        # floor(+1) so that the event at the far edge still has a cell of its own
        area = _Area(x0, y0, (math.floor((float(kx.max()) - x0) / c) + 1) * c,
                     (math.floor((float(ky.max()) - y0) / c) + 1) * c)
    nx, ny = max(1, math.ceil(area.width / c - 1e-9)), max(1, math.ceil(area.height / c - 1e-9))
    px, py = x - area.x0, y - area.y0
    keep &= (px >= 0) & (px < area.width) & (py >= 0) & (py < area.height)
    if not keep.any():
        raise ScenarioError("import: no event lies inside the chosen area")
    idx = np.flatnonzero(keep)
    px, py, wk = px[idx], py[idx], weights[idx]
    ix = np.minimum((px // c).astype(np.int64), nx - 1)
    iy = np.minimum((py // c).astype(np.int64), ny - 1)
    cell = iy * nx + ix

    # --- tasks: the K cells of highest demand
    occupied, inv = np.unique(cell, return_inverse=True)
    inv = inv.ravel()
    if points.weight is None:
        score = np.bincount(inv, minlength=len(occupied)).astype(float)
    elif spec.weight_agg == "sum":
        score = np.bincount(inv, weights=wk, minlength=len(occupied))
    elif spec.weight_agg == "mean":
        score = (np.bincount(inv, weights=wk, minlength=len(occupied))
                 / np.bincount(inv, minlength=len(occupied)))
    else:
        score = np.full(len(occupied), -np.inf)
        np.maximum.at(score, inv, wk)
    order = np.lexsort((occupied, -score))  # highest demand first; ties: lower cell index
    top = order[: spec.tasks]
    sx = np.bincount(inv, weights=wk * px, minlength=len(occupied))
    sy = np.bincount(inv, weights=wk * py, minlength=len(occupied))
    sw = np.bincount(inv, weights=wk, minlength=len(occupied))
    strongest: dict[int, int] = {}
    if points.weight is not None and spec.weight_agg == "max":
        for j in np.lexsort((np.arange(len(wk)), -wk)):  # first strongest event per cell
            strongest.setdefault(int(inv[j]), int(j))
    tasks: list[TaskPoint] = []
    for tid, k in enumerate(top):
        k = int(k)
        if k in strongest:
            tx, ty = float(px[strongest[k]]), float(py[strongest[k]])
        else:
            tx, ty = float(sx[k] / sw[k]), float(sy[k] / sw[k])
        tw = 1.0 if points.weight is None else float(score[k])
        tasks.append(TaskPoint(id=tid, x=_clamp(tx, area.width), y=_clamp(ty, area.height),
                               cost=spec.task_cost, weight=round(tw, 6)))

    # --- charge points
    charge_summary: dict[str, Any]
    charges: list[ChargePoint] = []
    if stations is not None and len(stations):
        sxk, syk = proj.forward(stations.lat, stations.lon)
        sxk, syk = sxk - area.x0, syk - area.y0
        inside = np.flatnonzero((sxk >= 0) & (sxk <= area.width) & (syk >= 0) & (syk <= area.height))
        if len(inside) == 0:
            olat, olon = proj.inverse([area.x0], [area.y0])
            raise ScenarioError(
                f"import: none of the {len(stations)} stations lies inside the area "
                f"({area.width:g} x {area.height:g} km north-east of {float(olat[0]):.5f}, "
                f"{float(olon[0]):.5f}); are the stations and the events in the same place?")
        catch = np.zeros(len(inside))
        for a in range(0, len(px), 8192):  # chunks keep the distance matrix small
            d = ((px[a:a + 8192, None] - sxk[None, inside]) ** 2
                 + (py[a:a + 8192, None] - syk[None, inside]) ** 2)
            catch += np.bincount(np.argmin(d, axis=1), weights=wk[a:a + 8192], minlength=len(inside))
        pick = np.lexsort((np.arange(len(inside)), -catch))[: spec.charges]
        for cid, j in enumerate(sorted(int(p) for p in pick)):
            s_ = int(inside[j])
            charges.append(ChargePoint(id=cid, x=_clamp(float(sxk[s_]), area.width),
                                       y=_clamp(float(syk[s_]), area.height)))
        charge_summary = {
            "rule": "stations inside the area; the ones with the largest demand catchment",
            "stations": len(stations), "inside_area": len(inside), "used": len(charges),
            "station_ids": [stations.ids[int(inside[j])] for j in sorted(int(p) for p in pick)]}
    elif spec.charges > 0:
        chosen = _kmeans_depots(px, py, wk, spec.charges, seed)
        charges = [ChargePoint(id=cid, x=float(px[j]), y=float(py[j]))
                   for cid, j in enumerate(chosen)]
        charge_summary = {"rule": "weighted k-means of the demand, depots snapped to demand events",
                          "used": len(charges)}
    else:
        charge_summary = {"rule": "none requested", "used": 0}

    # --- agents: start cell and time of day from one drawn event each
    pres = points.presence[idx] if points.presence is not None else np.ones(len(idx))
    if not (pres > 0).any():
        raise ScenarioError("import: every presence weight inside the area is zero")
    prob = pres / pres.sum()
    tod = points.minute_of_day[idx] if points.minute_of_day is not None else None
    t_lo = float(tod.min()) if tod is not None else 0.0
    t_hi = float(tod.max()) if tod is not None else 0.0
    n_workers, n_uavs, n_vehicles = spec.agents
    counts = {"uav": n_uavs, "worker": n_workers, "vehicle": n_vehicles}
    kinds_order = ("uav", "worker", "vehicle")  # ids in this order, as scenarios.generate does
    built: dict[str, list[Any]] = {k: [] for k in kinds_order}
    next_id = 0
    for ki, kind in enumerate(kinds_order):
        n = counts[kind]
        rng = generator(seed, "import-agents", ki)
        ev = rng.choice(len(idx), size=n, p=prob)
        jx, jy = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
        online = rng.uniform(spec.online_min, spec.online_hi, n)
        free = rng.uniform(0, 1, n)
        for a in range(n):
            e = int(ev[a])
            ax = _clamp((int(ix[e]) + float(jx[a])) * c, area.width)
            ay = _clamp((int(iy[e]) + float(jy[a])) * c, area.height)
            on = float(online[a])
            if tod is not None:
                frac = (float(tod[e]) - t_lo) / (t_hi - t_lo) if t_hi > t_lo else 0.5
            else:
                frac = float(free[a])
            up = frac * (spec.span_min - on)
            common = {"id": next_id, "x": ax, "y": ay, "radius": defaults.RADIUS,
                      "uptime": up, "downtime": up + on}
            if kind == "uav":
                built[kind].append(Uav(**common, speed=defaults.UAV_SPEED,
                                       full_power=defaults.FULL_POWER, power=defaults.FULL_POWER))
            elif kind == "worker":
                built[kind].append(Worker(**common, speed=defaults.WORKER_SPEED))
            else:
                built[kind].append(Vehicle(**common, speed=defaults.VEHICLE_SPEED,
                                           charge_rate=spec.charge_rate))
            next_id += 1

    olat, olon = proj.inverse([area.x0], [area.y0])
    summary: dict[str, Any] = {
        "projection": proj.description,
        "origin_lat_lon": [round(float(olat[0]), 7), round(float(olon[0]), 7)],
        "area_rule": ("window centred on a given point" if spec.window_km and spec.centre else
                      "window holding the most demand" if spec.window_km else
                      "box" if spec.box else "extent of the data"),
        "cell_km": c, "grid_cells": [nx, ny], "events": len(points),
        "events_in_area": len(idx), "events_outside_area": int(len(points) - len(idx)),
        "occupied_cells": len(occupied),
        "tasks": {"requested": spec.tasks, "built": len(tasks),
                  "demand": "count" if points.weight is None else f"{spec.weight_agg} of weight"},
        "charges": {"requested": spec.charges} | charge_summary,
        "agents (workers, uavs, vehicles)": list(spec.agents),
        "online_min": [spec.online_min, spec.online_hi],
        "uptime_rule": (f"event time of day {t_lo / 60:.2f} h .. {t_hi / 60:.2f} h mapped onto "
                        f"[0, {spec.span_min:g} - online]" if tod is not None
                        else f"uniform on [0, {spec.span_min:g} - online]"),
        "reads": [r.as_dict() for r in points.reports]
        + ([r.as_dict() for r in stations.reports] if stations is not None else []),
    }
    scenario = Scenario(
        name=spec.name, width=round(area.width, 9), height=round(area.height, 9),
        uavs=built["uav"], workers=built["worker"], vehicles=built["vehicle"],
        tasks=tasks, charges=charges, meta={**spec.meta, "seed": seed, "import": summary})
    return ImportResult(scenario, summary)


def _clamp(v: float, hi: float) -> float:
    return min(max(v, 0.0), round(hi, 9))
