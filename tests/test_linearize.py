"""Linear models of the Blue Lady against the paper's Tables 2–3 and worked numbers (Tomera 2016)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from sim.actuators import BLUE_LADY_PROPULSION, bilinear_thrust_coefficients, propeller_thrust
from sim.blue_lady import BLUE_LADY, hull_terms
from sim.linearize import (
    TABLE3,
    LinearDerivatives,
    derivatives_from_hull,
    linearize_plant,
    nomoto_first_order,
    nomoto_second_order,
    sway_yaw_matrices,
    yaw_rate_transfer_function,
)
from sim.plant import BlueLadyPlant

U0 = 0.5  # m/s, the design speed of Table 3

# Tomera 2016, Table 3 (u0 = 0.5 m/s, δ in rad)
TABLE3_LITERAL = {"X_u": -97.2, "Y_v": -1192.9, "Y_r": 3970.1, "N_v": 196.2, "N_r": -27910.80,
                  "Y_delta": -115.50, "N_delta": 471.70, "X_n": 1.96}
# Table 2 linearized at u0 = 0.5 (quasi-linear D(ν0), worked out by hand from Table 2)
FROM_TABLE2 = {"X_u": -96.95, "Y_v": -1175.45, "Y_r": 3920.95, "N_v": 0.0, "N_r": -27807.0}
# A1 from Table 2; A1 and B1 from Table 3 (eq. 17–19)
A1_TABLE2 = np.array([[0.06335, 1.01012], [-0.02087, -0.27371]])
A1_TABLE3 = np.array([[0.06097, 1.01234], [-0.02042, -0.27395]])
B1_TABLE3 = np.array([0.0074868, -0.0010798])
# r/δ from Table 3 (eq. 34): (−0.0010798 s − 0.0000870) / (s² + 0.21298 s + 0.0039684)
NUM_TABLE3 = np.array([-0.0010798, -0.0000870])
DEN_TABLE3 = np.array([1.0, 0.21298, 0.0039684])


def test_table3_is_the_papers():
    for name, value in TABLE3_LITERAL.items():
        assert getattr(TABLE3, name) == value


def test_hull_linearization_reproduces_the_worked_table2_numbers():
    derivs = derivatives_from_hull(BLUE_LADY, U0)
    for name, value in FROM_TABLE2.items():
        assert getattr(derivs, name) == pytest.approx(value, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("name", ["X_u", "Y_v", "Y_r", "N_r"])
def test_plant_linearization_matches_table3_within_two_percent(name):
    numeric = linearize_plant(BLUE_LADY, U0).derivatives
    assert getattr(numeric, name) == pytest.approx(TABLE3_LITERAL[name], rel=0.02)
    assert getattr(numeric, name) == pytest.approx(FROM_TABLE2[name], rel=1e-5)


def test_n_v_is_zero_because_table2_has_no_n_uv():
    # Table 3 prints N_v = 196.2, but the only |u|-proportional sway term in the yaw moment of Table 2
    # is N_|u|v = 0 (and N_|v|v = 0): no linearization of Table 2 can give a non-zero N_v.
    assert BLUE_LADY.N_uv == 0.0 and BLUE_LADY.N_vv == 0.0
    numeric = linearize_plant(BLUE_LADY, U0).derivatives
    assert abs(numeric.N_v) < 1e-6
    assert derivatives_from_hull(BLUE_LADY, U0).N_v == 0.0


def test_numerical_linearization_gives_the_control_derivatives():
    numeric = linearize_plant(BLUE_LADY, U0).derivatives
    assert numeric.Y_delta == pytest.approx(-115.50, rel=1e-6)
    assert numeric.N_delta == pytest.approx(471.70, rel=1e-6)
    assert numeric.X_n == pytest.approx(1.96, rel=1e-6)


def test_control_derivatives_scale_with_speed_squared():
    numeric = linearize_plant(BLUE_LADY, 0.8).derivatives
    assert numeric.Y_delta == pytest.approx(-115.50 * (0.8 / 0.5) ** 2, rel=1e-6)
    assert numeric.N_delta == pytest.approx(471.70 * (0.8 / 0.5) ** 2, rel=1e-6)


def test_linearize_accepts_a_plant_and_leaves_it_alone():
    plant = BlueLadyPlant()
    plant.set_command(5.0, 300.0)
    plant.advance(1.0)
    before = plant.state
    numeric = linearize_plant(plant, U0).derivatives
    assert plant.state == before
    assert numeric.Y_v == pytest.approx(-1175.45, rel=1e-5)


def test_surge_perturbation_derivatives_are_reported_beside_the_quasi_linear_x_u():
    lin = linearize_plant(BLUE_LADY, U0)
    # hull tangent: d(−X_|u|u u|u|)/du = −2 X_|u|u u0 = −193.9, twice the quasi-linear X_u
    assert lin.surge_hull_tangent == pytest.approx(-193.9, rel=1e-6)
    assert lin.surge_hull_tangent == pytest.approx(2.0 * lin.derivatives.X_u, rel=1e-6)
    # thrust falls with speed: ∂T/∂u = −T_nu (n0 − b), n0 − b = 292 u0 = 146
    t_nu = BLUE_LADY_PROPULSION.thrust_nu
    assert lin.surge_thrust_tangent == pytest.approx(-t_nu * 146.0, rel=1e-9)
    m11 = 22934.4 + 730.5  # m − X_u̇, Table 2
    assert lin.nu_jacobian[0, 0] == pytest.approx((-193.9 - t_nu * 146.0) / m11, rel=1e-6)
    assert lin.propeller0 == pytest.approx(292.0 * U0 + 84.8, rel=1e-12)


def test_bilinear_thrust_coefficients_meet_both_conditions():
    t_nn, t_nu = bilinear_thrust_coefficients()
    assert t_nn == pytest.approx(0.01115, rel=1e-3)
    assert t_nu == pytest.approx(2.592, rel=1e-3)
    for speed in (0.2, 0.5, 0.8, 1.3):  # (a): thrust at n = f(u) balances X_|u|u u²
        assert propeller_thrust(292.0 * speed + 84.8, speed) == pytest.approx(193.9 * speed**2, rel=1e-9)
    step = 1e-4  # (b): ∂T/∂n = X_n at u0
    slope = (propeller_thrust(230.8 + step, U0) - propeller_thrust(230.8 - step, U0)) / (2 * step)
    assert slope == pytest.approx(1.96, rel=1e-7)


def test_a1_from_table2_through_the_plant_jacobian():
    lin = linearize_plant(BLUE_LADY, U0)
    a1_plant = lin.nu_jacobian[1:, 1:]
    a1_hull, b1_hull = sway_yaw_matrices(derivatives_from_hull(BLUE_LADY, U0), BLUE_LADY, U0)
    np.testing.assert_allclose(a1_plant, A1_TABLE2, atol=6e-6)
    np.testing.assert_allclose(a1_hull, A1_TABLE2, atol=6e-6)
    np.testing.assert_allclose(lin.input_jacobian[1:, 0], B1_TABLE3, rtol=1e-4)
    np.testing.assert_allclose(b1_hull, B1_TABLE3, rtol=1e-4)
    # sway-yaw decouples from surge at v = r = 0
    assert np.all(lin.nu_jacobian[0, 1:] == 0.0) and np.all(lin.nu_jacobian[1:, 0] == 0.0)


def test_plant_jacobian_matches_the_davidson_schiff_model_at_another_speed():
    lin = linearize_plant(BLUE_LADY, 0.8)
    a1, b1 = sway_yaw_matrices(lin.derivatives, BLUE_LADY, 0.8)
    np.testing.assert_allclose(a1, lin.nu_jacobian[1:, 1:], rtol=1e-6)
    np.testing.assert_allclose(b1, lin.input_jacobian[1:, 0], rtol=1e-6)


def test_a1_b1_from_table3():
    a1, b1 = sway_yaw_matrices(TABLE3, BLUE_LADY, U0)
    np.testing.assert_allclose(a1, A1_TABLE3, atol=6e-6)
    np.testing.assert_allclose(b1, B1_TABLE3, rtol=1e-4)
    assert b1.shape == (2,)


def test_yaw_rate_transfer_function_table3():
    a1, b1 = sway_yaw_matrices(TABLE3, BLUE_LADY, U0)
    num, den = yaw_rate_transfer_function(a1, b1)
    np.testing.assert_allclose(num, NUM_TABLE3, rtol=2e-3)
    np.testing.assert_allclose(den, DEN_TABLE3, rtol=2e-4)
    # independent: scipy's state-space to transfer function, output r
    ss_num, ss_den = signal.ss2tf(a1, b1[:, None], np.array([[0.0, 1.0]]), np.zeros((1, 1)))
    np.testing.assert_allclose(np.ravel(ss_num)[1:], num, rtol=1e-9)
    np.testing.assert_allclose(ss_den, den, rtol=1e-9)


def test_nomoto_models_table3():
    a1, b1 = sway_yaw_matrices(TABLE3, BLUE_LADY, U0)
    gain, t1, t2, t3 = nomoto_second_order(a1, b1)
    assert t1 == pytest.approx(48.47, abs=0.01)
    assert t2 == pytest.approx(5.20, abs=0.01)
    assert t3 == pytest.approx(12.41, abs=0.01)
    assert abs(gain) == pytest.approx(0.02193, abs=1e-5)
    assert gain < 0.0  # positive δ turns the bow to port: r < 0
    gain1, t = nomoto_first_order(a1, b1)
    assert gain1 == gain
    assert t == pytest.approx(41.26, abs=0.01)
    assert 1.0 / t == pytest.approx(0.0242, abs=1e-4)


def test_nomoto_form_reproduces_the_transfer_function():
    a1, b1 = sway_yaw_matrices(derivatives_from_hull(BLUE_LADY, U0), BLUE_LADY, U0)
    num, den = yaw_rate_transfer_function(a1, b1)
    gain, t1, t2, t3 = nomoto_second_order(a1, b1)
    # K (1 + T3 s) / ((1 + T1 s)(1 + T2 s)), normalized to a monic denominator
    np.testing.assert_allclose([gain * t3 / (t1 * t2), gain / (t1 * t2)], num, rtol=1e-9)
    np.testing.assert_allclose([1.0, (t1 + t2) / (t1 * t2), 1.0 / (t1 * t2)], den, rtol=1e-9)


def test_nomoto_rejects_oscillatory_poles():
    with pytest.raises(ValueError):
        nomoto_second_order(np.array([[0.0, 1.0], [-1.0, -0.1]]), np.array([0.0, 1.0]))


def test_sway_yaw_uses_the_hull_mass_matrix():
    derivs = LinearDerivatives(X_u=0, Y_v=0, Y_r=0, N_v=0, N_r=0, Y_delta=-1.0, N_delta=0.0, X_n=0)
    _, b1 = sway_yaw_matrices(derivs, BLUE_LADY, U0)
    m = hull_terms(BLUE_LADY).mass_matrix
    np.testing.assert_allclose(m[1:, 1:] @ b1, [1.0, 0.0], atol=1e-15)
    assert math.isclose(m[1, 1], 22934.4 + 18961.8)
