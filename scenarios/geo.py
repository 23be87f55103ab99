"""Latitude/longitude to a local metric plane (km), through a proper map projection.

Scenarios live on a flat ``x, y`` plane in km (docs/spec.md §1). Real data come as WGS84
latitude/longitude, and treating degrees as km (or even as a fixed number of km
per degree) distorts distances by the cosine of the latitude and more. We use a
transverse Mercator projection on the WGS84 ellipsoid centred on the data: its
scale error is ``x**2 / (2 R**2)``, below 0.003 % within 15 km of the centre and
below 0.3 % within 150 km, so distances on the plane are ground distances for
any area a scenario covers. A caller may instead name a projected CRS (for
example a UTM zone, when the data are already gridded on it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS, Geod, Transformer
from pyproj.exceptions import CRSError

from scenarios.model import ScenarioError

_WGS84 = "EPSG:4326"
_GEOD = Geod(ellps="WGS84")

FloatArray = NDArray[np.float64]


class LocalProjection:
    """Forward/inverse projection between WGS84 lat/lon (degrees) and a plane in km.

    ``LocalProjection.centred(lat0, lon0)`` is a transverse Mercator centred at
    the given point (which maps to ``(0, 0)``); ``LocalProjection.from_crs(text)``
    uses a named projected CRS (e.g. ``"EPSG:32610"``, UTM zone 10N), in km.
    """

    def __init__(self, crs: CRS, description: str) -> None:
        if not crs.is_projected:
            raise ScenarioError(f"projection {description!r} is not a projected CRS")
        self.crs = crs
        self.description = description
        self._fwd = Transformer.from_crs(_WGS84, crs, always_xy=True)
        self._inv = Transformer.from_crs(crs, _WGS84, always_xy=True)
        unit = crs.axis_info[0].unit_conversion_factor if crs.axis_info else 1.0
        self._to_km = unit / 1000.0  # metres (or whatever the CRS uses) -> km

    @classmethod
    def centred(cls, lat0: float, lon0: float) -> LocalProjection:
        """Transverse Mercator on WGS84 with its origin at ``(lat0, lon0)``."""
        if not (-90 < lat0 < 90 and -180 <= lon0 <= 180):
            raise ScenarioError(f"projection centre ({lat0}, {lon0}) is not a valid lat/lon")
        text = f"+proj=tmerc +lat_0={lat0:.8f} +lon_0={lon0:.8f} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m"
        return cls(CRS.from_proj4(text), text)

    @classmethod
    def from_crs(cls, text: str) -> LocalProjection:
        """A named projected CRS (``EPSG:NNNN``, a PROJ string, WKT)."""
        try:
            crs = CRS.from_user_input(text)
        except CRSError as err:
            raise ScenarioError(f"projection {text!r} is not a known CRS ({err})") from None
        return cls(crs, text)

    def forward(self, lat: ArrayLike, lon: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Projected ``(x, y)`` in km (x east, y north) of WGS84 degrees."""
        x, y = self._fwd.transform(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        return np.asarray(x, dtype=float) * self._to_km, np.asarray(y, dtype=float) * self._to_km

    def inverse(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """WGS84 ``(lat, lon)`` in degrees of projected km."""
        lon, lat = self._inv.transform(np.asarray(x, dtype=float) / self._to_km,
                                       np.asarray(y, dtype=float) / self._to_km)
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)


def geodesic_km(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Ellipsoidal (WGS84) distance in km between two points (Karney's algorithm)."""
    _, _, d = _GEOD.inv(lon1, lat1, lon2, lat2)
    return float(d) / 1000.0
