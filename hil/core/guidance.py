"""Waypoint guidance: which leg is sailed, its course, the cross-track error and the set speed.

Tomera 2016, §2 and §3.2:
- a route is N legs between waypoints (x_k, y_k), leg k with its own set speed u_zk;
- leg course (eq. 4): ψ_k = atan2(y_{k+1} − y_k, x_{k+1} − x_k);
- circle of acceptance (eq. 5): switch to the next leg when (x_{k+1} − x)² + (y_{k+1} − y)² ≤ R_{k+1}²;
- cross-track error (eq. 27, sign per hil/base/frames.py): positive when the boat is to starboard of the leg,
  the negative of eq. 27 as printed, so that eq. 25 (ẏ = U ψ^r + v) holds.

Legs are numbered from 0: leg k runs from waypoint k to waypoint k + 1. The route is finished when
the boat enters the last waypoint's circle; after that the output stays ``finished`` and keeps
describing the last leg (leg = legs_total − 1).

Overshoot: the paper uses circles only, and that stays the rule. A boat that misses a circle (wind,
a radius smaller than the turning circle) would otherwise keep steering back for a waypoint it has
passed. ``switch_when_abeam=True`` (off by default) also switches when the along-track distance reaches
the leg's length, i.e. when the boat crosses the perpendicular to the leg through the next waypoint.
At most one switch happens per update, as eq. 5 is applied once per sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from hil.base.frames import along_track_m, course_deg, cross_track_on_leg_m


@dataclass(frozen=True)
class Route:
    """Waypoints in local metres (north_m, east_m), the acceptance radius of each waypoint (m) and
    the set speed of each leg (m/s). The first waypoint's radius is never used by eq. 5 but is kept
    so that every waypoint is described alike."""
    waypoints_m: tuple[tuple[float, float], ...]
    acceptance_radii_m: tuple[float, ...]
    leg_speeds_m_s: tuple[float, ...]

    def __post_init__(self) -> None:
        waypoints = tuple((float(n), float(e)) for n, e in self.waypoints_m)
        object.__setattr__(self, "waypoints_m", waypoints)
        object.__setattr__(self, "acceptance_radii_m", tuple(float(r) for r in self.acceptance_radii_m))
        object.__setattr__(self, "leg_speeds_m_s", tuple(float(u) for u in self.leg_speeds_m_s))
        if len(waypoints) < 2:
            raise ValueError(f"a route needs at least 2 waypoints, got {len(waypoints)}")
        if len(self.acceptance_radii_m) != len(waypoints):
            raise ValueError(f"need one acceptance radius per waypoint ({len(waypoints)}), "
                             f"got {len(self.acceptance_radii_m)}")
        for i, radius in enumerate(self.acceptance_radii_m):
            if not radius > 0.0 or not math.isfinite(radius):
                raise ValueError(f"acceptance radius of waypoint {i} must be > 0, got {radius}")
        if len(self.leg_speeds_m_s) != len(waypoints) - 1:
            raise ValueError(f"need one speed per leg ({len(waypoints) - 1}), got {len(self.leg_speeds_m_s)}")
        for i, speed in enumerate(self.leg_speeds_m_s):
            if not speed >= 0.0 or not math.isfinite(speed):
                raise ValueError(f"speed of leg {i} must be >= 0, got {speed}")
        for i in range(len(waypoints) - 1):
            if self.leg_length_m(i) == 0.0:
                raise ValueError(f"leg {i} has zero length: waypoints {i} and {i + 1} coincide "
                                 f"at {waypoints[i]}")

    @property
    def legs_total(self) -> int:
        return len(self.waypoints_m) - 1

    def leg_length_m(self, leg: int) -> float:
        (n0, e0), (n1, e1) = self.waypoints_m[leg], self.waypoints_m[leg + 1]
        return math.hypot(n1 - n0, e1 - e0)

    def leg_course_deg(self, leg: int) -> float:
        """ψ_k of eq. 4 (deg, clockwise from north)."""
        (n0, e0), (n1, e1) = self.waypoints_m[leg], self.waypoints_m[leg + 1]
        return course_deg(n0, e0, n1, e1)


@dataclass(slots=True)  # not frozen, as hil.core.estimator.Estimate (built every tick)
class GuidanceOutput:
    """Guidance for one sample. leg: index of the leg sailed (from 0); psi_k_deg: its course (eq. 4);
    cross_track_m: + to starboard of the leg; speed_set_m_s: the leg's set speed; distance_to_waypoint_m:
    to the leg's end waypoint; switched: this update moved to a new leg (or finished the route);
    finished: the last waypoint's circle has been entered."""
    leg: int
    legs_total: int
    psi_k_deg: float
    cross_track_m: float
    speed_set_m_s: float
    distance_to_waypoint_m: float
    switched: bool
    finished: bool


class _Leg:
    """What guidance needs of one leg, worked out once per route instead of every tick (the same
    floats: a course's sine and cosine are those ``frames.cross_track_m`` computes)."""

    __slots__ = ("start_n", "start_e", "end_n", "end_e", "end_radius_sq_m2", "course_deg",
                 "sin_course", "cos_course", "speed_m_s")

    def __init__(self, route: Route, leg: int) -> None:
        (self.start_n, self.start_e), (self.end_n, self.end_e) = (route.waypoints_m[leg],
                                                                  route.waypoints_m[leg + 1])
        self.end_radius_sq_m2 = route.acceptance_radii_m[leg + 1] ** 2
        self.course_deg = route.leg_course_deg(leg)
        course_rad = math.radians(self.course_deg)
        self.sin_course, self.cos_course = math.sin(course_rad), math.cos(course_rad)
        self.speed_m_s = route.leg_speeds_m_s[leg]


class WaypointGuidance:
    """Leg switching on circles of acceptance (eq. 5), optionally also on passing abeam (see module)."""

    def __init__(self, route: Route, switch_when_abeam: bool = False) -> None:
        self.route = route
        self.switch_when_abeam = switch_when_abeam
        self._legs = tuple(_Leg(route, leg) for leg in range(route.legs_total))
        self.reset()

    def reset(self) -> None:
        self.leg = 0
        self.finished = False

    def _reached(self, leg: _Leg, north_m: float, east_m: float) -> bool:
        if (leg.end_n - north_m) ** 2 + (leg.end_e - east_m) ** 2 <= leg.end_radius_sq_m2:
            return True
        if self.switch_when_abeam:
            along = along_track_m(north_m, east_m, leg.start_n, leg.start_e, leg.course_deg)
            return along >= self.route.leg_length_m(self.leg)
        return False

    def update(self, north_m: float, east_m: float) -> GuidanceOutput:
        """Guidance at the boat's (estimated) position, local metres."""
        switched = False
        legs = self._legs
        if not self.finished and self._reached(legs[self.leg], north_m, east_m):
            switched = True
            if self.leg + 1 == len(legs):
                self.finished = True
            else:
                self.leg += 1
        leg = legs[self.leg]
        return GuidanceOutput(  # the fields in order: leg, legs_total, psi_k_deg, cross_track_m, ...
            self.leg,
            len(legs),
            leg.course_deg,
            cross_track_on_leg_m(north_m, east_m, leg.start_n, leg.start_e, leg.sin_course,
                                 leg.cos_course),
            leg.speed_m_s,
            math.hypot(leg.end_n - north_m, leg.end_e - east_m),
            switched,
            self.finished,
        )
