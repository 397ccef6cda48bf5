"""The simulated boat's true state, as the sensor models and the log see it."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Truth:
    """True state at time t_s (s). Local frame north/east (m); heading clockwise from north (deg);
    body velocities u, v (m/s), yaw rate r (deg/s); velocity over ground (m/s, deg)."""
    t_s: float
    north_m: float
    east_m: float
    psi_deg: float
    u_m_s: float
    v_m_s: float
    r_deg_s: float
    speed_over_ground_m_s: float
    course_over_ground_deg: float
    rudder_deg: float
    propeller: float
