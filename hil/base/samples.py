"""Protocol-free samples: what the drivers hand to the gateway, and what the gateway commands.

The rest of the system never sees NMEA or MAVLink: a driver (back end) turns bytes into these,
stamped with the receive time ``t_s`` (seconds on the clock of the run: monotonic on the boat,
simulated time in lockstep and replay).

Values, never changed once made: compared and hashed by their fields, with ``dataclasses.replace``
for a changed copy. They are slotted dataclasses that are not frozen: a frozen one's ``__init__``
cannot store its fields as plain attributes, which made building a sample (one per sentence
received, one command per tick) twice as costly as the assignments of this one (callgrind: a
Heading 3 600 against 1 800 instructions, a PositionFix 8 000 against 3 300).
"""
from __future__ import annotations

from dataclasses import dataclass

_SAMPLE = dataclass(slots=True, unsafe_hash=True)
"""The samples' dataclass form: slotted, compared and hashed by value (not frozen: see above)."""


@_SAMPLE
class PositionFix:
    """A position fix (GGA). quality (GGA's fix quality, carried so the step can grade the fix):
    1 GPS, 2 DGPS, 3 PPS, 4 RTK fixed, 5 RTK float, 6 dead reckoning, 7 manual, 8 simulator.
    num_satellites, hdop and utc_s are None when the receiver left them empty."""
    t_s: float
    lat_deg: float
    lon_deg: float
    quality: int
    num_satellites: int | None
    hdop: float | None
    utc_s: float | None  # seconds since midnight UTC, as in the sentence
    altitude_msl_m: float | None = None  # antenna above mean sea level (the geoid), m; None if empty
    geoid_separation_m: float | None = None  # geoid above the WGS-84 ellipsoid, m; None if empty


@_SAMPLE
class PositionSigma:
    """Position error statistics (GST): 1-σ of latitude, longitude (and altitude) error, metres."""
    t_s: float
    sigma_lat_m: float
    sigma_lon_m: float
    utc_s: float | None
    sigma_alt_m: float | None = None  # 1-σ of altitude error, m; None when the field is empty


@_SAMPLE
class CourseSpeed:
    """Recommended minimum data (RMC): validity, speed and course over ground (None when the
    receiver left them empty, as u-blox, Telit and PolaRx receivers do when slow or stationary)."""
    t_s: float
    valid: bool
    lat_deg: float
    lon_deg: float
    speed_over_ground_m_s: float | None
    course_over_ground_deg: float | None
    utc_s: float | None


@_SAMPLE
class Heading:
    """True heading (HDT, THS) in degrees clockwise from north; mode is THS's mode indicator
    ('A' autonomous, 'E' estimated, 'M' manual, 'S' simulator; "" for HDT, which has none)."""
    t_s: float
    heading_deg: float
    mode: str


@_SAMPLE
class RateOfTurn:
    """Rate of turn (ROT) in degrees per second, positive turning to starboard."""
    t_s: float
    rate_of_turn_deg_s: float


@_SAMPLE
class ActuatorState:
    """Actual rudder angle (deg, + turns bow to port) and propeller speed (paper's units)."""
    t_s: float
    rudder_deg: float
    propeller: float


@_SAMPLE
class SensorInvalid:
    """A sensor's own report that it has no valid value: reason "no fix" (GGA quality 0, RMC status
    V) or "invalid" (THS mode V, ROT status V); sentence names it ("GGA", "THS" ...)."""
    t_s: float
    source: str
    sentence: str
    reason: str


@_SAMPLE
class ActuatorCommand:
    """What the gateway asks of the actuators each tick."""
    rudder_cmd_deg: float
    propeller_cmd: float


Sample = PositionFix | PositionSigma | CourseSpeed | Heading | RateOfTurn | ActuatorState | SensorInvalid
