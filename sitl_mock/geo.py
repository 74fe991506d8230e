"""Flat-earth geometry around a point: good to centimetres over the few kilometres a mock fleet flies.

Angles in degrees, distances in metres; north/east offsets are a local tangent plane at the reference point.
``sitl_mock`` keeps its own geodesy (it never imports ``swarm_alloc``: the two ends are written independently)
but uses the same Earth radius as the ground station's geodesy (``swarm_alloc.mission.geodesy.EARTH_RADIUS_M``),
so that a position the station computes and one the fleet flies agree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: mean Earth radius, m (IUGG R1: the value of swarm_alloc.mission.geodesy.EARTH_RADIUS_M)
EARTH_RADIUS_M = 6_371_008.8


def offset(lat: float, lon: float, north_m: float, east_m: float) -> tuple[float, float]:
    """The point ``north_m`` north and ``east_m`` east of (lat, lon), degrees."""
    dlat = math.degrees(north_m / EARTH_RADIUS_M)
    dlon = math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat))))
    return lat + dlat, lon + dlon


def local_m(lat0: float, lon0: float, lat: float, lon: float) -> tuple[float, float]:
    """(north, east) metres of (lat, lon) from the reference (lat0, lon0)."""
    north = math.radians(lat - lat0) * EARTH_RADIUS_M
    east = math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return north, east


def local_m_many(origin: tuple[float, float], lats: Sequence[float], lons: Sequence[float]) -> np.ndarray:
    """:func:`local_m` of many points from ``origin`` (lat0, lon0): (north, east) metres, shape (len(lats), 2) —
    the same operations in the same order, so the same values to the bit."""
    lat0, lon0 = origin
    out = np.empty((len(lats), 2))
    out[:, 0] = np.radians(np.asarray(lats, dtype=float) - lat0) * EARTH_RADIUS_M
    out[:, 1] = np.radians(np.asarray(lons, dtype=float) - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return out


def distance_m(lat0: float, lon0: float, lat: float, lon: float) -> float:
    """Horizontal distance between two points, m."""
    north, east = local_m(lat0, lon0, lat, lon)
    return math.hypot(north, east)
