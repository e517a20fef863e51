"""atm_common.geodesy against independent truths: pyproj's own topocentric pipeline, ECEF by hand,
geodesics (pyproj.Geod), the prime-vertical section 100 km east, and the flat-Earth shortcut's
error growing with the square of the distance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod, Transformer

from atm_common.geodesy import WGS84_A, WGS84_F, LocalTangentPlane, equirectangular

pytestmark = pytest.mark.unit

GEOD = Geod(ellps="WGS84")
ORIGINS = [
    (46.8, 8.2, 500.0),  # Switzerland
    (-33.9, 151.2, 0.0),  # Sydney
    (64.1, -21.9, 30.0),  # Reykjavik
    (0.0, 179.9, 0.0),  # the equator at the antimeridian
]


def topocentric(origin: tuple[float, float, float]) -> Transformer:
    """pyproj's geodetic -> cartesian -> topocentric pipeline about ``origin``."""
    lat, lon, h = origin
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={lat} +lon_0={lon} +h_0={h}"
    )


def points_around(origin, count: int, radius: float, seed: int = 1):
    """(lat, lon, height) of ``count`` points up to ``radius`` [m] from the origin, 0-12 km up."""
    rng = np.random.default_rng(seed)
    azimuth = rng.uniform(0.0, 360.0, count)
    distance = radius * np.sqrt(rng.uniform(0.0, 1.0, count))
    lon, lat, _ = GEOD.fwd(np.full(count, origin[1]), np.full(count, origin[0]), azimuth, distance)
    return np.asarray(lat), np.asarray(lon), rng.uniform(0.0, 12_000.0, count)


@pytest.mark.parametrize("origin", ORIGINS)
def test_enu_equals_the_topocentric_pipeline(origin):
    """ENU of points up to 600 km away agrees with +proj=topocentric to well under a mm."""
    frame = LocalTangentPlane(*origin)
    lat, lon, h = points_around(origin, 500, 600_000.0)
    east, north, up = frame.geodetic_to_enu(lat, lon, h)
    expected = np.array(topocentric(origin).transform(lon, lat, h))
    assert np.max(np.abs(np.stack([east, north, up]) - expected)) < 1e-4


def test_ecef_of_known_points_by_hand():
    """ECEF by hand: X = (N + h) cos(lat) cos(lon), Y = (N + h) cos(lat) sin(lon),
    Z = (N (1 - e^2) + h) sin(lat), N = a / sqrt(1 - e^2 sin^2 lat); the poles and the equator
    exactly."""
    frame = LocalTangentPlane(0.0, 0.0, 0.0)
    lat = np.array([0.0, 0.0, 90.0, -90.0, 46.8, -33.9])
    lon = np.array([0.0, 90.0, 0.0, 0.0, 8.2, 151.2])
    h = np.array([0.0, 1000.0, 0.0, 250.0, 11_000.0, 30.0])
    e2 = WGS84_F * (2 - WGS84_F)
    phi, lam = np.radians(lat), np.radians(lon)
    n = WGS84_A / np.sqrt(1 - e2 * np.sin(phi) ** 2)
    by_hand = np.stack(
        [
            (n + h) * np.cos(phi) * np.cos(lam),
            (n + h) * np.cos(phi) * np.sin(lam),
            (n * (1 - e2) + h) * np.sin(phi),
        ],
        axis=1,
    )
    ecef = frame.geodetic_to_ecef(lat, lon, h)
    assert np.max(np.abs(ecef - by_hand)) < 1e-6
    polar_radius = WGS84_A * (1 - WGS84_F)
    assert ecef[0] == pytest.approx([WGS84_A, 0.0, 0.0], abs=1e-6)
    assert ecef[1] == pytest.approx([0.0, WGS84_A + 1000.0, 0.0], abs=1e-6)
    assert ecef[2] == pytest.approx([0.0, 0.0, polar_radius], abs=1e-6)
    assert ecef[3] == pytest.approx([0.0, 0.0, -(polar_radius + 250.0)], abs=1e-6)


