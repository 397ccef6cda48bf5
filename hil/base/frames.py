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


def ground_to_body_m_s(psi_rad: float, north_m_s: float, east_m_s: float) -> tuple[float, float]:
    """[u, v] = R(ψ)ᵀ [ẋ_north, ẏ_east] (m/s): a velocity over ground in the body frame (surge,
    sway + to starboard), written out (a numpy product per call was a tenth of the step)."""
    cos_psi, sin_psi = math.cos(psi_rad), math.sin(psi_rad)
    return cos_psi * north_m_s + sin_psi * east_m_s, -sin_psi * north_m_s + cos_psi * east_m_s


def cross_track_m(north_m: float, east_m: float, start_north_m: float, start_east_m: float,
                  course_deg: float) -> float:
    """Cross-track error of a point from the leg through (start) with course ψ_k; + to starboard.

    e_y = -(x - x_k) sin ψ_k + (y - y_k) cos ψ_k.
    """
    course = math.radians(course_deg)
    return cross_track_on_leg_m(north_m, east_m, start_north_m, start_east_m, math.sin(course),
                                math.cos(course))


def cross_track_on_leg_m(north_m: float, east_m: float, start_north_m: float, start_east_m: float,
                         sin_course: float, cos_course: float) -> float:
    """cross_track_m with the leg's sin ψ_k and cos ψ_k given (worked out once per leg by guidance)."""
    return -(north_m - start_north_m) * sin_course + (east_m - start_east_m) * cos_course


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


# -- the viewers' frame (ENU) ------------------------------------------------------------------
# Foxglove, ROS (REP 103) and the published foxglove schemas use a local east-north-up frame `map`
# and a body frame `base_link` with x forward, y to port, z up. Ours is x north, y east, ψ clockwise
# and body y to starboard. The conversions between them are written here, once:
#   map (x_e, y_n, z_u) = (y_east, x_north, 0);  yaw (counter-clockwise from east) = 90° − ψ.


def enu_position(north_m: float, east_m: float) -> tuple[float, float, float]:
    """A local point (x north, y east) as (x east, y north, z up) in the ENU `map` frame, m."""
    return east_m, north_m, 0.0


def enu_yaw_rad(psi_deg: float) -> float:
    """Heading ψ (deg, clockwise from north) as the ENU yaw of base_link (rad, counter-clockwise
    from east), wrapped to (-π, π]: yaw = π/2 − ψ."""
    return wrap_rad(math.pi / 2.0 - math.radians(psi_deg))


def enu_quaternion(psi_deg: float) -> tuple[float, float, float, float]:
    """Orientation (x, y, z, w) of base_link in `map` for heading ψ (deg): a rotation about up by
    the ENU yaw, q = (0, 0, sin(yaw/2), cos(yaw/2))."""
    half = enu_yaw_rad(psi_deg) / 2.0
    return 0.0, 0.0, math.sin(half), math.cos(half)


def enu_covariance(sigma_north_m: float, sigma_east_m: float, sigma_up_m: float) -> list[float]:
    """A diagonal position covariance (m²) as the 3×3 ENU row-major list foxglove.LocationFix wants:
    east at index 0, north at 4, up at 8."""
    return [sigma_east_m ** 2, 0.0, 0.0,
            0.0, sigma_north_m ** 2, 0.0,
            0.0, 0.0, sigma_up_m ** 2]
