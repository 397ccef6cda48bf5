"""The track pilot's path: the route's legs joined by circular arcs (turn anticipation).

At waypoint k between leg k−1 (course ψ_a) and leg k (course ψ_b), with course change
Δ = wrap(ψ_b − ψ_a) and turn direction s = sign Δ (+1 to starboard), the arc of radius R is tangent
to both legs: it starts at the wheel-over point W − d·e(ψ_a) and ends at W + d·e(ψ_b),
d = R tan(|Δ|/2), centre C = start + R·e(ψ_a + 90° s) (e(ψ) the unit vector of course ψ). The
radius is the boat's turning circle at the set speed with a design rudder (``SteeringModel``),
shortened when d would exceed ``MAX_TANGENT_FRACTION`` of either adjacent leg. The arc passes
R (1/cos(Δ/2) − 1) from the waypoint, inside the acceptance circle for the turns of the bundled routes.

On a line: course ψ_k, cross-track e_y (frames.cross_track_m, + to starboard), curvature 0.
On an arc: distance ρ = |P − C|, cross-track s (R − ρ), course bearing(C → P) + 90° s, curvature s/R
(1/m; the path's turn rate at speed U is U s/R rad/s, + to starboard).
A segment ends when the boat passes the perpendicular through its end point; at most one switch per call.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from hil.base.frames import along_track_m, cross_track_m, wrap_deg
from hil.core.guidance import Route

MAX_TANGENT_FRACTION = 0.45
MIN_TURN_DEG = 1.0


@dataclass(frozen=True, slots=True)
class Segment:
    """A line (radius 0) or an arc. start/end local metres; course_deg the line's course or the
    arc's end course; leg: the route leg whose set speed applies; for arcs centre, radius, direction s."""
    start: tuple[float, float]
    end: tuple[float, float]
    course_deg: float
    leg: int
    centre: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0
    direction: int = 0

    @property
    def is_arc(self) -> bool:
        return self.radius_m > 0.0


@dataclass(frozen=True, slots=True)
class PathPoint:
    """Where the boat is relative to the path: course_deg of the path at the nearest point,
    cross_track_m (+ starboard), curvature_1_m (+ turning to starboard), segment index, leg."""
    course_deg: float
    cross_track_m: float
    curvature_1_m: float
    segment: int
    leg: int


def _unit(course_deg: float) -> tuple[float, float]:
    rad = math.radians(course_deg)
    return math.cos(rad), math.sin(rad)


def build_segments(route: Route, radius_m: float) -> list[Segment]:
    """Lines and arcs of the module docstring for a route and a turning radius (m)."""
    points = route.waypoints_m
    courses = [route.leg_course_deg(k) for k in range(route.legs_total)]
    tangents = [0.0] * len(points)  # d at each waypoint
    radii = [0.0] * len(points)
    for k in range(1, route.legs_total):
        change = wrap_deg(courses[k] - courses[k - 1])
        if abs(change) < MIN_TURN_DEG:
            continue
        half = math.tan(math.radians(abs(change)) / 2.0)
        limit = MAX_TANGENT_FRACTION * min(route.leg_length_m(k - 1), route.leg_length_m(k))
        d = min(radius_m * half, limit)
        tangents[k], radii[k] = d, d / half
    segments: list[Segment] = []
    for k in range(route.legs_total):
        (n0, e0), (n1, e1) = points[k], points[k + 1]
        ua, ub = _unit(courses[k])
        start = (n0 + tangents[k] * ua, e0 + tangents[k] * ub)
        end = (n1 - tangents[k + 1] * ua, e1 - tangents[k + 1] * ub) if k + 1 < route.legs_total else (n1, e1)
        segments.append(Segment(start, end, courses[k], k))
        if k + 1 < route.legs_total and radii[k + 1] > 0.0:
            change = wrap_deg(courses[k + 1] - courses[k])
            s = 1 if change > 0 else -1
            cn, ce = _unit(courses[k] + 90.0 * s)
            centre = (end[0] + radii[k + 1] * cn, end[1] + radii[k + 1] * ce)
            vn, vb = _unit(courses[k + 1])
            arc_end = (n1 + tangents[k + 1] * vn, e1 + tangents[k + 1] * vb)
            segments.append(Segment(end, arc_end, courses[k + 1], k, centre, radii[k + 1], s))
    return segments


class TrackPath:
    """The path of a route, followed segment by segment (module docstring)."""

    def __init__(self, route: Route, radius_m: float) -> None:
        if not radius_m > 0.0:
            raise ValueError(f"turning radius must be > 0, got {radius_m}")
        self.route = route
        self.radius_m = radius_m
        self.segments = build_segments(route, radius_m)
        self.index = 0

    def reset(self) -> None:
        self.index = 0

    def _passed_end(self, segment: Segment, north_m: float, east_m: float) -> bool:
        return along_track_m(north_m, east_m, segment.end[0], segment.end[1], segment.course_deg) >= 0.0

    def locate(self, north_m: float, east_m: float) -> PathPoint:
        """The path at the boat's position; moves on to the next segment once this one is passed."""
        if self.index + 1 < len(self.segments) and self._passed_end(self.segments[self.index],
                                                                    north_m, east_m):
            self.index += 1
        seg = self.segments[self.index]
        if not seg.is_arc:
            return PathPoint(seg.course_deg, cross_track_m(north_m, east_m, seg.start[0], seg.start[1],
                                                           seg.course_deg), 0.0, self.index, seg.leg)
        dn, de = north_m - seg.centre[0], east_m - seg.centre[1]
        rho = math.hypot(dn, de)
        course = wrap_deg(math.degrees(math.atan2(de, dn)) + 90.0 * seg.direction)
        return PathPoint(course, seg.direction * (seg.radius_m - rho), seg.direction / seg.radius_m,
                         self.index, seg.leg)
