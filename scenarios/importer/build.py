"""From events (and stations) to a :class:`Scenario`: the area, tasks, charges, agents."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from scenarios import defaults
from scenarios.geo import LocalProjection
from scenarios.importer.area import Area, choose_area, in_box
from scenarios.importer.records import FloatArray, Points, Stations
from scenarios.importer.spec import ImportResult, ImportSpec
from scenarios.model import ChargePoint, Scenario, ScenarioError, TaskPoint, Uav, Vehicle, Worker
from swarm.rng import generator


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


@dataclass(frozen=True)
class _Grid:
    """The events inside the area: their indices, positions in the area and cells."""

    idx: np.ndarray
    px: FloatArray
    py: FloatArray
    w: FloatArray
    ix: np.ndarray
    iy: np.ndarray
    nx: int
    ny: int


def _grid(x: FloatArray, y: FloatArray, weights: FloatArray, keep: np.ndarray, area: Area,
          c: float) -> _Grid:
    nx, ny = max(1, math.ceil(area.width / c - 1e-9)), max(1, math.ceil(area.height / c - 1e-9))
    px, py = x - area.x0, y - area.y0
    keep = keep & (px >= 0) & (px < area.width) & (py >= 0) & (py < area.height)
    if not keep.any():
        raise ScenarioError("import: no event lies inside the chosen area")
    idx = np.flatnonzero(keep)
    px, py = px[idx], py[idx]
    ix = np.minimum((px // c).astype(np.int64), nx - 1)
    iy = np.minimum((py // c).astype(np.int64), ny - 1)
    return _Grid(idx, px, py, weights[idx], ix, iy, nx, ny)


def _tasks(g: _Grid, weighted: bool, spec: ImportSpec, area: Area
           ) -> tuple[list[TaskPoint], int]:
    """The ``K`` cells of highest demand as task points; also the occupied-cell count."""
    px, py, wk = g.px, g.py, g.w
    occupied, inv = np.unique(g.iy * g.nx + g.ix, return_inverse=True)
    inv = inv.ravel()
    if not weighted:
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
    if weighted and spec.weight_agg == "max":
        for j in np.lexsort((np.arange(len(wk)), -wk)):  # first strongest event per cell
            strongest.setdefault(int(inv[j]), int(j))
    tasks: list[TaskPoint] = []
    for tid, k in enumerate(top):
        k = int(k)
        if k in strongest:
            tx, ty = float(px[strongest[k]]), float(py[strongest[k]])
        else:
            tx, ty = float(sx[k] / sw[k]), float(sy[k] / sw[k])
        tw = 1.0 if not weighted else float(score[k])
        tasks.append(TaskPoint(id=tid, x=_clamp(tx, area.width), y=_clamp(ty, area.height),
                               cost=spec.task_cost, weight=round(tw, 6)))
    return tasks, len(occupied)


def _charges(g: _Grid, stations: Stations | None, spec: ImportSpec, area: Area,
             proj: LocalProjection, seed: int) -> tuple[list[ChargePoint], dict[str, Any]]:
    """Charge points: the stations in the area with the largest catchment, else depots."""
    px, py, wk = g.px, g.py, g.w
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
        return charges, {
            "rule": "stations inside the area; the ones with the largest demand catchment",
            "stations": len(stations), "inside_area": len(inside), "used": len(charges),
            "station_ids": [stations.ids[int(inside[j])] for j in sorted(int(p) for p in pick)]}
    if spec.charges > 0:
        chosen = _kmeans_depots(px, py, wk, spec.charges, seed)
        charges = [ChargePoint(id=cid, x=float(px[j]), y=float(py[j]))
                   for cid, j in enumerate(chosen)]
        return charges, {"rule": "weighted k-means of the demand, depots snapped to demand events",
                         "used": len(charges)}
    return charges, {"rule": "none requested", "used": 0}


def _agents(g: _Grid, points: Points, spec: ImportSpec, area: Area, seed: int
            ) -> tuple[dict[str, list[Any]], str]:
    """Agents by kind, each starting in the cell (and at the time of day) of a drawn event;
    also the rule their uptimes followed."""
    c = spec.cell_km
    idx, ix, iy = g.idx, g.ix, g.iy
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
    rule = (f"event time of day {t_lo / 60:.2f} h .. {t_hi / 60:.2f} h mapped onto "
            f"[0, {spec.span_min:g} - online]" if tod is not None
            else f"uniform on [0, {spec.span_min:g} - online]")
    return built, rule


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
        keep = in_box(lat, lon, spec.box)
        if not keep.any():
            raise ScenarioError(f"import: no event lies inside the box {spec.box}")
    weights = points.weight if points.weight is not None else np.ones(len(points))
    proj, x, y, area = choose_area(lat, lon, weights, keep, spec)
    g = _grid(x, y, weights, keep, area, spec.cell_km)
    tasks, occupied = _tasks(g, points.weight is not None, spec, area)
    charges, charge_summary = _charges(g, stations, spec, area, proj, seed)
    built, uptime_rule = _agents(g, points, spec, area, seed)

    olat, olon = proj.inverse([area.x0], [area.y0])
    summary: dict[str, Any] = {
        "projection": proj.description,
        "origin_lat_lon": [round(float(olat[0]), 7), round(float(olon[0]), 7)],
        "area_rule": ("window centred on a given point" if spec.window_km and spec.centre else
                      "window holding the most demand" if spec.window_km else
                      "box" if spec.box else "extent of the data"),
        "cell_km": spec.cell_km, "grid_cells": [g.nx, g.ny], "events": len(points),
        "events_in_area": len(g.idx), "events_outside_area": int(len(points) - len(g.idx)),
        "occupied_cells": occupied,
        "tasks": {"requested": spec.tasks, "built": len(tasks),
                  "demand": "count" if points.weight is None else f"{spec.weight_agg} of weight"},
        "charges": {"requested": spec.charges} | charge_summary,
        "agents (workers, uavs, vehicles)": list(spec.agents),
        "online_min": [spec.online_min, spec.online_hi],
        "uptime_rule": uptime_rule,
        "reads": [r.as_dict() for r in points.reports]
        + ([r.as_dict() for r in stations.reports] if stations is not None else []),
    }
    warning = coverage_warning(area.width, area.height, spec)
    if warning:
        summary["warnings"] = [warning]
    scenario = Scenario(
        name=spec.name, width=round(area.width, 9), height=round(area.height, 9),
        uavs=built["uav"], workers=built["worker"], vehicles=built["vehicle"],
        tasks=tasks, charges=charges, meta={**spec.meta, "seed": seed, "import": summary})
    return ImportResult(scenario, summary)


def coverage_warning(width: float, height: float, spec: ImportSpec,
                     limit_time: float = 180.0) -> str | None:
    """A warning when the area is larger than agents could cover in ``limit_time``.

    The fastest agent, a UAV, flies ``UAV_SPEED`` km a minute, and is online at most
    ``min(LimitTime, online)`` minutes: an area whose longer side exceeds that distance
    cannot be crossed by any agent in a run, so most tasks are out of everyone's reach
    (a 584 x 574 km import completes nothing)."""
    minutes = min(limit_time, spec.online_hi)
    reach = defaults.UAV_SPEED * minutes
    if max(width, height) <= reach:
        return None
    return (f"the area is {width:.0f} x {height:.0f} km, but even a UAV flies only "
            f"{reach:.0f} km in its {minutes:g} online minutes: most tasks will be out of "
            f"reach; crop with --bbox or --window, or use coarser cells (--cell-km)")


def _clamp(v: float, hi: float) -> float:
    return min(max(v, 0.0), round(hi, 9))
