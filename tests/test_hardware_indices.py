"""The indices that count the hardware and the turns (hil/report/run_report.py): rudder travel,
heading overshoot after a course change, cross-track error once the turn has settled."""
from __future__ import annotations

import numpy as np
import pytest

from hil.report.run_report import SETTLED_HEADING_DEG, turn_indices


def test_overshoot_is_the_first_peak_past_the_new_course_and_settled_error_follows():
    # leg 0 at course 0, then a 40 deg turn to starboard: the heading rises to 52 (12 past),
    # comes back through 40 and settles; cross-track 3 m while unsettled, 0.5 m once settled
    leg = np.array([0] * 10 + [1] * 50)
    psi_k = np.where(leg == 0, 0.0, 40.0)
    heading = np.concatenate([np.zeros(10), np.linspace(0.0, 52.0, 20), np.linspace(52.0, 38.0, 10),
                              np.full(20, 41.0)])
    cross = np.where(np.abs(heading - psi_k) <= SETTLED_HEADING_DEG, 0.5, 3.0)
    overshoot, settled = turn_indices(leg, psi_k, heading, cross)
    assert overshoot == pytest.approx(12.0)
    # settled from the first sample after the peak within 5 deg: the last of the descent (38..52) at <= 45
    assert settled == pytest.approx(np.mean(np.abs(cross[10 + 19 + np.flatnonzero(
        np.abs(heading[29:] - 40.0) <= SETTLED_HEADING_DEG)[0]:])))


def test_port_turn_and_wrap_through_north():
    leg = np.array([0] * 5 + [1] * 30)
    psi_k = np.where(leg == 0, 20.0, -30.0)           # 50 deg to port, through north
    heading = np.concatenate([np.full(5, 20.0), np.linspace(20.0, -37.0, 15), np.full(15, -30.0)])
    overshoot, settled = turn_indices(leg, psi_k, heading, np.ones(35))
    assert overshoot == pytest.approx(7.0) and settled == pytest.approx(1.0)


def test_no_overshoot_no_turn_no_settling():
    leg = np.zeros(20, dtype=int)
    assert turn_indices(leg, np.zeros(20), np.ones(20), np.ones(20)) == (0.0, None)
    # a turn that never reaches the new course: no overshoot and never settled
    leg = np.array([0] * 5 + [1] * 10)
    psi_k = np.where(leg == 0, 0.0, 40.0)
    assert turn_indices(leg, psi_k, np.linspace(0.0, 20.0, 15), np.ones(15)) == (0.0, None)


def test_a_steady_crab_is_not_an_overshoot():
    """Against a current across the legs the boat holds its heading 10 deg off the course to make
    good the line: measured from the held heading (course + crab) the turn has no overshoot and
    settles; measured from the course alone the crab would look like a 10 deg overshoot."""
    from hil.report.run_report import crab_deg

    leg = np.array([0] * 20 + [1] * 60)
    psi_k = np.where(leg == 0, 0.0, 40.0)
    course_over_ground = psi_k.copy()
    course_over_ground[20:30] = np.linspace(4.0, 40.0, 10)     # the track turns, never past 40
    heading = course_over_ground + 10.0                          # always 10 deg to starboard of it
    step_m = 0.08
    north = np.cumsum(step_m * np.cos(np.radians(course_over_ground)))
    east = np.cumsum(step_m * np.sin(np.radians(course_over_ground)))
    crab = crab_deg(heading, np.concatenate([[0.0], north[:-1]]), np.concatenate([[0.0], east[:-1]]))
    assert np.allclose(crab[1:-1], 10.0)
    overshoot, settled = turn_indices(leg, psi_k, heading, np.full(80, 0.5), crab)
    assert overshoot == pytest.approx(0.0, abs=1e-9) and settled == pytest.approx(0.5)
    assert turn_indices(leg, psi_k, heading, np.full(80, 0.5))[0] == pytest.approx(10.0)


def test_entering_the_next_turn_early_is_not_an_overshoot_of_this_one():
    """Two turns to starboard (0 -> 30 -> 70 deg). A pilot on arcs settles on 30 deg, then starts
    the second turn before guidance switches legs: on leg 1 the heading passes 30 and never comes
    back, since it is turning on to 70. That is the next turn, not an overshoot of the first; a
    pilot turning at the switch that overshoots 70 by 6 and comes back still counts."""
    leg = np.array([0] * 10 + [1] * 40 + [2] * 40)
    psi_k = np.select([leg == 0, leg == 1], [0.0, 30.0], 70.0)
    heading = np.concatenate([np.zeros(10), np.linspace(0.0, 30.0, 10), np.full(15, 30.0),
                              np.linspace(30.0, 45.0, 15),            # the arc onto leg 2 begins
                              np.linspace(45.0, 76.0, 15), np.linspace(76.0, 70.0, 5), np.full(20, 70.0)])
    overshoot, _ = turn_indices(leg, psi_k, heading, np.ones(90))
    assert overshoot == pytest.approx(6.0)
    # the same leg 1 ending with the heading 15 past and the route ending there: that counts
    assert turn_indices(leg[:50], psi_k[:50], heading[:50], np.ones(50))[0] == pytest.approx(15.0)


def test_an_overshoot_partly_undone_before_the_next_turn_counts_what_came_back():
    # 8 past 30, back to 3 past, then on into the next turn to starboard: 5 deg came back
    leg = np.array([0] * 10 + [1] * 40 + [2] * 10)
    psi_k = np.select([leg == 0, leg == 1], [0.0, 30.0], 70.0)
    heading = np.concatenate([np.zeros(10), np.linspace(0.0, 38.0, 12), np.linspace(38.0, 33.0, 8),
                              np.full(10, 33.0), np.linspace(33.0, 50.0, 10), np.full(10, 70.0)])
    assert turn_indices(leg, psi_k, heading, np.ones(60))[0] == pytest.approx(5.0)
