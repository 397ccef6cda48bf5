"""Waypoint guidance (hil/core/guidance.py): route validation, eq. 4 course, eq. 5 switching,
cross-track sign."""
from __future__ import annotations

import math
import random

import pytest

from hil.base.frames import cross_track_m, wrap_deg
from hil.core.guidance import Route, WaypointGuidance

SQUARE = Route(waypoints_m=((0.0, 0.0), (100.0, 0.0), (100.0, 100.0)), acceptance_radii_m=(5.0, 10.0, 10.0),
               leg_speeds_m_s=(0.8, 0.5))


# -- validation ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    (dict(waypoints_m=((0.0, 0.0),), acceptance_radii_m=(1.0,), leg_speeds_m_s=()), "at least 2"),
    (dict(waypoints_m=((0, 0), (10, 0)), acceptance_radii_m=(1.0, 0.0), leg_speeds_m_s=(0.8,)), "radius"),
    (dict(waypoints_m=((0, 0), (10, 0)), acceptance_radii_m=(1.0, -2.0), leg_speeds_m_s=(0.8,)), "radius"),
    (dict(waypoints_m=((0, 0), (10, 0)), acceptance_radii_m=(1.0,), leg_speeds_m_s=(0.8,)), "one acceptance"),
    (dict(waypoints_m=((0, 0), (10, 0)), acceptance_radii_m=(1.0, 1.0),
          leg_speeds_m_s=(0.8, 0.8)), "one speed"),
    (dict(waypoints_m=((0, 0), (10, 0), (10, 0)), acceptance_radii_m=(1.0, 1.0, 1.0),
          leg_speeds_m_s=(0.8, 0.8)), "zero length"),
    (dict(waypoints_m=((0, 0), (10, 0)), acceptance_radii_m=(1.0, 1.0), leg_speeds_m_s=(-0.1,)), "speed"),
])
def test_bad_routes_are_refused(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        Route(**kwargs)


def test_route_geometry() -> None:
    assert SQUARE.legs_total == 2
    assert SQUARE.leg_length_m(0) == 100.0
    assert SQUARE.leg_course_deg(0) == 0.0
    assert SQUARE.leg_course_deg(1) == 90.0


# -- switching (eq. 5) --------------------------------------------------------------------------------

def test_switch_on_entering_the_next_circle_and_not_before() -> None:
    guidance = WaypointGuidance(SQUARE)
    out = guidance.update(89.9, 0.0)  # 10.1 m from waypoint 1, radius 10
    assert (out.leg, out.switched, out.finished) == (0, False, False)
    assert out.distance_to_waypoint_m == pytest.approx(10.1)
    out = guidance.update(95.0, 8.9)  # from the side: sqrt(25 + 79.21) = 10.2 m, still outside
    assert (out.leg, out.switched) == (0, False)
    out = guidance.update(95.0, 8.0)  # sqrt(25 + 64) = 9.43 m: inside
    assert (out.leg, out.switched, out.finished) == (1, True, False)
    assert out.psi_k_deg == 90.0 and out.speed_set_m_s == 0.5
    # already on leg 1: the same point does not switch again
    out = guidance.update(95.0, 8.0)
    assert (out.leg, out.switched) == (1, False)


def test_boundary_of_the_circle_counts_as_inside() -> None:
    guidance = WaypointGuidance(SQUARE)
    assert guidance.update(90.0, 0.0).switched  # exactly R_{k+1} = 10 m


def test_first_waypoint_radius_plays_no_part() -> None:
    guidance = WaypointGuidance(SQUARE)
    out = guidance.update(0.0, 0.0)
    assert (out.leg, out.switched) == (0, False)


def test_finished_after_the_last_circle_and_stays_finished() -> None:
    guidance = WaypointGuidance(SQUARE)
    guidance.update(95.0, 0.0)
    out = guidance.update(100.0, 85.0)
    assert (out.leg, out.finished) == (1, False)
    out = guidance.update(100.0, 91.0)
    assert (out.leg, out.legs_total, out.switched, out.finished) == (1, 2, True, True)
    out = guidance.update(50.0, 50.0)
    assert (out.leg, out.switched, out.finished) == (1, False, True)


def test_one_switch_per_update_even_inside_two_circles() -> None:
    route = Route(waypoints_m=((0.0, 0.0), (10.0, 0.0), (12.0, 0.0), (100.0, 0.0)),
                  acceptance_radii_m=(1.0, 5.0, 5.0, 5.0), leg_speeds_m_s=(0.8, 0.8, 0.8))
    guidance = WaypointGuidance(route)
    assert guidance.update(11.0, 0.0).leg == 1
    assert guidance.update(11.0, 0.0).leg == 2


def test_overshoot_keeps_the_leg_by_default_and_switches_abeam_when_asked() -> None:
    # the boat passes waypoint 1 15 m wide of it, outside the 10 m circle
    circles_only = WaypointGuidance(SQUARE)
    abeam = WaypointGuidance(SQUARE, switch_when_abeam=True)
    for north in (80.0, 99.9):
        assert not circles_only.update(north, -15.0).switched
        assert not abeam.update(north, -15.0).switched
    out = circles_only.update(100.0, -15.0)
    assert (out.leg, out.switched) == (0, False)
    out = abeam.update(100.0, -15.0)
    assert (out.leg, out.switched) == (1, True)


# -- cross-track sign, course, distance ---------------------------------------------------------------

@pytest.mark.parametrize("course_deg", [0.0, 45.0, 90.0, 135.0, 180.0, -135.0, -90.0, -45.0, 30.0, -160.0])
def test_cross_track_is_positive_to_starboard_on_legs_in_every_quadrant(course_deg: float) -> None:
    c = math.radians(course_deg)
    forward = (math.cos(c), math.sin(c))           # (north, east)
    starboard = (-math.sin(c), math.cos(c))        # forward turned 90 deg clockwise
    start = (-30.0, 40.0)
    end = (start[0] + 200.0 * forward[0], start[1] + 200.0 * forward[1])
    route = Route(waypoints_m=(start, end), acceptance_radii_m=(5.0, 5.0), leg_speeds_m_s=(0.8,))
    for side_m in (7.0, -3.0):
        guidance = WaypointGuidance(route)
        point = (start[0] + 60.0 * forward[0] + side_m * starboard[0],
                 start[1] + 60.0 * forward[1] + side_m * starboard[1])
        out = guidance.update(*point)
        assert wrap_deg(out.psi_k_deg - course_deg) == pytest.approx(0.0, abs=1e-9)
        assert out.cross_track_m == pytest.approx(side_m, abs=1e-9)
        assert out.distance_to_waypoint_m == pytest.approx(math.hypot(140.0, side_m))


@pytest.mark.parametrize("end, course, point, cross", [
    ((100.0, 0.0), 0.0, (50.0, 5.0), 5.0),          # heading north: east is starboard
    ((0.0, 100.0), 90.0, (-4.0, 50.0), 4.0),        # heading east: south is starboard
    ((-100.0, 0.0), 180.0, (-50.0, -6.0), 6.0),     # heading south: west is starboard
    ((0.0, -100.0), -90.0, (2.0, -50.0), 2.0),      # heading west: north is starboard
    ((100.0, 100.0), 45.0, (0.0, 10.0), 10.0 / math.sqrt(2.0)),
    ((-100.0, -100.0), -135.0, (0.0, -10.0), 10.0 / math.sqrt(2.0)),
])
def test_cross_track_literal_cases(end, course, point, cross) -> None:
    route = Route(waypoints_m=((0.0, 0.0), end), acceptance_radii_m=(1.0, 1.0), leg_speeds_m_s=(0.8,))
    out = WaypointGuidance(route).update(*point)
    assert out.psi_k_deg == pytest.approx(course)
    assert out.cross_track_m == pytest.approx(cross)


def test_distance_to_waypoint() -> None:
    route = Route(waypoints_m=((0.0, 0.0), (30.0, 40.0)), acceptance_radii_m=(1.0, 1.0),
                  leg_speeds_m_s=(0.8,))
    assert WaypointGuidance(route).update(0.0, 0.0).distance_to_waypoint_m == pytest.approx(50.0)
    assert WaypointGuidance(route).update(33.0, 44.0).distance_to_waypoint_m == pytest.approx(5.0)


def test_each_legs_geometry_worked_out_once_gives_the_frames_floats() -> None:
    """The tick's cross-track, course and distance come from per-leg values computed with the
    route; they must be the very floats of frames.cross_track_m, Route.leg_course_deg and hypot."""
    route = Route(waypoints_m=((0.0, 0.0), (313.7, -41.3), (-77.1, 902.6), (-1200.4, -3.3)),
                  acceptance_radii_m=(5.0, 5.0, 5.0, 5.0), leg_speeds_m_s=(0.8, 0.6, 1.1))
    rng = random.Random(24)
    guidance = WaypointGuidance(route)
    for leg in range(route.legs_total):
        guidance.leg = leg
        (n0, e0), (n1, e1) = route.waypoints_m[leg], route.waypoints_m[leg + 1]
        course = route.leg_course_deg(leg)
        for _ in range(200):
            north_m, east_m = n0 + rng.uniform(-2000.0, 2000.0), e0 + rng.uniform(-2000.0, 2000.0)
            if math.hypot(n1 - north_m, e1 - east_m) <= 5.0:
                continue
            out = guidance.update(north_m, east_m)
            assert out.leg == leg and not out.switched
            assert out.psi_k_deg == course
            assert out.cross_track_m == cross_track_m(north_m, east_m, n0, e0, course)
            assert out.distance_to_waypoint_m == math.hypot(n1 - north_m, e1 - east_m)
            assert out.speed_set_m_s == route.leg_speeds_m_s[leg]
