"""The simulated Blue Lady: equations of motion, integration, actuators, wind and current."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim.actuators import ActuatorConfig, propulsion_forces
from sim.blue_lady import BLUE_LADY, coriolis_matrix, current_in_body, damping_matrix, dynamics, hull_terms
from sim.environment import Environment
from sim.plant import BlueLadyPlant, PlantState
from sim.plant_rhs import constant_derivative

SPEED_MAP_SLOPE, SPEED_MAP_OFFSET = 292.0, 84.8  # eq. 47 / Table 6: n = 292.0 u + 84.8
RUDDER_RATE_DEG_S = 11.4  # chosen in sim.actuators: 2.32 °/s full scale × √24
PROPELLER_TIME_CONSTANT_S = 1.0  # chosen in sim.actuators


def speed_map(u_m_s: float) -> float:
    return SPEED_MAP_SLOPE * u_m_s + SPEED_MAP_OFFSET


def test_dynamics_is_the_matrix_equation_of_motion():
    # M ν̇_r + C(ν_r) ν_r + D(ν_r) ν_r = τ with ν̇ = ν̇_r + [r v_c, −r u_c, 0], η̇ = R(ψ) ν (eq. 7–10)
    rng = np.random.default_rng(7)
    m = np.array([[22934.4 + 730.5, 0.0, 0.0],  # Table 2 M, written out
                  [0.0, 22934.4 + 18961.8, 183519.1],
                  [0.0, 0.0, 436830.2]])
    np.testing.assert_array_equal(hull_terms(BLUE_LADY).mass_matrix, m)
    for _ in range(20):
        eta = rng.uniform([-50, -50, -math.pi], [50, 50, math.pi])
        nu = rng.uniform([-0.5, -0.3, -0.05], [1.5, 0.3, 0.05])
        tau = rng.uniform([-500, -200, -2000], [500, 200, 2000])
        nu_c = current_in_body(eta[2], *rng.uniform(-0.3, 0.3, 2))
        eta_dot, nu_dot = dynamics(eta, nu, tau, BLUE_LADY, nu_c)
        nu_r = nu - nu_c
        forces = tau - coriolis_matrix(nu_r, BLUE_LADY) @ nu_r - damping_matrix(nu_r, BLUE_LADY) @ nu_r
        expected = np.linalg.solve(m, forces) + np.array([nu[2] * nu_c[1], -nu[2] * nu_c[0], 0.0])
        np.testing.assert_allclose(nu_dot, expected, rtol=1e-10, atol=1e-15)
        c, s = math.cos(eta[2]), math.sin(eta[2])
        np.testing.assert_allclose(eta_dot, [c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]],
                                   rtol=1e-12)


def test_mass_matrix_is_computed_once_per_hull():
    assert hull_terms(BLUE_LADY) is hull_terms(BLUE_LADY)


def test_surge_damping_is_positive():
    # D with the entries as listed: a coasting boat slows down (eq. 10 with −d11 would speed it up)
    _, nu_dot = dynamics(np.zeros(3), np.array([0.5, 0.0, 0.0]), np.zeros(3), BLUE_LADY)
    assert nu_dot[0] == pytest.approx(-193.9 * 0.25 / (22934.4 + 730.5), rel=1e-12)


@pytest.mark.parametrize("speed", [0.3, 0.5, 0.8, 1.0])
def test_steady_state_speed_map(speed):
    plant = BlueLadyPlant(initial=PlantState(u_m_s=0.7 * speed, propeller=speed_map(speed)))
    plant.set_command(0.0, speed_map(speed))
    plant.advance(700.0)
    assert plant.state.u_m_s == pytest.approx(speed, abs=1e-5)
    assert plant.state.v_m_s == 0.0 and plant.state.r_rad_s == 0.0
    assert plant.steady_state_propeller(speed) == pytest.approx(speed_map(speed), rel=1e-12)


def test_rk4_plant_agrees_with_an_adaptive_solver_through_a_rudder_manoeuvre():
    env = Environment(wind_speed_m_s=3.0, wind_from_deg=200.0, current_speed_m_s=0.1, current_to_deg=60.0)
    start = PlantState(north_m=5.0, east_m=-3.0, psi_rad=0.3, u_m_s=0.5, propeller=230.8)
    plant = BlueLadyPlant(environment=env, initial=start)
    n_cmd = speed_map(0.8)
    plant.set_command(20.0, n_cmd)
    while plant.t_s < 60.0 - 1e-9:
        plant.advance(min(0.07, 60.0 - plant.t_s))  # a control rate that is not a multiple of step_s
    plant.set_command(-20.0, n_cmd)
    while plant.t_s < 120.0 - 1e-9:
        plant.advance(min(0.07, 120.0 - plant.t_s))

    # the reference: actuators written out independently, hull from sim.blue_lady.dynamics
    def rudder_deg(t):
        if t < 60.0:
            return min(RUDDER_RATE_DEG_S * t, 20.0)
        return max(20.0 - RUDDER_RATE_DEG_S * (t - 60.0), -20.0)

    def propeller(t):
        return n_cmd + (230.8 - n_cmd) * math.exp(-t / PROPELLER_TIME_CONSTANT_S)

    current_north, current_east = 0.1 * math.cos(math.radians(60)), 0.1 * math.sin(math.radians(60))

    def rhs(t, x):
        nu_c = current_in_body(x[2], current_north, current_east)
        tau = np.add(propulsion_forces(math.radians(rudder_deg(t)), propeller(t), x[3] - nu_c[0]),
                     env.wind_forces(x[2], x[3], x[4]))
        eta_dot, nu_dot = dynamics(x[:3], x[3:], tau, BLUE_LADY, nu_c)
        return np.concatenate([eta_dot, nu_dot])

    x = np.array([5.0, -3.0, 0.3, 0.5, 0.0, 0.0])
    kinks = [0.0, 20.0 / RUDDER_RATE_DEG_S, 60.0, 60.0 + 40.0 / RUDDER_RATE_DEG_S, 120.0]
    for t0, t1 in zip(kinks[:-1], kinks[1:]):
        x = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-10, atol=1e-12).y[:, -1]

    final = plant.state
    assert plant.t_s == pytest.approx(120.0, abs=1e-12)
    assert abs(final.north_m - x[0]) < 1e-4 and abs(final.east_m - x[1]) < 1e-4
    assert math.remainder(final.psi_rad - x[2], math.tau) == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose([final.u_m_s, final.v_m_s, final.r_rad_s], x[3:], atol=1e-7)
    assert math.hypot(final.north_m - 5.0, final.east_m + 3.0) > 30.0  # it did go somewhere
    assert final.rudder_deg == pytest.approx(-20.0, abs=1e-12)


def test_time_is_exact_and_the_grid_does_not_matter():
    coarse = BlueLadyPlant(initial=PlantState(u_m_s=0.5, propeller=230.8))
    fine = BlueLadyPlant(initial=PlantState(u_m_s=0.5, propeller=230.8))
    for plant in (coarse, fine):
        plant.set_command(15.0, 300.0)
    coarse.advance(10.0)
    for _ in range(200):
        fine.advance(0.05)  # 2 steps of 0.02 and one of 0.01 each time
    assert coarse.t_s == 10.0
    assert fine.t_s == pytest.approx(10.0, abs=1e-12)
    a, b = coarse.state, fine.state
    assert abs(a.north_m - b.north_m) < 1e-8 and abs(a.psi_rad - b.psi_rad) < 1e-10
    assert a.rudder_deg == pytest.approx(b.rudder_deg, abs=1e-12)
    plant = BlueLadyPlant(t_s=3.0)
    plant.advance(0.0)
    plant.advance(0.013)
    assert plant.t_s == 3.0 + 0.013
    with pytest.raises(ValueError):
        plant.advance(-0.1)


def test_rudder_rate_limit_and_saturation():
    plant = BlueLadyPlant(initial=PlantState(u_m_s=0.5, propeller=230.8))
    plant.set_command(50.0, 230.8)  # beyond the ±35° stops
    plant.advance(1.0)
    assert plant.truth().rudder_deg == pytest.approx(RUDDER_RATE_DEG_S, abs=1e-9)
    plant.advance(1.0)
    assert plant.truth().rudder_deg == pytest.approx(2 * RUDDER_RATE_DEG_S, abs=1e-9)
    plant.advance(10.0)
    assert plant.truth().rudder_deg == pytest.approx(35.0, abs=1e-12)
    plant.set_command(-90.0, 230.8)
    plant.advance(0.5)
    assert plant.truth().rudder_deg == pytest.approx(35.0 - 0.5 * RUDDER_RATE_DEG_S, abs=1e-9)
    plant.advance(20.0)
    assert plant.truth().rudder_deg == pytest.approx(-35.0, abs=1e-12)
    plant.set_command(-33.0, 230.8)  # a small move completes inside one step, exactly
    plant.advance(0.2)
    assert plant.truth().rudder_deg == pytest.approx(-33.0, abs=1e-12)


def test_propeller_lag_and_limits():
    config = ActuatorConfig()
    plant = BlueLadyPlant(initial=PlantState(u_m_s=0.5, propeller=230.8))
    plant.set_command(0.0, 318.4)
    plant.advance(0.37)
    expected = 318.4 + (230.8 - 318.4) * math.exp(-0.37 / PROPELLER_TIME_CONSTANT_S)
    assert plant.truth().propeller == pytest.approx(expected, rel=1e-12)
    plant.set_command(0.0, 5000.0)
    plant.advance(30.0)
    assert plant.truth().propeller == pytest.approx(config.propeller_max, abs=1e-6)
    plant.set_command(0.0, -5000.0)
    plant.advance(30.0)
    assert plant.truth().propeller == pytest.approx(config.propeller_min, abs=1e-6)


def test_positive_rudder_turns_the_bow_to_port():
    runs = {}
    for rudder in (10.0, -10.0):
        plant = BlueLadyPlant(initial=PlantState(u_m_s=0.5, propeller=230.8))
        plant.set_command(rudder, 230.8)
        plant.advance(60.0)
        runs[rudder] = plant.truth()
    port = runs[10.0]
    assert port.psi_deg < -5.0 and port.r_deg_s < 0.0 and port.east_m < 0.0
    starboard = runs[-10.0]  # the hull is symmetric: the mirror image
    assert starboard.psi_deg == pytest.approx(-port.psi_deg, abs=1e-9)
    assert starboard.east_m == pytest.approx(-port.east_m, abs=1e-9)


def test_a_boat_at_rest_in_the_water_drifts_exactly_with_the_current():
    env = Environment(current_speed_m_s=0.2, current_to_deg=135.0)
    vn, ve = 0.2 * math.cos(math.radians(135)), 0.2 * math.sin(math.radians(135))
    psi = math.radians(30.0)
    nu_c = current_in_body(psi, vn, ve)  # at rest relative to the water
    plant = BlueLadyPlant(environment=env, initial=PlantState(
        psi_rad=psi, u_m_s=nu_c[0], v_m_s=nu_c[1], propeller=SPEED_MAP_OFFSET))  # zero-thrust propeller
    plant.advance(100.0)
    truth = plant.truth()
    assert truth.north_m == pytest.approx(100.0 * vn, abs=1e-9)
    assert truth.east_m == pytest.approx(100.0 * ve, abs=1e-9)
    assert truth.psi_deg == pytest.approx(30.0, abs=1e-9)
    assert truth.speed_over_ground_m_s == pytest.approx(0.2, abs=1e-12)
    assert truth.course_over_ground_deg == pytest.approx(135.0, abs=1e-9)


def test_a_boat_at_rest_over_ground_is_carried_off_by_the_current():
    plant = BlueLadyPlant(environment=Environment(current_speed_m_s=0.2, current_to_deg=90.0),
                          initial=PlantState(propeller=SPEED_MAP_OFFSET))
    speeds = []
    for _ in range(6):
        plant.advance(50.0)
        speeds.append(plant.truth().speed_over_ground_m_s)
    assert all(later > earlier for earlier, later in zip(speeds, speeds[1:]))
    assert 0.1 < speeds[-1] < 0.2
    truth = plant.truth()
    assert truth.course_over_ground_deg == pytest.approx(90.0, abs=1e-6)
    assert truth.east_m > 10.0 and abs(truth.north_m) < 1e-6


def test_wind_force_signs_and_size():
    beam_from_port = Environment(wind_speed_m_s=4.0, wind_from_deg=270.0)
    x, y, n = beam_from_port.wind_forces(0.0, 0.0, 0.0)  # heading north, wind from the west
    # ½ ρ_a V² C_Y A_L = 0.5 × 1.225 × 16 × 0.8 × 5.5 (areas chosen in sim.environment)
    assert y == pytest.approx(43.12, rel=1e-9)
    assert abs(x) < 1e-12 and abs(n) < 1e-9
    head = Environment(wind_speed_m_s=4.0, wind_from_deg=0.0).wind_forces(0.0, 0.0, 0.0)
    assert head[0] == pytest.approx(-0.5 * 1.225 * 16 * 0.6 * 2.0, rel=1e-9) and abs(head[1]) < 1e-12
    # the north wind seen from a boat heading east is on its port beam: body +Y, to starboard = south
    assert Environment(wind_speed_m_s=4.0, wind_from_deg=0.0).wind_forces(math.pi / 2, 0.0, 0.0)[1] \
        == pytest.approx(43.12, rel=1e-9)
    # heading west, the same wind is on the starboard beam: body −Y, to port = south again
    assert Environment(wind_speed_m_s=4.0, wind_from_deg=0.0).wind_forces(-math.pi / 2, 0.0, 0.0)[1] \
        == pytest.approx(-43.12, rel=1e-9)
    # a following wind at the boat's own speed: no relative wind, no load
    assert Environment(wind_speed_m_s=1.0, wind_from_deg=180.0).wind_forces(0.0, 1.0, 0.0) \
        == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("wind_from_deg, north_sign, east_sign",
                         [(270.0, 0, 1), (90.0, 0, -1), (0.0, -1, 0), (180.0, 1, 0)])
def test_wind_pushes_the_boat_downwind(wind_from_deg, north_sign, east_sign):
    plant = BlueLadyPlant(environment=Environment(wind_speed_m_s=4.0, wind_from_deg=wind_from_deg),
                          initial=PlantState(propeller=SPEED_MAP_OFFSET))
    plant.advance(60.0)
    truth = plant.truth()
    for displacement, sign in ((truth.north_m, north_sign), (truth.east_m, east_sign)):
        if sign == 0:
            assert abs(displacement) < 1e-9
        else:
            assert sign * displacement > 0.5
    assert truth.psi_deg == pytest.approx(0.0, abs=1e-9)


def test_truth_units_and_wrapping():
    plant = BlueLadyPlant(initial=PlantState(north_m=1.0, east_m=2.0, psi_rad=math.pi / 2 + 4 * math.pi,
                                             u_m_s=0.4, v_m_s=0.3, r_rad_s=0.01, rudder_deg=-7.0,
                                             propeller=200.0), t_s=12.5)
    truth = plant.truth()
    assert truth.t_s == 12.5 and (truth.north_m, truth.east_m) == (1.0, 2.0)
    assert truth.psi_deg == pytest.approx(90.0, abs=1e-9)
    assert truth.r_deg_s == pytest.approx(math.degrees(0.01), rel=1e-12)
    assert truth.speed_over_ground_m_s == pytest.approx(0.5, rel=1e-12)
    # heading east, surging east at 0.4 and swaying south (starboard) at 0.3
    assert truth.course_over_ground_deg == pytest.approx(math.degrees(math.atan2(0.4, -0.3)), abs=1e-9)
    assert (truth.rudder_deg, truth.propeller) == (-7.0, 200.0)
    plant.advance(0.02)
    assert -math.pi <= plant.state.psi_rad <= math.pi


def test_the_plant_stays_on_python_floats_in_the_lake_weather():
    # numpy scalars from the weather's noise would make every RK4 operation several times slower
    # (same values); the plant and its truth must stay plain floats with every process on
    env = Environment(wind_speed_m_s=4.0, wind_from_deg=30.0, current_speed_m_s=0.05, current_to_deg=200.0,
                      gust_sigma_m_s=1.0, wind_direction_sigma_deg=5.0, current_sigma_m_s=0.02,
                      wave_sway_sigma_n=10.0, wave_yaw_sigma_nm=20.0, drift_sway_sigma_n=2.0,
                      drift_yaw_sigma_nm=5.0)
    plant = BlueLadyPlant(environment=env, initial=PlantState(u_m_s=0.5, propeller=speed_map(0.5)),
                          weather_rng=np.random.default_rng(4))
    plant.set_command(10.0, speed_map(0.6))
    plant.advance(2.0)
    values = [getattr(held, field.name) for held in (plant.weather.sample, plant.state, plant.truth())
              for field in dataclasses.fields(held)]
    assert {type(value) for value in values} == {float}


def derivative_arguments(count: int, seed: int, zero_thrust: float) -> list[list[float]]:
    """(ψ, u, v, r, rudder, propeller) spread over the plant's range; two in three with some set to
    ±0.0 or zero thrust (at rest, straight, midships: where a sign of zero could differ)."""
    rng, arguments = np.random.default_rng(seed), []
    for i in range(count):
        values = rng.uniform([-4.0, -0.5, -0.3, -0.05, -0.6, 0.0], [4.0, 1.5, 0.3, 0.05, 0.6, 600.0])
        args = [float(x) for x in values]
        if i % 3:
            for k in rng.choice(6, size=int(rng.integers(1, 6)), replace=False):
                args[k] = zero_thrust if k == 5 else float(rng.choice([0.0, -0.0]))
        arguments.append(args)
    return arguments


@pytest.mark.parametrize("current_speed_m_s", [0.0, 0.2])
def test_the_constant_current_right_hand_side_gives_state_derivative_bit_for_bit(current_speed_m_s):
    # the RK4 runs sim.plant_rhs's closures without wind or weather: the same floats, not close ones
    environment = Environment(current_speed_m_s=current_speed_m_s, current_to_deg=200.0)
    plant = BlueLadyPlant(environment=environment)
    current = environment.current_ned_m_s()
    bound = constant_derivative(plant.hull, hull_terms(plant.hull), plant.actuators.propulsion, *current)
    for args in derivative_arguments(600, 11, plant.actuators.propulsion.zero_thrust_propeller):
        assert [x.hex() for x in bound(*args)] == [x.hex() for x in plant.state_derivative(*args)], args
    assert BlueLadyPlant(environment=Environment(wind_speed_m_s=3.0))._derivative is None


def test_a_whole_step_is_the_general_paths_step():
    # advance(step_s), the lockstep loop's call, skips the split into whole steps and a remainder:
    # a duration a hair longer takes the general path through the same one step (the hair is below
    # the remainder the plant integrates), so the states agree bit for bit
    fast, general = (BlueLadyPlant(step_s=0.05, initial=PlantState(u_m_s=0.8, propeller=speed_map(0.8)))
                     for _ in range(2))
    for k in range(400):
        for plant in (fast, general):
            plant.set_command(25.0 * math.sin(k / 30.0), speed_map(0.8) + 80.0 * math.cos(k / 70.0))
        fast.advance(0.05)
        general.advance(0.05 + 1e-13)
        assert [float(x).hex() for x in dataclasses.astuple(fast.state)] == \
            [float(x).hex() for x in dataclasses.astuple(general.state)]
    assert fast.t_s == pytest.approx(20.0) and general.t_s == pytest.approx(20.0)
