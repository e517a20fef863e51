"""WGS-84 geodetic coordinates and the graph's local ENU frame about an origin (through pyproj).

The graph works in one flat east-north-up frame (REP 103). This module ties that frame to the
Earth: a :class:`LocalTangentPlane` about an origin (latitude, longitude, ellipsoidal height)
converts geodetic positions to ECEF (pyproj, WGS-84, EPSG:4979 -> EPSG:4978) and rotates them
into the tangent plane at the origin, and back. Two conventions are offered:

* **ENU** (:meth:`~LocalTangentPlane.geodetic_to_enu`, :meth:`~LocalTangentPlane.enu_to_geodetic`):
  the exact Cartesian frame, x east, y north and z up along the origin's ellipsoid normal. Away
  from the origin a point at constant height sinks below the plane (by about d^2 / 2R: 785 m at
  100 km), so z is not an altitude there.
* **Map** (:meth:`~LocalTangentPlane.geodetic_to_map`, :meth:`~LocalTangentPlane.map_to_geodetic`),
  the frame of ``atm_msgs/AircraftState``: x, y are the tangent-plane east and north of the
  point's foot at the origin's height (the point moved along its own ellipsoid normal to the
  height of the origin), z is the height above the origin's height. Horizontal positions do not
  change when an aircraft climbs, and z differences are altitude differences anywhere in the
  frame, which is what vertical separation is judged on.

Velocities follow the same conventions: :meth:`~LocalTangentPlane.local_to_map_velocity` turns a
velocity given in the aircraft's own local east/north/up axes (ground speed and true track from
surveillance) into the time derivative of its map position, meridian convergence included.

Units: degrees for latitude and longitude (named ``*_deg``), metres for heights and
coordinates, m/s for velocities. Every method is vectorised over arrays of one shape (n,) (or
scalars); outputs have the broadcast shape of the inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pyproj import Transformer

#: WGS-84 ellipsoid: semi-major axis [m] and flattening.
WGS84_A = 6_378_137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: Geographic 3D (lat, lon, ellipsoidal height) and geocentric (ECEF) WGS-84.
GEODETIC_CRS = "EPSG:4979"
ECEF_CRS = "EPSG:4978"
#: Newton iterations of :meth:`LocalTangentPlane.map_to_geodetic` (each divides the height
#: error by about R/d^2 (> 100 within 600 km): four reach well below a micrometre).
MAP_ITERATIONS = 4


def _transformers() -> tuple[Transformer, Transformer]:
    forward = Transformer.from_crs(GEODETIC_CRS, ECEF_CRS, always_xy=True)
    inverse = Transformer.from_crs(ECEF_CRS, GEODETIC_CRS, always_xy=True)
    return forward, inverse


def enu_rotation(latitude_deg: float, longitude_deg: float) -> np.ndarray:
    """Rotation from ECEF to the local east/north/up axes at a geodetic position.

    Returns:
        (3, 3): rows are the unit vectors east, north, up in ECEF.
    """
    phi, lam = math.radians(latitude_deg), math.radians(longitude_deg)
    sin_phi, cos_phi, sin_lam, cos_lam = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
    return np.array(
        [
            [-sin_lam, cos_lam, 0.0],
            [-sin_phi * cos_lam, -sin_phi * sin_lam, cos_phi],
            [cos_phi * cos_lam, cos_phi * sin_lam, sin_phi],
        ]
    )


def _local_axes(latitude_deg: np.ndarray, longitude_deg: np.ndarray) -> np.ndarray:
    """East, north, up unit vectors in ECEF at each position: shape (n, 3, 3), rows e, n, u."""
    phi, lam = np.radians(latitude_deg), np.radians(longitude_deg)
    sin_phi, cos_phi, sin_lam, cos_lam = np.sin(phi), np.cos(phi), np.sin(lam), np.cos(lam)
    zero = np.zeros_like(phi)
    return np.stack(
        [
            np.stack([-sin_lam, cos_lam, zero], axis=-1),
            np.stack([-sin_phi * cos_lam, -sin_phi * sin_lam, cos_phi], axis=-1),
            np.stack([cos_phi * cos_lam, cos_phi * sin_lam, sin_phi], axis=-1),
        ],
        axis=-2,
    )


def radii_of_curvature(latitude_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Meridian (M) and prime-vertical (N) radii of curvature of WGS-84 at a latitude [m]."""
    sin_phi = np.sin(np.radians(latitude_deg))
    w2 = 1.0 - WGS84_E2 * sin_phi**2
    prime_vertical = WGS84_A / np.sqrt(w2)
    meridian = WGS84_A * (1.0 - WGS84_E2) / w2**1.5
    return meridian, prime_vertical