@pytest.mark.parametrize("origin", ORIGINS)
def test_round_trips_stay_below_a_millimetre(origin):
    """geodetic -> ENU -> geodetic and geodetic -> map -> geodetic return every point to < 1 mm."""
    frame = LocalTangentPlane(*origin)
    lat, lon, h = points_around(origin, 1000, 600_000.0, seed=2)
    for forward, inverse in (
        (frame.geodetic_to_enu, frame.enu_to_geodetic),
        (frame.geodetic_to_map, frame.map_to_geodetic),
    ):
        back = inverse(*forward(lat, lon, h))
        start = frame.geodetic_to_ecef(lat, lon, h)
        assert np.max(np.linalg.norm(frame.geodetic_to_ecef(*back) - start, axis=1)) < 1e-3


def test_a_point_100_km_east_on_the_prime_vertical():
    """100 km due east along the geodesic: east = N sin(d/N), up = -N (1 - cos(d/N)) (the normal
    section of the prime vertical, radius N), north about 0; in the map the height stays 0."""
    origin = (46.8, 8.2, 0.0)
    frame = LocalTangentPlane(*origin)
    lon, lat, _ = GEOD.fwd(origin[1], origin[0], 90.0, 100_000.0)
    east, north, up = frame.geodetic_to_enu(lat, lon, 0.0)
    e2 = WGS84_F * (2 - WGS84_F)
    n = WGS84_A / math.sqrt(1 - e2 * math.sin(math.radians(origin[0])) ** 2)
    assert east[0] == pytest.approx(n * math.sin(1e5 / n), abs=0.05)
    assert up[0] == pytest.approx(-n * (1 - math.cos(1e5 / n)), abs=0.05)
    assert abs(north[0]) < 0.05
    assert up[0] == pytest.approx(-782.5, abs=0.1)  # d^2 / 2N: why z is not the ENU up
    x, y, z = frame.geodetic_to_map(lat, lon, 0.0)
    assert (x[0], y[0], z[0]) == pytest.approx((east[0], north[0], 0.0), abs=1e-6)


def test_the_equirectangular_shortcut_errs_with_the_square_of_the_distance():
    """The flat-Earth shortcut's error is second order: (d^2 / N) tan(lat0) times
    sqrt((sin b cos b)^2 + (sin^2 b / 2)^2) at bearing b (the parallels' convergence and
    curvature), so it quadruples when the distance doubles: metres at 10 km, a kilometre at
    100 km."""
    origin = (46.8, 8.2, 0.0)
    frame = LocalTangentPlane(*origin)
    bearing = math.radians(45.0)
    errors = []
    for distance in (10e3, 25e3, 50e3, 100e3, 200e3):
        lon, lat, _ = GEOD.fwd(origin[1], origin[0], 45.0, distance)
        x, y, _ = frame.geodetic_to_map(lat, lon, 0.0)
        ex, ey = equirectangular(frame, lat, lon)
        errors.append(math.hypot(ex[0] - x[0], ey[0] - y[0]))
        predicted = (
            distance**2
            / 6_389_500.0
            * math.tan(math.radians(origin[0]))
            * math.hypot(math.sin(bearing) * math.cos(bearing), math.sin(bearing) ** 2 / 2)
        )
        assert errors[-1] == pytest.approx(predicted, rel=0.06)
    ratios = [b / a for a, b in zip(errors[1:-1], errors[2:])]  # 25 -> 50 -> 100 -> 200 km
    assert all(3.7 < ratio < 4.3 for ratio in ratios), ratios
    assert errors[0] < 15.0 and errors[3] > 800.0


