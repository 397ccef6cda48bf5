"""The track pilot (hil/core/track_pilot.py, ekf.py, track_path.py, steering_model.py): a stable loop
on the linearized plant at 0.5, 0.8 and 1.2 m/s, the EKF's convergence from a 20 m / 20° error on the
simulated boat, the path geometry, and a short lake run that completes every leg."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil.base.frames import wrap_deg
from hil.config.mission import load_mission
from hil.config.steering import steering_model
from hil.core.ekf import SteeringEkf
from hil.core.guidance import Route
from hil.core.track_path import TrackPath
from hil.core.track_pilot import TrackPilotSettings, design_matrices, lqr_gain
from hil.report.run_report import load_run, summarize
from hil.run.lockstep import run_lockstep
from sim.blue_lady import BLUE_LADY
from sim.linearize import TABLE3, derivatives_from_hull, sway_yaw_matrices
from sim.plant import BlueLadyPlant, PlantState

MODEL = steering_model()


@pytest.mark.parametrize("speed", [0.5, 0.8, 1.2])
def test_the_pilots_model_is_the_plants_linearization(speed):
    a1, b1 = sway_yaw_matrices(derivatives_from_hull(BLUE_LADY, speed), BLUE_LADY, speed)
    a, b = MODEL.matrices(speed)
    np.testing.assert_allclose(a, a1, rtol=1e-12)
    np.testing.assert_allclose(b, b1, rtol=1e-12)


@pytest.mark.parametrize("speed", [0.5, 0.8, 1.2])
def test_closed_loop_is_stable_on_the_linearized_plant(speed):
    """δ̇ = −K x on the design model: every eigenvalue in the left half-plane, the slowest no slower
    than the paper's LQG (−0.0033 ± 0.0157i at 0.5 m/s) in decay, and the loop still stable on
    Table 3's derivatives (N_v = 196.2, the model the pilot was *not* designed on)."""
    gain = lqr_gain(MODEL, speed, TrackPilotSettings())
    a, b = design_matrices(MODEL, speed)
    poles = np.linalg.eigvals(a - b @ gain)
    assert np.all(poles.real < 0.0), poles
    assert np.max(poles.real) < -0.003
    a3, b3 = sway_yaw_matrices(TABLE3, BLUE_LADY, 0.5)
    scale = speed / 0.5
    a_t3 = a.copy()
    a_t3[0:2, 0:2] = a3 * scale
    a_t3[0:2, 4] = b3 * scale ** 2
    assert np.all(np.linalg.eigvals(a_t3 - b @ gain).real < 0.0)


def test_rudder_rate_weight_slows_the_rudder():
    """The rate weight is what it says: a heavier one gives smaller gains on the rudder rate."""
    soft = lqr_gain(MODEL, 0.8, TrackPilotSettings(rudder_rate_max_deg_s=0.1))
    hard = lqr_gain(MODEL, 0.8, TrackPilotSettings(rudder_rate_max_deg_s=1.0))
    assert np.all(np.abs(soft) < np.abs(hard))


def test_estimator_converges_from_20_m_and_20_deg_on_the_simulated_boat():
    """The real plant (sim.plant, Table 2) sails a gentle S at 0.8 m/s in a 0.05 m/s current; the EKF,
    started 20 m and 20° off with u = 0, gets DGPS (σ 0.5 m, 2 Hz) and gyro (σ 0.1°, 10 Hz) samples."""
    rng = np.random.default_rng(4)
    from sim.environment import Environment
    plant = BlueLadyPlant(environment=Environment(current_speed_m_s=0.05, current_to_deg=90.0), step_s=0.05,
                          initial=PlantState(u_m_s=0.8, propeller=318.4))
    ekf = SteeringEkf(MODEL)
    ekf.initialise(20.0, -14.0, 20.0, u_m_s=0.0)
    start = ekf.estimate()
    assert math.hypot(start.north_m, start.east_m) > 20.0 and abs(start.psi_deg) == 20.0
    errors = []
    for tick in range(1, 3001):  # 300 s at 10 Hz
        t = tick * 0.1
        rudder = 5.0 * math.copysign(1.0, math.sin(2 * math.pi * t / 120.0))
        plant.set_command(rudder, 318.4)
        plant.advance(0.1)
        ekf.predict(t)
        truth = plant.truth()
        ekf.update_heading(t, truth.psi_deg + rng.normal(0.0, 0.1))
        if tick % 5 == 0:
            ekf.update_position(t, truth.north_m + rng.normal(0.0, 0.5), truth.east_m + rng.normal(0.0, 0.5),
                                0.5, 0.5)
        ekf.set_rudder(truth.rudder_deg)
        est = ekf.estimate()
        errors.append((math.hypot(est.north_m - truth.north_m, est.east_m - truth.east_m),
                       abs(wrap_deg(est.psi_deg - truth.psi_deg)), abs(est.u_m_s - truth.u_m_s),
                       abs(est.v_m_s - truth.v_m_s), abs(est.r_deg_s - truth.r_deg_s)))
    late = np.array(errors[-1000:])  # the last 100 s
    assert np.max(late[:, 0]) < 1.0, np.max(late[:, 0])
    assert np.max(late[:, 1]) < 0.5, np.max(late[:, 1])
    # velocities: the model is linear, the boat is not (speed loss in the S, |v| and |r| damping)
    assert (np.max(late[:, 2]) < 0.06 and np.max(late[:, 3]) < 0.04
            and np.max(late[:, 4]) < 0.05), late.max(axis=0)
    assert np.mean(late[:, 3]) < 0.02, np.mean(late[:, 3])


