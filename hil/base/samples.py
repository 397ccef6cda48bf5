"""Protocol-free samples: what the drivers hand to the gateway, and what the gateway commands.

The rest of the system never sees NMEA or MAVLink: a driver (back end) turns bytes into these,
stamped with the receive time ``t_s`` (seconds on the clock of the run: monotonic on the boat,
simulated time in lockstep and replay).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class PositionFix:
    """A position fix (GGA). quality: 0 invalid, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, 6 DR."""
    t_s: float
    lat_deg: float
    lon_deg: float
    quality: int
    num_satellites: int
    hdop: float
    utc_s: float  # seconds since midnight UTC, as in the sentence
    altitude_msl_m: float | None = None  # antenna above mean sea level (the geoid), m; None if empty
    geoid_separation_m: float | None = None  # geoid above the WGS-84 ellipsoid, m; None if empty


@dataclass(frozen=True, slots=True)
class PositionSigma:
    """Position error statistics (GST): 1-σ of latitude, longitude (and altitude) error, metres."""
    t_s: float
    sigma_lat_m: float
    sigma_lon_m: float
    utc_s: float
    sigma_alt_m: float | None = None  # 1-σ of altitude error, m; None when the field is empty


@dataclass(frozen=True, slots=True)
class CourseSpeed:
    """Recommended minimum data (RMC): validity, speed and course over ground."""
    t_s: float
    valid: bool
    lat_deg: float
    lon_deg: float
    speed_over_ground_m_s: float
    course_over_ground_deg: float
    utc_s: float


@dataclass(frozen=True, slots=True)
class Heading:
    """True heading (HDT, THS) in degrees clockwise from north; mode 'A' autonomous … 'V' invalid."""
    t_s: float
    heading_deg: float
    mode: str


@dataclass(frozen=True, slots=True)
class RateOfTurn:
    """Rate of turn (ROT) in degrees per second, positive turning to starboard."""
    t_s: float
    rate_of_turn_deg_s: float


@dataclass(frozen=True, slots=True)
class ActuatorState:
    """Actual rudder angle (deg, + turns bow to port) and propeller speed (paper's units)."""
    t_s: float
    rudder_deg: float
    propeller: float


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """What the gateway asks of the actuators each tick."""
    rudder_cmd_deg: float
    propeller_cmd: float


Sample = PositionFix | PositionSigma | CourseSpeed | Heading | RateOfTurn | ActuatorState