@dataclass(frozen=True)
class LocalTangentPlane:
    """The local tangent-plane frame about a WGS-84 origin.

    Attributes:
        latitude_deg: origin latitude [deg], in [-90, 90].
        longitude_deg: origin longitude [deg], in [-180, 180].
        height: origin ellipsoidal height [m] (the map frame's z = 0).

    Raises:
        ValueError: the origin is outside those ranges or not finite.
    """

    latitude_deg: float
    longitude_deg: float
    height: float = 0.0
    _rotation: np.ndarray = field(init=False, repr=False, compare=False)
    _origin_ecef: np.ndarray = field(init=False, repr=False, compare=False)
    _forward: Transformer = field(init=False, repr=False, compare=False)
    _inverse: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        values = (self.latitude_deg, self.longitude_deg, self.height)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"frame origin must be finite, got {values}")
        if not -90.0 <= self.latitude_deg <= 90.0 or not -180.0 <= self.longitude_deg <= 180.0:
            raise ValueError(
                f"frame origin latitude {self.latitude_deg} / longitude {self.longitude_deg} "
                "outside [-90, 90] / [-180, 180] deg"
            )
        forward, inverse = _transformers()
        object.__setattr__(self, "_forward", forward)
        object.__setattr__(self, "_inverse", inverse)
        object.__setattr__(self, "_rotation", enu_rotation(self.latitude_deg, self.longitude_deg))
        x, y, z = forward.transform(self.longitude_deg, self.latitude_deg, self.height)
        object.__setattr__(self, "_origin_ecef", np.array([x, y, z], dtype=float))

    # ------------------------------------------------------------------ ECEF
    @property
    def origin_ecef(self) -> np.ndarray:
        """The origin in ECEF, shape (3,) [m]."""
        return self._origin_ecef.copy()

    @property
    def rotation(self) -> np.ndarray:
        """ECEF -> ENU rotation at the origin, shape (3, 3) (rows east, north, up)."""
        return self._rotation.copy()

    def geodetic_to_ecef(
        self, latitude_deg: np.ndarray, longitude_deg: np.ndarray, height: np.ndarray
    ) -> np.ndarray:
        """Geodetic positions -> ECEF, shape (n, 3) [m] (pyproj, WGS-84)."""
        lat, lon, h = np.broadcast_arrays(
            *(
                np.atleast_1d(np.asarray(v, dtype=float))
                for v in (latitude_deg, longitude_deg, height)
            )
        )
        x, y, z = self._forward.transform(lon, lat, h)
        return np.stack([np.asarray(x), np.asarray(y), np.asarray(z)], axis=-1)

    def ecef_to_geodetic(self, ecef: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ECEF, shape (n, 3) [m] -> (latitude [deg], longitude [deg], height [m]), each (n,)."""
        points = np.atleast_2d(np.asarray(ecef, dtype=float))
        lon, lat, h = self._inverse.transform(points[:, 0], points[:, 1], points[:, 2])
        return np.asarray(lat), np.asarray(lon), np.asarray(h)

    # ------------------------------------------------------------------ ENU
    def geodetic_to_enu(
        self, latitude_deg: np.ndarray, longitude_deg: np.ndarray, height: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic positions -> exact ENU about the origin.

        Args:
            latitude_deg, longitude_deg: (n,) [deg]; height: (n,) ellipsoidal height [m].

        Returns:
            (east, north, up), each (n,) [m].
        """
        enu = (self.geodetic_to_ecef(latitude_deg, longitude_deg, height) - self._origin_ecef) @ (
            self._rotation.T
        )
        return enu[:, 0], enu[:, 1], enu[:, 2]

    def enu_to_geodetic(
        self, east: np.ndarray, north: np.ndarray, up: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact ENU about the origin -> (latitude [deg], longitude [deg], height [m]), each
        (n,)."""
        e, n, u = np.broadcast_arrays(
            *(np.atleast_1d(np.asarray(v, dtype=float)) for v in (east, north, up))
        )
        ecef = np.stack([e, n, u], axis=-1) @ self._rotation + self._origin_ecef
        return self.ecef_to_geodetic(ecef)

    # ------------------------------------------------------------------ map frame
    def geodetic_to_map(
        self, latitude_deg: np.ndarray, longitude_deg: np.ndarray, height: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic positions -> the map frame (module docstring).

        Args:
            latitude_deg, longitude_deg: (n,) [deg]; height: (n,) [m] on the origin's datum.

        Returns:
            (x east [m], y north [m], z height above the origin [m]), each (n,).
        """
        lat, lon, h = np.broadcast_arrays(
            *(
                np.atleast_1d(np.asarray(v, dtype=float))
                for v in (latitude_deg, longitude_deg, height)
            )
        )
        east, north, _ = self.geodetic_to_enu(lat, lon, np.full(lat.shape, self.height))
        return east, north, h - self.height

    def map_to_geodetic(
        self, x: np.ndarray, y: np.ndarray, z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The map frame -> (latitude [deg], longitude [deg], height [m]), each (n,).

        The foot point (x, y, u) at the origin's height is found by Newton steps on u, the ENU
        up coordinate: a change of u moves the point along the origin's normal, which changes
        its height by about the same amount (the angle between the normals is d/R).
        """
        e, n, z = np.broadcast_arrays(
            *(np.atleast_1d(np.asarray(v, dtype=float)) for v in (x, y, z))
        )
        _, prime_vertical = radii_of_curvature(np.array(self.latitude_deg))
        up = -(e**2 + n**2) / (2.0 * (prime_vertical + self.height))
        for _ in range(MAP_ITERATIONS):
            lat, lon, h = self.enu_to_geodetic(e, n, up)
            up = up + (self.height - h)
        lat, lon, _ = self.enu_to_geodetic(e, n, up)
        return lat, lon, z + self.height

    def local_to_map_velocity(
        self,
        latitude_deg: np.ndarray,
        longitude_deg: np.ndarray,
        height: np.ndarray,
        east_velocity: np.ndarray,
        north_velocity: np.ndarray,
        up_velocity: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A velocity in the aircraft's own local axes -> the rate of change of its map position.

        The aircraft at (latitude, longitude, height) moves ``east_velocity``/``north_velocity``
        along its local east and north and climbs at ``up_velocity``. Its foot at the origin's
        height moves by (M + h0)/(M + h) of the north and (N + h0)/(N + h) of the east part
        along the same local axes (M, N: radii of curvature); that motion is rotated into the
        origin's axes and its east and north kept. z changes at ``up_velocity``.

        Args:
            latitude_deg, longitude_deg, height: (n,) position [deg, deg, m].
            east_velocity, north_velocity, up_velocity: (n,) [m/s] in the local axes.

        Returns:
            (dx/dt, dy/dt, dz/dt), each (n,) [m/s].
        """
        lat, lon, h, ve, vn, vu = np.broadcast_arrays(
            *(
                np.atleast_1d(np.asarray(v, dtype=float))
                for v in (
                    latitude_deg,
                    longitude_deg,
                    height,
                    east_velocity,
                    north_velocity,
                    up_velocity,
                )
            )
        )
        meridian, prime_vertical = radii_of_curvature(lat)
        axes = _local_axes(lat, lon)
        foot_north = vn * (meridian + self.height) / (meridian + h)
        foot_east = ve * (prime_vertical + self.height) / (prime_vertical + h)
        ecef_velocity = foot_east[:, None] * axes[:, 0, :] + foot_north[:, None] * axes[:, 1, :]
        enu_velocity = ecef_velocity @ self._rotation.T
        return enu_velocity[:, 0], enu_velocity[:, 1], vu.copy()


def equirectangular(
    origin: LocalTangentPlane, latitude_deg: np.ndarray, longitude_deg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The equirectangular approximation of the map's (x, y) [m]: x = (N + h0) cos(lat0) dlon,
    y = (M + h0) dlat with the origin's radii of curvature.

    Only for comparison: it is the flat-Earth shortcut the graph does not take; exact to first
    order at the origin, its error grows with the square of the distance (see the tests).
    """
    meridian, prime_vertical = radii_of_curvature(np.array(origin.latitude_deg))
    lat = np.radians(np.atleast_1d(np.asarray(latitude_deg, dtype=float)))
    lon = np.radians(np.atleast_1d(np.asarray(longitude_deg, dtype=float)))
    lat0, lon0 = math.radians(origin.latitude_deg), math.radians(origin.longitude_deg)
    delta_lon = (lon - lon0 + math.pi) % (2.0 * math.pi) - math.pi
    east = (float(prime_vertical) + origin.height) * math.cos(lat0) * delta_lon
    return east, (float(meridian) + origin.height) * (lat - lat0)
