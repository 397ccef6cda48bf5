"""The one frame convention of the project, written down once.

Earth-fixed local frame: origin at the mission's origin (lat/lon), x = north (m), y = east (m).
Heading ψ: degrees, clockwise from north, wrapped to (-180, 180].
Body frame: x forward, y starboard; u surge, v sway (m/s), r yaw rate (positive turning to starboard).
Cross-track error: positive when the boat is to starboard of the leg (to the right when looking along
the leg), i.e. the negative of the paper's eq. 27, so that eq. 25 (ẏ = U ψ^r + v) holds.
Rudder: positive δ turns the bow to port (SNAME sign, N_δ·δ < 0 for δ > 0 with B = [-Y_δ, -N_δ]).

Local ↔ geodetic uses a flat-earth tangent plane on the WGS-84 ellipsoid (radii of curvature at
the origin), which is good to millimetres over a lake-sized area (a few km).
"""
from __future__ import annotations

import math

import numpy as np

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


def wrap_deg(angle_deg: float) -> float:
    """Wrap an angle in degrees to (-180, 180]."""
    wrapped = math.fmod(angle_deg + 180.0, 360.0)
    if wrapped <= 0.0:
        wrapped += 360.0
    return wrapped - 180.0


def wrap_rad(angle_rad: float) -> float:
    """Wrap an angle in radians to (-π, π]."""
    return math.radians(wrap_deg(math.degrees(angle_rad)))


def rotation_body_to_ned(psi_rad: float) -> np.ndarray:
    """R(ψ) of the brief: η̇ = R(ψ) ν with η = [x_north, y_east, ψ], ν = [u, v, r]."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cross_track_m(north_m: float, east_m: float, start_north_m: float, start_east_m: float,
                  course_deg: float) -> float:
    """Cross-track error of a point from the leg through (start) with course ψ_k; + to starboard.

    e_y = -(x - x_k) sin ψ_k + (y - y_k) cos ψ_k.
    """
    course = math.radians(course_deg)
    return -(north_m - start_north_m) * math.sin(course) + (east_m - start_east_m) * math.cos(course)


def along_track_m(north_m: float, east_m: float, start_north_m: float, start_east_m: float,
                  course_deg: float) -> float:
    """Distance along the leg from its start (m), positive in the direction of travel."""
    course = math.radians(course_deg)
    return (north_m - start_north_m) * math.cos(course) + (east_m - start_east_m) * math.sin(course)


def course_deg(from_north_m: float, from_east_m: float, to_north_m: float, to_east_m: float) -> float:
    """Course ψ_k = atan2(Δy_east, Δx_north) in degrees, clockwise from north."""
    return math.degrees(math.atan2(to_east_m - from_east_m, to_north_m - from_north_m))


class LocalFrame:
    """Tangent-plane frame at a geodetic origin: (lat, lon) in degrees ↔ (north, east) in metres."""

    def __init__(self, origin_lat_deg: float, origin_lon_deg: float) -> None:
        if not -90.0 < origin_lat_deg < 90.0 or not -180.0 <= origin_lon_deg <= 180.0:
            raise ValueError(f"origin out of range: lat {origin_lat_deg}, lon {origin_lon_deg}")
        self.origin_lat_deg = origin_lat_deg
        self.origin_lon_deg = origin_lon_deg
        lat = math.radians(origin_lat_deg)
        denom = 1.0 - WGS84_E2 * math.sin(lat) ** 2
        # meridional and prime-vertical radii of curvature
        self._m_per_rad_north = WGS84_A_M * (1.0 - WGS84_E2) / denom ** 1.5
        self._m_per_rad_east = WGS84_A_M / math.sqrt(denom) * math.cos(lat)

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(north_m, east_m) of a geodetic point."""
        north = math.radians(lat_deg - self.origin_lat_deg) * self._m_per_rad_north
        east = math.radians(wrap_deg(lon_deg - self.origin_lon_deg)) * self._m_per_rad_east
        return north, east

    def to_geodetic(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(lat_deg, lon_deg) of a local point."""
        lat = self.origin_lat_deg + math.degrees(north_m / self._m_per_rad_north)
        lon = wrap_deg(self.origin_lon_deg + math.degrees(east_m / self._m_per_rad_east))
        return lat, lon

    def metres_per_degree(self) -> tuple[float, float]:
        """(north, east) metres per degree of latitude and longitude at the origin."""
        return self._m_per_rad_north * math.pi / 180.0, self._m_per_rad_east * math.pi / 180.0