def test_map_velocity_is_the_rate_of_change_of_the_map_position():
    """Moving along a geodesic at 230 m/s: the map velocity equals the finite difference of the
    map positions 1 s apart (300 km from the origin, where the axes have turned 2.8 deg)."""
    origin = (46.8, 8.2, 0.0)
    frame = LocalTangentPlane(*origin)
    start_lon, start_lat, _ = GEOD.fwd(origin[1], origin[0], 80.0, 300_000.0)
    speed, dt = 230.0, 1.0
    for azimuth in (0.0, 37.0, 90.0, 200.0, 315.0):
        lon0, lat0, _ = GEOD.fwd(start_lon, start_lat, azimuth, -speed * dt / 2)
        lon1, lat1, _ = GEOD.fwd(start_lon, start_lat, azimuth, speed * dt / 2)
        x0, y0, _ = frame.geodetic_to_map(lat0, lon0, 0.0)
        x1, y1, _ = frame.geodetic_to_map(lat1, lon1, 0.0)
        vx, vy, vz = frame.local_to_map_velocity(
            start_lat,
            start_lon,
            0.0,
            speed * math.sin(math.radians(azimuth)),
            speed * math.cos(math.radians(azimuth)),
            5.0,
        )
        assert vx[0] == pytest.approx((x1[0] - x0[0]) / dt, abs=2e-3)
        assert vy[0] == pytest.approx((y1[0] - y0[0]) / dt, abs=2e-3)
        assert vz[0] == 5.0


def test_map_velocity_at_altitude_is_that_of_the_foot_point():
    """At 11 km the map moves the foot at the origin's height: (N + h0) / (N + h) of an eastward
    and (M + h0) / (M + h) of a northward speed, so a climb alone never moves x, y."""
    frame = LocalTangentPlane(46.8, 8.2, 0.0)
    e2 = WGS84_F * (2 - WGS84_F)
    sin_phi = math.sin(math.radians(46.8))
    n = WGS84_A / math.sqrt(1 - e2 * sin_phi**2)
    m = WGS84_A * (1 - e2) / (1 - e2 * sin_phi**2) ** 1.5
    vx, vy, _ = frame.local_to_map_velocity(46.8, 8.2, 11_000.0, 200.0, 0.0, 0.0)
    assert (vx[0], vy[0]) == pytest.approx((200.0 * n / (n + 11_000.0), 0.0), abs=1e-9)
    vx, vy, _ = frame.local_to_map_velocity(46.8, 8.2, 11_000.0, 0.0, 200.0, 0.0)
    assert (vx[0], vy[0]) == pytest.approx((0.0, 200.0 * m / (m + 11_000.0)), abs=1e-9)
    x, y, z = frame.geodetic_to_map([47.5, 47.5], [9.0, 9.0], [1_000.0, 12_000.0])
    assert x[0] == x[1] and y[0] == y[1] and z[1] - z[0] == 11_000.0


def test_meridian_convergence_turns_north_in_the_map():
    """A northbound aircraft 300 km east of the origin flies, in the map, turned west of the map's
    north by the meridian convergence, about dlon sin(lat0)."""
    origin = (46.8, 8.2, 0.0)
    frame = LocalTangentPlane(*origin)
    lon, lat, _ = GEOD.fwd(origin[1], origin[0], 90.0, 300_000.0)
    vx, vy, _ = frame.local_to_map_velocity(lat, lon, 0.0, 0.0, 200.0, 0.0)
    turned = math.atan2(-vx[0], vy[0])  # counter-clockwise from the map's north
    expected = math.radians(lon - origin[1]) * math.sin(math.radians(origin[0]))
    assert turned == pytest.approx(expected, rel=0.02)
    assert math.degrees(turned) == pytest.approx(2.9, abs=0.1)


def test_a_bad_origin_is_refused():
    for origin in ((91.0, 0.0, 0.0), (0.0, 181.0, 0.0), (math.nan, 0.0, 0.0)):
        with pytest.raises(ValueError, match="origin"):
            LocalTangentPlane(*origin)
