"""GeoJSON demand: Point / MultiPoint features, and Polygon / MultiPolygon centroids.

A FeatureCollection (or a single Feature or bare geometry) whose features are
events. ``weight`` names a property holding a positive number (e.g. a count or
a damage grade); ``time`` a property holding a time (as :func:`minute_of_day`
reads it). A polygon's event sits at its area centroid, computed on a local
equirectangular plane (exact enough for the building- or block-sized polygons
such files hold). Features that cannot be used are reported by their index.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.importer.columns import short
from scenarios.importer.records import BadRow, Points, ReadReport, nothing_usable
from scenarios.importer.values import _number, minute_of_day, parse_lat_lon
from scenarios.model import ScenarioError


def _ring_centroid(ring: list[Any]) -> tuple[float, float, float]:
    """Signed area and centroid ``(area, lon, lat)`` of one linear ring (lon/lat pairs)."""
    pts = [(float(p[0]), float(p[1])) for p in ring]
    if len(pts) < 3:
        raise ValueError("a polygon ring has fewer than 3 positions")
    lon0, lat0 = pts[0]
    k = math.cos(math.radians(lat0))
    xy = [((lo - lon0) * k, la - lat0) for lo, la in pts]
    a = cx = cy = 0.0
    for (x1, y1), (x2, y2) in zip(xy, xy[1:] + xy[:1], strict=True):
        cross = x1 * y2 - x2 * y1
        a += cross
        cx += (x1 + x2) * cross
        cy += (y1 + y2) * cross
    a /= 2.0
    if abs(a) < 1e-18:  # degenerate: the mean of its positions
        mx = sum(x for x, _ in xy) / len(xy)
        my = sum(y for _, y in xy) / len(xy)
        return 0.0, lon0 + mx / k, lat0 + my
    return a, lon0 + cx / (6.0 * a) / k, lat0 + cy / (6.0 * a)


def polygon_centroid(polygons: list[list[list[Any]]]) -> tuple[float, float]:
    """Area centroid ``(lat, lon)`` of polygons (each: outer ring, then holes)."""
    tot = sx = sy = 0.0
    for rings in polygons:
        if not rings:
            raise ValueError("a polygon without rings")
        for r, ring in enumerate(rings):
            a, lo, la = _ring_centroid(ring)
            a = abs(a) if r == 0 else -abs(a)  # holes take away
            tot += a
            sx += a * lo
            sy += a * la
    if abs(tot) < 1e-18:
        _, lo, la = _ring_centroid(polygons[0][0])
        return la, lo
    return sy / tot, sx / tot


def _positions(geom: dict[str, Any]) -> list[tuple[float, float]]:
    """The ``(lat, lon)`` events of one geometry."""
    kind = geom.get("type")
    coords = geom.get("coordinates")
    if kind == "Point":
        return [_lat_lon(coords)]
    if kind == "MultiPoint":
        return [_lat_lon(c) for c in coords or []]
    if kind == "Polygon":
        return [polygon_centroid([coords])]  # type: ignore[list-item]
    if kind == "MultiPolygon":
        return [polygon_centroid(coords)]  # type: ignore[arg-type]
    if kind == "GeometryCollection":
        return [p for g in geom.get("geometries", []) for p in _positions(g)]
    raise ValueError(f"geometry {kind!r} is not a point or a polygon")


def _lat_lon(c: Any) -> tuple[float, float]:
    if not (isinstance(c, list) and len(c) >= 2):
        raise ValueError(f"position {short(json.dumps(c))} is not [lon, lat]")
    return parse_lat_lon(str(c[1]), str(c[0]))


def read_geojson(path: str | Path, *, weight: str | None = None, time: str | None = None
                 ) -> Points:
    """Demand events from a GeoJSON file (see the module docstring)."""
    p = Path(path)
    source = str(p)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as err:
        raise ScenarioError(f"{source}: cannot read ({err.strerror})") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{source}: not UTF-8 text, so not GeoJSON") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise ScenarioError(f"{source}: not valid JSON at line {err.lineno} column {err.colno}: "
                            f"{err.msg} (starts {short(text.lstrip()[:30])})") from None
    if not isinstance(doc, dict) or "type" not in doc:
        raise ScenarioError(f"{source}: not GeoJSON (no top-level object with a \"type\")")
    if doc["type"] == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list):
            raise ScenarioError(f"{source}: FeatureCollection without a \"features\" list")
    elif doc["type"] == "Feature":
        features = [doc]
    else:
        features = [{"type": "Feature", "geometry": doc, "properties": {}}]
    report = ReadReport(p.name, columns={"geometry": "points / polygon centroids"}
                        | ({"weight": weight} if weight else {}) | ({"time": time} if time else {}))
    lats: list[float] = []
    lons: list[float] = []
    ws: list[float] = []
    mins: list[float] = []
    for k, feat in enumerate(features):
        report.rows += 1
        try:
            if not isinstance(feat, dict) or not isinstance(feat.get("geometry"), dict):
                raise ValueError("no geometry")
            props = feat.get("properties") or {}
            w = 1.0
            if weight is not None:
                if weight not in props:
                    raise ValueError(f"no property {short(weight)}")
                w = _number(str(props[weight]), f"weight {weight!r}")
                if not w > 0:
                    raise ValueError(f"weight {w:g} is not positive")
            mi = 0.0
            if time is not None:
                if time not in props:
                    raise ValueError(f"no property {short(time)}")
                mi = minute_of_day(str(props[time]))
            got = _positions(feat["geometry"])
            if not got:
                raise ValueError("empty geometry")
        except (ValueError, TypeError, KeyError) as err:
            report.bad.append(BadRow(k + 1, f"feature {k + 1}: {err}"))
            continue
        for la, lo in got:
            lats.append(la)
            lons.append(lo)
            ws.append(w)
            mins.append(mi)
    report.used = report.rows - len(report.bad)
    if not lats:
        raise nothing_usable(source, report, "features", "features", quote=lambda b: b.reason)
    return Points(np.array(lats), np.array(lons), np.array(mins) if time else None,
                  np.array(ws) if weight else None, None, (report,))
