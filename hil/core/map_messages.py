"""Bodies of the foxglove.* messages the gateway logs (the log adds each ``timestamp``).

- foxglove.LocationFix: latitude, longitude (deg), altitude (m, ellipsoidal: GGA's altitude above
  mean sea level plus its geoid separation, h = H + N; GGA without a separation gives H alone and
  without an altitude 0), position_covariance (m², ENU row-major: east at 0, north at 4, up at 8,
  from GST's σlat, σlon, σalt; type 2 "diagonal known", or type 0 and zeros without a recent GST).
- foxglove.FrameTransform: the boat's pose, parent frame ``map`` (local ENU at the mission origin)
  to a child body frame (x forward, y port, z up); the conversion is hil/base/frames.py's.
Plain code, no I/O.
"""
from __future__ import annotations

import math

from hil.base.frames import enu_covariance
from hil.base.samples import PositionFix, PositionSigma

MAP_FRAME = "map"
BODY_FRAME = "base_link"          # the estimated pose
TRUTH_BODY_FRAME = "truth/base_link"  # the simulated boat's true pose
COVARIANCE_UNKNOWN, COVARIANCE_DIAGONAL_KNOWN = 0, 2


def ellipsoidal_altitude_m(fix: PositionFix) -> float:
    """h = H + N (m above the WGS-84 ellipsoid) from GGA's altitude H and geoid separation N."""
    if fix.altitude_msl_m is None:
        return 0.0
    return fix.altitude_msl_m + (fix.geoid_separation_m or 0.0)


def location_fix(fix: PositionFix, sigma: PositionSigma | None) -> dict:
    """foxglove.LocationFix body of a DGPS fix, with the covariance of a recent GST (or None)."""
    if sigma is not None:
        covariance = enu_covariance(sigma.sigma_lat_m, sigma.sigma_lon_m, sigma.sigma_alt_m or 0.0)
        covariance_type = COVARIANCE_DIAGONAL_KNOWN
    else:
        covariance, covariance_type = [0.0] * 9, COVARIANCE_UNKNOWN
    return {"frame_id": "dgps", "latitude": fix.lat_deg, "longitude": fix.lon_deg,
            "altitude": ellipsoidal_altitude_m(fix), "position_covariance": covariance,
            "position_covariance_type": covariance_type}


def estimate_fix(lat_deg: float, lon_deg: float, altitude_m: float, psi_deg: float) -> dict:
    """foxglove.LocationFix body of the estimated position, heading in rad clockwise from north
    (the schema's convention, ψ's own); the estimator gives no covariance: type 0."""
    return {"frame_id": "estimate", "latitude": lat_deg, "longitude": lon_deg, "altitude": altitude_m,
            "position_covariance": [0.0] * 9, "position_covariance_type": COVARIANCE_UNKNOWN,
            "heading": math.radians(psi_deg % 360.0)}


def frame_transform(child_frame_id: str, north_m: float, east_m: float, psi_deg: float) -> dict:
    """foxglove.FrameTransform body: map → child at local (north, east) with heading ψ (deg)."""
    # enu_position and enu_quaternion (hil/base/frames.py) written out, the same operations: two
    # poses a tick, five calls each (tests/test_map_messages.py holds the two to the same floats)
    yaw_deg = math.degrees(math.pi / 2.0 - math.radians(psi_deg))
    wrapped_deg = math.fmod(yaw_deg + 180.0, 360.0)  # wrap_deg
    if wrapped_deg <= 0.0:
        wrapped_deg += 360.0
    half = math.radians(wrapped_deg - 180.0) / 2.0
    return {"parent_frame_id": MAP_FRAME, "child_frame_id": child_frame_id,
            "translation": {"x": east_m, "y": north_m, "z": 0.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)}}
