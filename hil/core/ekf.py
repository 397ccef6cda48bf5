"""A model-based estimator for the track pilot: a filterpy EKF on the 3-DOF steering model.

State (9): x = [N m, E m, ψ rad, u m/s, v m/s, r rad/s, c_N m/s, c_E m/s, b_r rad/s²]

    Ṅ = u cos ψ − v sin ψ + c_N,   Ė = u sin ψ + v cos ψ + c_E,   ψ̇ = r
    u̇ = 0 + w_u                                   (the speed loop holds u; a random walk)
    [v̇, ṙ] = A1(u) [v, r] + B1(u) δ + [0, b_r]   (hil.core.steering_model, Table 2)
    ċ_N = −c_N / T_c + w_c,  ċ_E = −c_E / T_c + w_c  (slowly varying current and leeway, Gauss–Markov)
    ḃ_r = w_b                    (slowly varying yaw moment: wind, waves, the rudder's trim, model error)

u, v are through the water; c = [c_N, c_E] is everything that moves the boat over ground besides
them (current, wind drift, the model's error in v). δ is the rudder sent to the gear
(``set_rudder``: the pilot's command, or what the alarm matrix sent instead): the steering gear at
11.4 °/s follows the pilot's rate-limited command within a tick.

Measurements, as the paper's filter gets them: DGPS [N, E] with R from the GST sigmas (default
sigma 1 m), gyrocompass ψ with σ heading_sigma_deg (wrapped innovation). Prediction integrates the
nonlinear model (RK2, sub-steps ≤ 0.1 s) and the covariance with F = I + J Δt (J the analytic Jacobian),
Q = diag(q) Δt. The estimate handed to the controllers is the paper's: over-ground body velocities
[u, v] + R(ψ)ᵀ c, so v_E and the speed loop read the same quantity as with the paper's filter.
Units inside: rad; outside (Estimate): degrees as elsewhere.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hil.base.frames import wrap_deg
from hil.core.estimator import Estimate
from hil.core.steering_model import SteeringModel

N, E, PSI, U, V, R, CN, CE, BR = range(9)
DIM = 9
STATE_NAMES = ("north_m", "east_m", "psi_rad", "u_m_s", "v_m_s", "r_rad_s", "current_north_m_s",
               "current_east_m_s", "yaw_bias_rad_s2")
MAX_SUBSTEP_S = 0.1


@dataclass(frozen=True)
class EkfSettings:
    """Noise densities (per second) and measurement sigmas of the track pilot's EKF.

    surge_noise m²/s³, sway_noise m²/s³, yaw_noise rad²/s³: model error of u̇, v̇, ṙ;
    current_sigma_m_s and current_time_constant_s: the Gauss–Markov prior of c_N, c_E;
    yaw_bias_noise (rad/s²)²/s: random walk of b_r;
    default_position_sigma_m (no GST), heading_sigma_deg (gyro); initial sigmas of the first fix.
    """
    surge_noise: float = 1e-4
    sway_noise: float = 1e-6
    yaw_noise: float = 1e-8
    current_sigma_m_s: float = 0.1
    current_time_constant_s: float = 300.0
    yaw_bias_noise: float = 1e-11
    default_position_sigma_m: float = 1.0
    heading_sigma_deg: float = 0.1
    initial_speed_sigma_m_s: float = 0.5
    initial_sway_sigma_m_s: float = 0.1
    initial_rate_sigma_deg_s: float = 0.5
    initial_yaw_bias_sigma: float = 1e-4


class SteeringEkf:
    """The estimator interface of hil.core.estimator (predict, update_position, update_heading,
    estimate, reset), plus ``set_rudder`` (the commanded rudder, deg) and the disturbance states."""

    def __init__(self, model: SteeringModel, settings: EkfSettings = EkfSettings()) -> None:
        self.model = model
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        # here, not at the top: filterpy's package imports all of it, with scipy.stats (half a
        # second), and a mission file names EkfSettings whatever its controller
        from filterpy.kalman import ExtendedKalmanFilter

        self.kf = ExtendedKalmanFilter(dim_x=DIM, dim_z=2)
        self._t_s: float | None = None
        self._have_position = False
        self._have_heading = False
        self._rudder_rad = 0.0
        s = self.settings
        self.kf.P = np.diag([1e6, 1e6, 1e3, s.initial_speed_sigma_m_s ** 2, s.initial_sway_sigma_m_s ** 2,
                             math.radians(s.initial_rate_sigma_deg_s) ** 2, s.current_sigma_m_s ** 2,
                             s.current_sigma_m_s ** 2, s.initial_yaw_bias_sigma ** 2])

    @property
    def initialised(self) -> bool:
        return self._have_position and self._have_heading

    def set_rudder(self, rudder_deg: float) -> None:
        """The rudder held from now on (deg, + turns the bow to port)."""
        self._rudder_rad = math.radians(rudder_deg)

    def initialise(self, north_m: float, east_m: float, psi_deg: float, u_m_s: float = 0.0,
                   position_sigma_m: float = 20.0, heading_sigma_deg: float = 20.0) -> None:
        """Start from a given state and uncertainty instead of from the first measurements."""
        self.kf.x = np.zeros((DIM, 1))
        self.kf.x[N, 0], self.kf.x[E, 0], self.kf.x[PSI, 0], self.kf.x[U, 0] = (
            north_m, east_m, math.radians(psi_deg), u_m_s)
        self.kf.P[N, N] = self.kf.P[E, E] = position_sigma_m ** 2
        self.kf.P[PSI, PSI] = math.radians(heading_sigma_deg) ** 2
        self._have_position = self._have_heading = True

    # -- model --------------------------------------------------------------------------------
    def derivative(self, x: np.ndarray) -> np.ndarray:
        """ẋ of the module docstring (x a flat array)."""
        a, b = self.model.matrices(x[U])
        c, s = math.cos(x[PSI]), math.sin(x[PSI])
        delta = self._rudder_rad
        tau = self.settings.current_time_constant_s
        dx = np.zeros(DIM)
        dx[N] = x[U] * c - x[V] * s + x[CN]
        dx[E] = x[U] * s + x[V] * c + x[CE]
        dx[PSI] = x[R]
        dx[V] = a[0, 0] * x[V] + a[0, 1] * x[R] + b[0] * delta
        dx[R] = a[1, 0] * x[V] + a[1, 1] * x[R] + b[1] * delta + x[BR]
        dx[CN] = -x[CN] / tau
        dx[CE] = -x[CE] / tau
        return dx

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """∂ẋ/∂x at x."""
        u = x[U]
        a, b = self.model.matrices(u)
        a1, b1 = self.model.matrices(1.0)  # ∂A1/∂u = A1(1), ∂B1/∂u = 2|u| B1(1)
        c, s = math.cos(x[PSI]), math.sin(x[PSI])
        delta = self._rudder_rad
        j = np.zeros((DIM, DIM))
        j[N, PSI], j[N, U], j[N, V], j[N, CN] = -u * s - x[V] * c, c, -s, 1.0
        j[E, PSI], j[E, U], j[E, V], j[E, CE] = u * c - x[V] * s, s, c, 1.0
        j[PSI, R] = 1.0
        for row, state in ((0, V), (1, R)):
            j[state, V] = a[row, 0]
            j[state, R] = a[row, 1]
            j[state, U] = a1[row, 0] * x[V] + a1[row, 1] * x[R] + 2.0 * abs(u) * b1[row] * delta
        j[R, BR] = 1.0
        tau = self.settings.current_time_constant_s
        j[CN, CN] = j[CE, CE] = -1.0 / tau
        return j

    def _noise_density(self) -> np.ndarray:
        s = self.settings
        current = 2.0 * s.current_sigma_m_s ** 2 / s.current_time_constant_s
        return np.array([0.0, 0.0, 0.0, s.surge_noise, s.sway_noise, s.yaw_noise, current, current,
                         s.yaw_bias_noise])

    def _propagate(self, dt_s: float) -> None:
        steps = max(1, math.ceil(dt_s / MAX_SUBSTEP_S - 1e-9))
        h = dt_s / steps
        q = np.diag(self._noise_density())
        for _ in range(steps):
            x = self.kf.x[:, 0]
            f = np.eye(DIM) + self.jacobian(x) * h
            mid = x + 0.5 * h * self.derivative(x)
            x_new = x + h * self.derivative(mid)
            self.kf.x = x_new.reshape(DIM, 1)
            self.kf.P = f @ self.kf.P @ f.T + q * h
        self.kf.x[PSI, 0] = math.remainder(self.kf.x[PSI, 0], math.tau)

    # -- the estimator interface ------------------------------------------------------------------
    def predict(self, t_s: float) -> None:
        if self._t_s is not None and t_s > self._t_s and self.initialised:
            self._propagate(t_s - self._t_s)
        if self._t_s is None or t_s > self._t_s:
            self._t_s = t_s

    def update_position(self, t_s: float, north_m: float, east_m: float,
                        sigma_north_m: float | None = None, sigma_east_m: float | None = None) -> None:
        self.predict(t_s)
        default = self.settings.default_position_sigma_m
        sn = sigma_north_m if sigma_north_m is not None and sigma_north_m > 0.0 else default
        se = sigma_east_m if sigma_east_m is not None and sigma_east_m > 0.0 else default
        if not self._have_position:
            self.kf.x[N, 0], self.kf.x[E, 0] = north_m, east_m
            self.kf.P[N, N], self.kf.P[E, E] = sn * sn, se * se
            self._have_position = True
            return
        self.kf.update(np.array([[north_m], [east_m]]), _position_jacobian, _position_of,
                       R=np.diag([sn * sn, se * se]))

    def update_heading(self, t_s: float, psi_deg: float) -> None:
        self.predict(t_s)
        measured = math.radians(psi_deg)
        sigma = math.radians(self.settings.heading_sigma_deg)
        if not self._have_heading:
            self.kf.x[PSI, 0] = math.remainder(measured, math.tau)
            self.kf.P[PSI, PSI] = sigma * sigma
            self._have_heading = True
            return
        self.kf.update(np.array([[measured]]), _heading_jacobian, _heading_of, R=np.array([[sigma * sigma]]),
                       residual=_angle_residual)
        self.kf.x[PSI, 0] = math.remainder(self.kf.x[PSI, 0], math.tau)

    def state(self) -> np.ndarray:
        """The state vector (flat, rad inside; STATE_NAMES)."""
        return self.kf.x[:, 0].copy()

    def estimate(self) -> Estimate | None:
        if not self.initialised:
            return None
        x = self.kf.x[:, 0]
        c, s = math.cos(x[PSI]), math.sin(x[PSI])
        u_ground = x[U] + c * x[CN] + s * x[CE]
        v_ground = x[V] - s * x[CN] + c * x[CE]
        return Estimate(float(x[N]), float(x[E]), wrap_deg(math.degrees(x[PSI])), float(u_ground),
                        float(v_ground), math.degrees(x[R]))


_H_POSITION = np.zeros((2, DIM))
_H_POSITION[0, N] = _H_POSITION[1, E] = 1.0
_H_HEADING = np.zeros((1, DIM))
_H_HEADING[0, PSI] = 1.0


def _position_jacobian(x: np.ndarray) -> np.ndarray:
    return _H_POSITION


def _position_of(x: np.ndarray) -> np.ndarray:
    return _H_POSITION @ x


def _heading_jacobian(x: np.ndarray) -> np.ndarray:
    return _H_HEADING


def _heading_of(x: np.ndarray) -> np.ndarray:
    return _H_HEADING @ x


def _angle_residual(z: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    return np.array([[math.remainder(float(z[0, 0] - predicted[0, 0]), math.tau)]])