def test_path_arcs_are_tangent_and_inside_the_circles():
    mission = load_mission()
    path = TrackPath(mission.route, MODEL.turning_radius_m(TrackPilotSettings().design_rudder_deg))
    lines = [s for s in path.segments if not s.is_arc]
    arcs = [s for s in path.segments if s.is_arc]
    assert len(lines) == mission.route.legs_total and len(arcs) == mission.route.legs_total - 1
    for k, arc in enumerate(arcs, start=1):
        for point in (arc.start, arc.end):
            assert math.hypot(point[0] - arc.centre[0],
                              point[1] - arc.centre[1]) == pytest.approx(arc.radius_m)
        waypoint = mission.route.waypoints_m[k]
        closest = abs(math.hypot(waypoint[0] - arc.centre[0], waypoint[1] - arc.centre[1]) - arc.radius_m)
        assert closest < mission.route.acceptance_radii_m[k]
    # on the arc's middle the pilot sees course halfway between the legs and no cross-track error
    arc = arcs[0]
    mid_course = math.radians(mission.route.leg_course_deg(0) + 0.5 * wrap_deg(
        mission.route.leg_course_deg(1) - mission.route.leg_course_deg(0)))
    bearing = mid_course - math.pi / 2 * arc.direction
    point = (arc.centre[0] + arc.radius_m * math.cos(bearing),
             arc.centre[1] + arc.radius_m * math.sin(bearing))
    path.index = path.segments.index(arc)
    located = path.locate(*point)
    assert located.cross_track_m == pytest.approx(0.0, abs=1e-9)
    assert located.course_deg == pytest.approx(math.degrees(mid_course))
    assert located.curvature_1_m == pytest.approx(1.0 / arc.radius_m)


def test_short_lake_run_completes_every_leg(tmp_path):
    lake = load_mission("silm-lake")
    route = Route(waypoints_m=((0.0, 0.0), (200.0, 0.0), (300.0, 60.0)), acceptance_radii_m=(30.0,) * 3,
                  leg_speeds_m_s=(0.8, 0.8))
    mission = dataclasses.replace(lake, controller="track-pilot", route=route, max_duration_s=900.0)
    result = run_lockstep(mission, tmp_path / "lake.mcap")
    summary = summarize(load_run(result.log_path))
    assert result.finished and summary["legs_completed"] == 2 == summary["legs_total"]
    assert summary["indices"]["e_yE"] < 5.0
    assert summary["indices"]["rudder_travel_deg_min"] < 100.0


def test_after_midships_the_pilot_resumes_from_the_rudder_it_has(tmp_path):
    """A gyro outage puts the rudder midships (the alarm matrix, not the pilot, steers then); when
    the heading is back, the pilot starts from the rudder actually sent, at its own rate: no step
    to the command it had before the outage (its EKF predicted with the rudder sent, too)."""
    mission = load_mission().with_controller("track-pilot")
    gyro = dataclasses.replace(mission.sim.gyro, outages=((50.0, 80.0),))
    mission = dataclasses.replace(mission, sim=dataclasses.replace(mission.sim, gyro=gyro))
    run = load_run(run_lockstep(mission, tmp_path / "midships.mcap", duration_s=110.0).log_path)
    cleared = [t for t, name, _ in run.events if name == "failsafe.normal"]
    assert len(cleared) == 1 and 80.0 <= cleared[0] < 81.0
    control = run.topic("/control")
    t_s, rudder_deg = control["t_s"], control["rudder_cmd_deg"]
    assert abs(rudder_deg[t_s < 50.0][-1]) > 0.5              # it was steering before the outage
    assert np.all(rudder_deg[(t_s > 52.0) & (t_s < cleared[0])] == 0.0)
    after = t_s >= cleared[0] - 1.5 / mission.rate_hz   # from the last midships tick on
    pilot_step_deg = mission.track_pilot.rudder_rate_limit_deg_s / mission.rate_hz
    assert np.max(np.abs(np.diff(rudder_deg[after]))) <= pilot_step_deg + 1e-9
