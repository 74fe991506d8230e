"""The one geodesy of swarm_alloc: a spherical Earth of radius :data:`EARTH_RADIUS_M`.

Angles in degrees (WGS-84 latitude/longitude), distances in metres, altitudes in m above mean sea level.

- :func:`haversine_m` — great-circle distance, ignoring altitude (good to ~0.3 % against the ellipsoid).
- :func:`offset_deg` / :func:`local_m` — a local flat Earth (equirectangular, tangent at a reference point):
  ``(east_m, north_m)`` from a point ↔ (lat, lon); each the other's inverse, exact to well under a metre over
  the few kilometres a swarm mission spans.
- :class:`GeoPoint` — a position with those three as methods.

``sitl_mock`` keeps its own copy of this (it never imports ``swarm_alloc``) with the same radius.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: mean Earth radius, m (IUGG R1; the one radius of swarm_alloc, and of sitl_mock's own ``geo``)
EARTH_RADIUS_M = 6_371_008.8


def haversine_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Great-circle distance in m between (lat1, lon1) and (lat2, lon2), degrees."""
    phi1, phi2 = math.radians(lat1), math.radians(lat2)
    dphi = phi2 - phi1
    dlmb = math.radians(lon2 - lon1)
    h = math.sin(dphi / 2) ** 2 + math.cos(phi1) * math.cos(phi2) * math.sin(dlmb / 2) ** 2
    return 2 * EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


def offset_deg(lat: float, lon: float, east_m: float, north_m: float) -> tuple[float, float]:
    """(lat, lon) of the point ``east_m`` east and ``north_m`` north of (lat, lon), degrees."""
    dlat = math.degrees(north_m / EARTH_RADIUS_M)
    dlon = math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat))))
    return lat + dlat, lon + dlon


def local_m(origin_lat: float, origin_lon: float, lat: float, lon: float) -> tuple[float, float]:
    """(east, north) in m of (lat, lon) from the origin (the inverse of :func:`offset_deg`)."""
    north = math.radians(lat - origin_lat) * EARTH_RADIUS_M
    east = math.radians(lon - origin_lon) * EARTH_RADIUS_M * math.cos(math.radians(origin_lat))
    return east, north


@dataclass(frozen=True)
class GeoPoint:
    """A position: latitude and longitude in degrees (WGS-84), altitude in m above mean sea level."""

    lat: float
    lon: float
    alt: float = 0.0

    def distance_to(self, other: GeoPoint) -> float:
        """Great-circle (haversine) distance to ``other`` in m, ignoring altitude."""
        return haversine_m(self.lat, self.lon, other.lat, other.lon)

    def offset(self, east_m: float, north_m: float, up_m: float = 0.0) -> GeoPoint:
        """The point ``east_m`` east, ``north_m`` north and ``up_m`` above this one (local flat Earth)."""
        lat, lon = offset_deg(self.lat, self.lon, east_m, north_m)
        return GeoPoint(lat, lon, self.alt + up_m)

    def local_to(self, origin: GeoPoint) -> tuple[float, float]:
        """(east, north) of this point from ``origin`` in m (the inverse of :meth:`offset`)."""
        return local_m(origin.lat, origin.lon, self.lat, self.lon)
