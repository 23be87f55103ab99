"""The scenario's area: the projection to km, and which part of the plane becomes the
``W x H`` area (a box, a window holding the most demand, or the data's extent).

Longitudes across the antimeridian are handled: the projection is centred on the
data's circular middle (so events at 179.9 and -179.9 are 21 km apart, not 40,000),
and a box whose ``lon_min`` is larger than its ``lon_max`` runs across 180°.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenarios.geo import LocalProjection
from scenarios.importer.records import FloatArray
from scenarios.importer.spec import ImportSpec
from scenarios.model import ScenarioError


@dataclass(frozen=True)
class Area:
    x0: float
    y0: float
    width: float
    height: float


def choose_window(x: FloatArray, y: FloatArray, w: FloatArray, spec: ImportSpec,
                   proj: LocalProjection) -> Area:
    ww, wh = spec.window_km  # type: ignore[misc]
    c = spec.cell_km
    if spec.centre is not None:
        cx, cy = proj.forward([spec.centre[0]], [spec.centre[1]])
        x0, y0 = float(cx[0]) - ww / 2, float(cy[0]) - wh / 2
        if spec.crs is not None:
            x0, y0 = math.floor(x0 / c) * c, math.floor(y0 / c) * c
        return Area(x0, y0, ww, wh)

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
        return Area(float(ox[0]), float(oy[0]), ww, wh)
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
    return Area(best_xy[0], best_xy[1], ww, wh)



def lon_span(lon: FloatArray) -> tuple[float, float]:
    """The data's ``(west, east)`` longitudes along the shorter way round: ``west > east``
    when the data straddle the antimeridian (events on both sides of 180°)."""
    lo, hi = float(lon.min()), float(lon.max())
    shifted = np.where(lon < 0, lon + 360.0, lon)
    slo, shi = float(shifted.min()), float(shifted.max())
    if shi - slo < hi - lo - 1e-9:  # across 180° the data are more compact
        return slo if slo <= 180 else slo - 360, shi - 360 if shi > 180 else shi
    return lo, hi


def _mid_lon(west: float, east: float) -> float:
    if west <= east:
        return (west + east) / 2
    mid = (west + east + 360.0) / 2
    return mid - 360.0 if mid > 180 else mid


def in_box(lat: FloatArray, lon: FloatArray, box: tuple[float, float, float, float]
           ) -> np.ndarray:
    """Events inside ``(lat_min, lon_min, lat_max, lon_max)`` (across 180° if lon_min > lon_max)."""
    s, w, n, e = box
    lat_ok = (lat >= s) & (lat <= n)
    return lat_ok & ((lon >= w) & (lon <= e) if w <= e else (lon >= w) | (lon <= e))


def projection(lat: FloatArray, lon: FloatArray, spec: ImportSpec) -> LocalProjection:
    """The named CRS, else a transverse Mercator centred on the centre, box or data."""
    if spec.crs is not None:
        return LocalProjection.from_crs(spec.crs)
    if spec.centre is not None:
        lat0, lon0 = spec.centre
    elif spec.box is not None:
        lat0, lon0 = (spec.box[0] + spec.box[2]) / 2, _mid_lon(spec.box[1], spec.box[3])
    else:
        lat0 = (float(lat.min()) + float(lat.max())) / 2
        lon0 = _mid_lon(*lon_span(lon))
    return LocalProjection.centred(lat0, lon0)


def choose_area(lat: FloatArray, lon: FloatArray, weights: FloatArray, keep: np.ndarray,
                spec: ImportSpec) -> tuple[LocalProjection, FloatArray, FloatArray, Area]:
    """Projection, projected events (km) and the area, following ``spec``."""
    proj = projection(lat, lon, spec)
    x, y = proj.forward(lat, lon)
    c = spec.cell_km
    if spec.window_km is not None:
        area = choose_window(x[keep], y[keep], weights[keep], spec, proj)
        if spec.centre is None and spec.crs is None:
            # re-centre the projection on the chosen window: the data's extent may be far
            # larger than the window, and the projection is exact near its centre
            clat, clon = proj.inverse([area.x0 + area.width / 2], [area.y0 + area.height / 2])
            proj = LocalProjection.centred(float(clat[0]), float(clon[0]))
            x, y = proj.forward(lat, lon)
            area = Area(-area.width / 2, -area.height / 2, area.width, area.height)
    elif spec.box is not None:
        s, w_, n, e = spec.box
        mid = _mid_lon(w_, e)
        blat = np.array([s, s, n, n, s, n, (s + n) / 2, (s + n) / 2])
        blon = np.array([w_, e, w_, e, mid, mid, w_, e])
        bx, by = proj.forward(blat, blon)
        area = Area(float(bx.min()), float(by.min()), float(bx.max() - bx.min()),
                    float(by.max() - by.min()))
    else:
        kx, ky = x[keep], y[keep]
        x0, y0 = float(kx.min()), float(ky.min())
        if spec.crs is not None:
            x0, y0 = math.floor(x0 / c) * c, math.floor(y0 / c) * c
        # floor(+1) so that the event at the far edge still has a cell of its own
        area = Area(x0, y0, (math.floor((float(kx.max()) - x0) / c) + 1) * c,
                    (math.floor((float(ky.max()) - y0) / c) + 1) * c)
    if not (math.isfinite(area.width) and math.isfinite(area.height)):
        raise ScenarioError("import: the area could not be projected (check the coordinates "
                            "and --crs)")
    return proj, x, y, area
