"""The simulated boat's true state, as the sensor models and the log see it."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class Truth:
    """True state at time t_s (s). Local frame north/east (m); heading clockwise from north (deg);
    body velocities u, v (m/s), yaw rate r (deg/s); velocity over ground (m/s, deg).

    A value: nothing changes a Truth once built (use ``dataclasses.replace``). It is not declared
    frozen because a frozen dataclass's ``__init__`` sets each field through ``object.__setattr__``,
    six times the cost of a plain one (5 µs against 0.8 µs here), and the plant builds one per step.
    """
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
