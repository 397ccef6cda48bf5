"""Estimators (hil/core/estimator.py): gains, noise statistics against theory, wrap, gaps, GST sigmas.

Error bounds are not guessed: for a stationary per-axis gain L at measurement interval T the posterior
error obeys e⁺ ← (I − L H)(F e⁺ − d) + L n (d: what a constant-velocity model misses, [aT²/2, aT] for
an acceleration a; n: measurement noise). Its covariance solves P = A P Aᵀ + σ² L Lᵀ with
A = (I − L H) F, and a constant a leaves the bias −(I − A)⁻¹ (I − L H) d. The tests compute both from
the gain and check the simulated errors against them.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are, solve_discrete_lyapunov

from hil.base.frames import ground_to_body_m_s, rotation_body_to_ned, wrap_deg
from hil.core.estimator import (
    PAPER_GAIN,
    PAPER_NOISE_RATIO_PER_S3,
    FilterpyKalman,
    PaperKalman,
    constant_velocity_gain,
    noise_ratio_for_position_gain,
    paper_gain,
)

PRINTED_L = (0.07945, 0.36869)  # Tomera 2016, eq. 49
H = np.array([[1.0, 0.0]])

# Synthetic steady turn: constant body velocities (the brief's 0.8 m/s experiment speed, a small
# sway, a gentle 0.5 deg/s turn), starting at 170 deg so that the heading crosses ±180 and later 0.
U, V, R_DEG_S, PSI0_DEG = 0.8, 0.04, 0.5, 170.0
DGPS_INTERVAL_S, DGPS_SIGMA_M = 0.5, 0.5      # 2 Hz, σ 0.5 m (brief of this test)
GYRO_INTERVAL_S, GYRO_SIGMA_DEG = 0.1, 0.1    # 10 Hz, σ 0.1°
DURATION_S, WARM_UP_S = 760.0, 60.0


def turn_truth(t_s: float) -> tuple[float, float, float]:
    """Exact (north, east, ψ deg) of the steady turn: η̇ = R(ψ) ν with constant ν integrates in closed form."""
    omega = math.radians(R_DEG_S)
    psi = math.radians(PSI0_DEG) + omega * t_s
    psi0 = math.radians(PSI0_DEG)
    north = (U * math.sin(psi) + V * math.cos(psi) - U * math.sin(psi0) - V * math.cos(psi0)) / omega
    east = (-U * math.cos(psi) + V * math.sin(psi) + U * math.cos(psi0) - V * math.sin(psi0)) / omega
    return north, east, wrap_deg(math.degrees(psi))


def axis_error_theory(gain: tuple[float, float], interval_s: float, sigma: float,
                      accel: float) -> tuple[np.ndarray, np.ndarray]:
    """(bias, covariance) of the posterior [position, rate] error of one axis (module docstring)."""
    f = np.array([[1.0, interval_s], [0.0, 1.0]])
    l_col = np.array(gain).reshape(2, 1)
    i_lh = np.eye(2) - l_col @ H
    a = i_lh @ f
    cov = solve_discrete_lyapunov(a, sigma ** 2 * (l_col @ l_col.T))
    d = np.array([accel * interval_s ** 2 / 2.0, accel * interval_s])
    bias = -np.linalg.solve(np.eye(2) - a, i_lh @ d)
    return bias, cov


def steady_kalman_gain(interval_s: float, accel_psd: float, sigma: float) -> tuple[float, float]:
    """Independent DARE for a CV axis with continuous white acceleration (density accel_psd)."""
    t = interval_s
    f = np.array([[1.0, t], [0.0, 1.0]])
    q = accel_psd * np.array([[t ** 3 / 3, t ** 2 / 2], [t ** 2 / 2, t]])
    p = solve_discrete_are(f.T, H.T, q, np.array([[sigma ** 2]]))
    k = (p @ H.T / (H @ p @ H.T + sigma ** 2)).ravel()
    return float(k[0]), float(k[1])


def sail_turn(estimator, seed: int):
    """Feed the turn to an estimator at a 10 Hz loop; errors at the DGPS instants (u, v) and at every
    gyro instant (ψ, r), after the warm-up."""
    rng = np.random.default_rng(seed)
    ticks = int(round(DURATION_S / GYRO_INTERVAL_S))
    per_fix = int(round(DGPS_INTERVAL_S / GYRO_INTERVAL_S))
    uv_err, psi_err, r_err, psi_est = [], [], [], []
    for k in range(ticks + 1):
        t = k * GYRO_INTERVAL_S
        north, east, psi = turn_truth(t)
        estimator.predict(t)
        if k % per_fix == 0:
            estimator.update_position(t, north + DGPS_SIGMA_M * rng.normal(),
                                      east + DGPS_SIGMA_M * rng.normal(), DGPS_SIGMA_M, DGPS_SIGMA_M)
        estimator.update_heading(t, wrap_deg(psi + GYRO_SIGMA_DEG * rng.normal()))
        est = estimator.estimate()
        if t < WARM_UP_S:
            continue
        if k % per_fix == 0:
            uv_err.append((est.u_m_s - U, est.v_m_s - V))
        psi_err.append(wrap_deg(est.psi_deg - psi))
        r_err.append(est.r_deg_s - R_DEG_S)
        psi_est.append(est.psi_deg)
    return np.array(uv_err), np.array(psi_err), np.array(r_err), np.array(psi_est)


def check_turn(estimator, position_gain, heading_gain, seed: int) -> None:
    uv_err, psi_err, r_err, psi_est = sail_turn(estimator, seed)
    # lateral acceleration of the steady turn r·u (body y); the rate error bias is −b·a per axis,
    # so in the body frame the v bias is b_rate · r·u with the sign of the theory's bias
    accel = math.radians(R_DEG_S) * U
    bias, cov = axis_error_theory(position_gain, DGPS_INTERVAL_S, DGPS_SIGMA_M, accel)
    v_bias_expected = bias[1]
    u_bias_expected = -bias[1] * V / U  # longitudinal acceleration −r v
    rate_sd = math.sqrt(cov[1, 1])
    assert np.mean(uv_err[:, 1]) == pytest.approx(v_bias_expected,
                                                  abs=0.25 * rate_sd + 0.1 * abs(v_bias_expected))
    assert np.mean(uv_err[:, 0]) == pytest.approx(u_bias_expected, abs=0.25 * rate_sd)
    for column in (0, 1):
        sd = np.std(uv_err[:, column])
        assert 0.75 * rate_sd < sd < 1.25 * rate_sd, (column, sd, rate_sd)
    # heading: constant r is exactly a constant-velocity axis, no bias
    _, cov_h = axis_error_theory(heading_gain, GYRO_INTERVAL_S, GYRO_SIGMA_DEG, 0.0)
    assert abs(np.mean(r_err)) < 0.25 * math.sqrt(cov_h[1, 1])
    assert 0.75 * math.sqrt(cov_h[1, 1]) < np.std(r_err) < 1.25 * math.sqrt(cov_h[1, 1])
    assert 0.75 * math.sqrt(cov_h[0, 0]) < np.std(psi_err) < 1.25 * math.sqrt(cov_h[0, 0])
    # the turn went through ±180 and 0 without a jump: consecutive estimates differ by about r·dt
    steps = np.array([wrap_deg(b - a) for a, b in zip(psi_est[:-1], psi_est[1:])])
    assert np.max(np.abs(steps - R_DEG_S * GYRO_INTERVAL_S)) < 0.5
    assert np.min(psi_est) < -170.0 and np.max(psi_est) > 170.0 and np.min(np.abs(psi_est)) < 1.0


# -- the paper's gain ------------------------------------------------------------------------------

def test_printed_gain_is_used_at_the_paper_interval() -> None:
    assert PAPER_GAIN == PRINTED_L
    assert paper_gain(0.1) == PRINTED_L


def test_noise_ratio_reproduces_the_printed_position_gain_at_0p1_s() -> None:
    q = noise_ratio_for_position_gain(PRINTED_L[0], 0.1)
    assert q == pytest.approx(PAPER_NOISE_RATIO_PER_S3, rel=1e-6)
    assert constant_velocity_gain(0.1, q)[0] == pytest.approx(PRINTED_L[0], rel=1e-6)
    # the same DARE done independently here
    assert steady_kalman_gain(0.1, q, 1.0) == pytest.approx(constant_velocity_gain(0.1, q), rel=1e-9)


def test_no_noise_ratio_gives_both_printed_components() -> None:
    # why only L1 is matched: over nine decades of q, L never gets within 50 % on both components
    worst = []
    for q in np.logspace(-6, 3, 200):
        l1, l2 = constant_velocity_gain(0.1, q)
        worst.append(max(abs(l1 / PRINTED_L[0] - 1.0), abs(l2 / PRINTED_L[1] - 1.0)))
    assert min(worst) > 0.5


def test_gain_for_a_2hz_dgps_is_the_steady_kalman_gain_at_0p5_s() -> None:
    assert paper_gain(0.5) == pytest.approx(steady_kalman_gain(0.5, PAPER_NOISE_RATIO_PER_S3, 1.0), rel=1e-9)
    assert paper_gain(0.5) == pytest.approx((0.2418, 0.0667), abs=1e-4)


@pytest.mark.parametrize("interval_s", [0.05, 0.1, 0.5, 2.0])
def test_filtered_form_is_stable(interval_s: float) -> None:
    gain = np.array(paper_gain(interval_s)).reshape(2, 1)
    a = (np.eye(2) - gain @ H) @ np.array([[1.0, interval_s], [0.0, 1.0]])
    assert np.max(np.abs(np.linalg.eigvals(a))) < 1.0
    assert np.linalg.det(a) == pytest.approx(1.0 - gain[0, 0])


# -- recovery on a noisy turn -------------------------------------------------------------------------

def test_paper_kalman_recovers_the_turn() -> None:
    est = PaperKalman(sample_time_s=0.1, position_interval_s=DGPS_INTERVAL_S,
                      heading_interval_s=GYRO_INTERVAL_S)
    assert est.position_gain == paper_gain(DGPS_INTERVAL_S) and est.heading_gain == PRINTED_L
    check_turn(est, est.position_gain, est.heading_gain, seed=11)


def test_paper_kalman_measures_each_sensors_interval_through_jitter() -> None:
    est = PaperKalman(sample_time_s=0.1)
    assert est.position_gain is None and est.position_interval_s is None
    rng = np.random.default_rng(2)
    for k in range(0, 101):
        t = k * 0.1 + rng.uniform(-0.003, 0.003)  # receive-time jitter of a few ms
        est.predict(t)
        if k % 5 == 0:
            est.update_position(t, 0.0, 0.0)
        est.update_heading(t, 0.0)
    assert est.position_interval_s == pytest.approx(0.5) and est.heading_interval_s == pytest.approx(0.1)
    assert est.position_gain == paper_gain(0.5)
    assert est.heading_gain == PRINTED_L
    # a setting wins over measuring
    assert PaperKalman(position_interval_s=1.0).position_gain == paper_gain(1.0)


def test_filterpy_kalman_recovers_the_turn() -> None:
    est = FilterpyKalman()
    position_gain = steady_kalman_gain(DGPS_INTERVAL_S, est.position_accel_psd_m2_s3, DGPS_SIGMA_M)
    heading_gain = steady_kalman_gain(GYRO_INTERVAL_S, est.heading_accel_psd_deg2_s3, est.heading_sigma_deg)
    check_turn(est, position_gain, heading_gain, seed=12)


@pytest.mark.parametrize("make", [PaperKalman, FilterpyKalman])  # PaperKalman measures its intervals
def test_errors_are_small_enough_to_steer_by(make) -> None:
    # absolute sanity: with σ 0.5 m at 2 Hz the sway estimate is good to a few cm/s. Theory above for
    # this turn: rate σ 0.051 m/s and v bias −0.024 m/s with the paper-derived gain, 0.034 and −0.031
    # with the filterpy defaults (RMS 0.057, 0.047); r σ 0.095 deg/s with the printed L at 10 Hz.
    uv_err, psi_err, r_err, _ = sail_turn(make(), seed=3)
    assert np.sqrt(np.mean(uv_err ** 2, axis=0)).max() < 0.08
    assert np.sqrt(np.mean(psi_err ** 2)) < 0.1
    assert np.sqrt(np.mean(r_err ** 2)) < 0.15


# -- wrap, initialisation, gaps ---------------------------------------------------------------------

@pytest.mark.parametrize("make", [PaperKalman, FilterpyKalman])
def test_noise_free_turn_through_south_and_north_is_exact(make) -> None:
    est = make()
    for k in range(0, 8001):  # 800 s at 10 Hz: 400 deg of turn from 170 deg
        t = k * 0.1
        north, east, psi = turn_truth(t)
        est.predict(t)
        est.update_position(t, north, east)
        est.update_heading(t, psi)
        if t > 200.0:
            e = est.estimate()
            assert e.r_deg_s == pytest.approx(R_DEG_S, abs=1e-6)
            assert wrap_deg(e.psi_deg - psi) == pytest.approx(0.0, abs=1e-6)
            assert -180.0 < e.psi_deg <= 180.0


@pytest.mark.parametrize("make", [PaperKalman, FilterpyKalman])
def test_no_estimate_before_both_a_fix_and_a_heading(make) -> None:
    est = make()
    assert est.estimate() is None
    est.predict(1.0)
    est.update_position(1.0, 10.0, 20.0)
    assert est.estimate() is None and not est.initialised
    est.update_heading(1.1, 90.0)
    e = est.estimate()
    assert est.initialised
    assert (e.north_m, e.east_m, e.psi_deg) == (10.0, 20.0, 90.0)
    assert (e.u_m_s, e.v_m_s, e.r_deg_s) == (0.0, 0.0, 0.0)
    est.reset()
    assert est.estimate() is None


@pytest.mark.parametrize("make", [PaperKalman, FilterpyKalman])
def test_body_velocities_follow_eq_48(make) -> None:
    # heading east (ψ = 90) while moving 0.3 m/s north and 0.7 m/s east: R(ψ)ᵀ gives u = ẏ, v = −ẋ
    est = make()
    for k in range(3001):
        t = k * 0.1
        est.predict(t)
        est.update_position(t, 0.3 * t, 0.7 * t)
        est.update_heading(t, 90.0)
    e = est.estimate()
    assert e.u_m_s == pytest.approx(0.7, abs=1e-6)
    assert e.v_m_s == pytest.approx(-0.3, abs=1e-6)


@pytest.mark.parametrize("make", [PaperKalman, FilterpyKalman])
def test_long_gap_is_predicted_in_one_step(make) -> None:
    # converge on a straight line at 0.8 m/s on course 30 deg, heading turning at 0.5 deg/s, then 60 s
    # without any measurement: one predict must land where the motion takes the boat, through ±180
    est = make()
    vn, ve = 0.8 * math.cos(math.radians(30.0)), 0.8 * math.sin(math.radians(30.0))
    for k in range(0, 3001):
        t = k * 0.1
        est.predict(t)
        est.update_position(t, vn * t, ve * t)
        est.update_heading(t, wrap_deg(160.0 + 0.5 * t))
    est.predict(360.0)
    e = est.estimate()
    assert e.north_m == pytest.approx(vn * 360.0, abs=1e-4)
    assert e.east_m == pytest.approx(ve * 360.0, abs=1e-4)
    assert e.psi_deg == pytest.approx(wrap_deg(160.0 + 0.5 * 360.0), abs=1e-4)  # 340 → −20


def test_filterpy_gap_grows_the_covariance_and_the_next_gain() -> None:
    est = FilterpyKalman()
    for k in range(0, 1201):
        t = k * 0.1
        est.predict(t)
        if k % 5 == 0:
            est.update_position(t, 0.0, 0.0, 0.5, 0.5)
        est.update_heading(t, 0.0)
    steady_p = est.kf.P[0, 0]
    est.update_position(120.5, 0.0, 0.0, 0.5, 0.5)
    steady_k = est.kf.K[0, 0]
    est.predict(180.5)
    assert est.kf.P[0, 0] > 100.0 * steady_p
    est.update_position(180.5, 0.0, 0.0, 0.5, 0.5)
    assert est.kf.K[0, 0] > 0.9 > steady_k


@pytest.mark.parametrize("make", [PaperKalman, FilterpyKalman])
def test_one_long_prediction_equals_many_short_ones(make) -> None:
    a, b = make(), make()
    for est in (a, b):
        est.update_position(0.0, 1.0, 2.0)
        est.update_heading(0.0, 175.0)
        est.update_position(0.5, 1.4, 2.1)
        est.update_heading(0.5, 176.0)
    a.predict(30.5)
    for k in range(1, 301):
        b.predict(0.5 + 0.1 * k)
    ea, eb = a.estimate(), b.estimate()
    assert wrap_deg(ea.psi_deg - eb.psi_deg) == pytest.approx(0.0, abs=1e-9)
    for field in ("north_m", "east_m", "u_m_s", "v_m_s", "r_deg_s"):
        assert getattr(ea, field) == pytest.approx(getattr(eb, field), abs=1e-9)
    if isinstance(a, FilterpyKalman):
        np.testing.assert_allclose(a.kf.P, b.kf.P, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("make", [PaperKalman, FilterpyKalman])
def test_time_never_runs_backwards(make) -> None:
    est = make()
    est.update_position(10.0, 0.0, 0.0)
    est.update_heading(10.0, 0.0)
    est.update_position(11.0, 1.0, 0.0)
    before = est.estimate()
    est.predict(10.5)  # stale: no retrodiction, no change
    assert est.estimate() == before


# -- GST sigmas (filterpy) ---------------------------------------------------------------------------

def _converged_filterpy() -> FilterpyKalman:
    est = FilterpyKalman()
    for k in range(0, 601):
        t = k * 0.1
        est.predict(t)
        if k % 5 == 0:
            est.update_position(t, 0.5 * t, 0.0, 0.5, 0.5)
        est.update_heading(t, 0.0)
    return est


def test_gst_sigma_sets_r_and_larger_sigma_gives_smaller_gain() -> None:
    corrections, gains = {}, {}
    for sigma in (0.3, 3.0):
        est = _converged_filterpy()
        est.predict(60.5)
        predicted_north = est.kf.x[0, 0]
        est.update_position(60.5, 0.5 * 60.5 + 2.0, 0.0, sigma, 2.0 * sigma)
        np.testing.assert_allclose(est.last_position_noise_m2, np.diag([sigma ** 2, (2.0 * sigma) ** 2]))
        corrections[sigma] = est.kf.x[0, 0] - predicted_north
        gains[sigma] = (est.kf.K[0, 0], est.kf.K[2, 1])
    assert gains[3.0][0] < gains[0.3][0] and gains[3.0][1] < gains[0.3][1]
    assert 0.0 < corrections[3.0] < corrections[0.3] < 2.0


def test_missing_gst_falls_back_to_the_default_sigma() -> None:
    est = FilterpyKalman(default_position_sigma_m=1.7)
    np.testing.assert_allclose(est.position_noise(None, None), np.diag([1.7 ** 2, 1.7 ** 2]))
    np.testing.assert_allclose(est.position_noise(0.4, None), np.diag([0.16, 1.7 ** 2]))


def test_filterpy_heading_innovation_is_wrapped() -> None:
    est = FilterpyKalman()
    est.update_position(0.0, 0.0, 0.0)
    est.update_heading(0.0, 179.0)
    est.update_heading(0.1, -179.0)  # 2 deg to starboard, not 358 to port
    e = est.estimate()
    assert e.r_deg_s > 0.0
    assert abs(wrap_deg(e.psi_deg - 179.0)) < 2.0


@pytest.mark.parametrize("psi_deg", [-170.0, -90.0, -12.5, 0.0, 33.0, 90.0, 179.0])
def test_ground_to_body_is_the_transpose_of_the_frames_rotation(psi_deg):
    psi_rad = math.radians(psi_deg)
    u_m_s, v_m_s = ground_to_body_m_s(psi_rad, 0.7, -0.3)
    expected = rotation_body_to_ned(psi_rad).T @ np.array([0.7, -0.3, 0.0])
    assert (u_m_s, v_m_s) == pytest.approx(tuple(expected[:2]), abs=1e-15)


def test_ground_to_body_signs_heading_east():
    assert ground_to_body_m_s(math.radians(90.0), 0.0, 1.0) == pytest.approx((1.0, 0.0))   # ahead
    assert ground_to_body_m_s(math.radians(90.0), -1.0, 0.0) == pytest.approx((0.0, 1.0))  # to starboard
