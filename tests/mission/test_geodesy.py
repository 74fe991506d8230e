"""The one geodesy of swarm_alloc: offsets and local coordinates invert each other, distances are the sphere's,
and sitl_mock's own copy uses the same Earth radius."""

from __future__ import annotations

import math

import pytest

from sitl_mock import geo
from swarm_alloc.mission import EARTH_RADIUS_M, GeoPoint, haversine_m, local_m, offset_deg


@pytest.mark.parametrize(("lat", "lon"), [(47.397742, 8.545594), (-33.9, 151.2), (70.0, -150.0), (0.0, 0.0)])
def test_offset_and_local_coordinates_invert_each_other(lat: float, lon: float) -> None:
    for east, north in [(0.0, 0.0), (1234.5, -678.9), (-3000.0, 2500.0)]:
        moved = offset_deg(lat, lon, east, north)
        assert local_m(lat, lon, *moved) == pytest.approx((east, north), abs=1e-6)
        point = GeoPoint(lat, lon, 10.0).offset(east, north, up_m=5.0)
        assert (point.lat, point.lon, point.alt) == (*moved, 15.0)
        assert point.local_to(GeoPoint(lat, lon)) == local_m(lat, lon, *moved)


def test_distances_are_great_circles_of_the_one_radius() -> None:
    assert haversine_m(10.0, 20.0, 11.0, 20.0) == pytest.approx(EARTH_RADIUS_M * math.pi / 180, rel=1e-12)
    assert haversine_m(0.0, 0.0, 0.0, 180.0) == pytest.approx(EARTH_RADIUS_M * math.pi, rel=1e-12)
    a, b = GeoPoint(47.39, 8.54), GeoPoint(47.40, 8.56)
    assert a.distance_to(b) == b.distance_to(a) == haversine_m(a.lat, a.lon, b.lat, b.lon)
    east, north = b.local_to(a)
    assert a.distance_to(b) == pytest.approx(math.hypot(east, north), rel=1e-4)  # flat Earth, a few km


def test_sitl_mock_flies_the_same_earth_as_the_station() -> None:
    assert geo.EARTH_RADIUS_M == EARTH_RADIUS_M
    lat, lon = offset_deg(47.397742, 8.545594, 350.0, -420.0)
    assert geo.offset(47.397742, 8.545594, -420.0, 350.0) == pytest.approx((lat, lon), abs=1e-12)
    assert geo.local_m(47.397742, 8.545594, lat, lon) == pytest.approx((-420.0, 350.0), abs=1e-6)
