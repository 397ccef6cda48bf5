"""The track pilot: turn anticipation, a model-based estimator and a rudder-rate-aware LQR.

Not the paper's (its LQG and PDPI are in hil/core/controllers.py, unchanged); docs/track-pilot.md
gives every choice and its reason. One tick::

    p = path.locate(N̂, Ê)                      lines joined by arcs (hil/core/track_path.py)
    U = set speed of p's leg;  r_ref = U κ_p     κ_p the path's curvature (1/m)
    (v_ref, δ_ref) = trim(U, r_ref, b̂_r)        steady turn with the estimated yaw bias (steering_model)
    c_⊥ = −sin ψ_p ĉ_N + cos ψ_p ĉ_E              estimated current across the path (+ starboard)
    e_ref = asin(−c_⊥ / √(U² + v_ref²)) − atan2(v_ref, U)   crab angle: no ground velocity across the path
    x̃ = [v̂ − v_ref, r̂ − r_ref, wrap(ψ̂ − ψ_p) − e_ref, y_p, δ − δ_ref, y_I]
    δ̇ = sat(−K(U) x̃, ±rudder_rate_limit),  δ ← sat(δ + δ̇ Δt, ±rudder_limit),  ẏ_I = y_p

The rudder δ is a state of the design and its rate δ̇ the input, so the LQR weighs how fast the
steering gear moves: K(U) = R⁻¹ Bᵀ P of the continuous Riccati equation of

    ṽ' = a11 ṽ + a12 r̃ + b1 δ̃,   r̃' = a21 ṽ + a22 r̃ + b2 δ̃,   ẽ' = r̃,   y' = U ẽ + ṽ,   δ̃' = δ̇,   y_I' = y

with A1(U), B1(U) the linearized sway–yaw model at the leg's set speed (one design per set speed,
cached) and Bryson's weights Q = diag(1/x_max²), R = 1/δ̇_max² (TrackPilotSettings). v̂, r̂, ψ̂, N̂, Ê,
ĉ and b̂_r come from the pilot's EKF (hil/core/ekf.py), which the pilot tells the rudder it commands.
Angles inside in rad; the command out in deg (+ turns the bow to port), as the paper's controllers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hil.base.frames import wrap_rad
from hil.core.ekf import BR, CE, CN, PSI, E, N, R, SteeringEkf, V
from hil.core.estimator import Estimate
from hil.core.guidance import GuidanceOutput, Route
from hil.core.steering_model import SteeringModel
from hil.core.track_path import TrackPath

DESIGN_STATE_NAMES = ("v_m_s", "r_rad_s", "heading_error_rad", "cross_track_m", "rudder_rad",
                      "cross_track_integral_m_s")


@dataclass(frozen=True)
class TrackPilotSettings:
    """The track pilot's design (docs/track-pilot.md).

    design_rudder_deg: the rudder whose steady turning circle (linear model) is the arcs' radius;
    rudder_rate_limit_deg_s: the fastest the pilot moves its command (deg/s);
    Bryson maxima of the LQR: sway_max_m_s, yaw_rate_max_deg_s, heading_max_deg, cross_track_max_m,
    rudder_max_deg, cross_track_integral_max_m_s, rudder_rate_max_deg_s (the input's weight).
    """
    design_rudder_deg: float = 5.0
    rudder_rate_limit_deg_s: float = 2.0
    sway_max_m_s: float = 0.5
    yaw_rate_max_deg_s: float = 0.5
    heading_max_deg: float = 5.0
    cross_track_max_m: float = 1.5
    rudder_max_deg: float = 15.0
    cross_track_integral_max_m_s: float = 300.0
    rudder_rate_max_deg_s: float = 0.3

    def problems(self) -> list[str]:
        return [f"{name}: must be > 0, got {getattr(self, name)}"
                for name in self.__dataclass_fields__ if not getattr(self, name) > 0.0]


def design_matrices(model: SteeringModel, u_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(A 6×6, B 6×1) of the design model (module docstring) at speed U (m/s), state DESIGN_STATE_NAMES."""
    a1, b1 = model.matrices(u_m_s)
    a = np.zeros((6, 6))
    a[0, 0], a[0, 1], a[0, 4] = a1[0, 0], a1[0, 1], b1[0]
    a[1, 0], a[1, 1], a[1, 4] = a1[1, 0], a1[1, 1], b1[1]
    a[2, 1] = 1.0
    a[3, 0], a[3, 2] = 1.0, u_m_s
    a[5, 3] = 1.0
    b = np.zeros((6, 1))
    b[4, 0] = 1.0
    return a, b


def lqr_gain(model: SteeringModel, u_m_s: float, settings: TrackPilotSettings) -> np.ndarray:
    """K (1×6, rad/s per state unit) of δ̇ = −K x̃ at speed U (m/s)."""
    from scipy.linalg import solve_continuous_are  # only the track pilot needs scipy.linalg

    a, b = design_matrices(model, u_m_s)
    s = settings
    maxima = np.array([s.sway_max_m_s, math.radians(s.yaw_rate_max_deg_s), math.radians(s.heading_max_deg),
                       s.cross_track_max_m, math.radians(s.rudder_max_deg), s.cross_track_integral_max_m_s])
    q = np.diag(1.0 / maxima ** 2)
    r = np.array([[1.0 / math.radians(s.rudder_rate_max_deg_s) ** 2]])
    p = solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ p)


class TrackPilot:
    """Rudder command (deg) each tick from the pilot's EKF and path (module docstring)."""

    def __init__(self, route: Route, model: SteeringModel, estimator: SteeringEkf,
                 settings: TrackPilotSettings = TrackPilotSettings(), rudder_limit_deg: float = 35.0) -> None:
        if not rudder_limit_deg > 0.0:
            raise ValueError(f"rudder limit must be > 0, got {rudder_limit_deg}")
        self.route = route
        self.model = model
        self.ekf = estimator
        self.settings = settings
        self.rudder_limit_rad = math.radians(rudder_limit_deg)
        self.rate_limit_rad_s = math.radians(settings.rudder_rate_limit_deg_s)
        self.path = TrackPath(route, model.turning_radius_m(settings.design_rudder_deg))
        self._gains: dict[float, np.ndarray] = {}
        self.reset()

    def reset(self) -> None:
        self.path.reset()
        self.rudder_rad = 0.0
        self.cross_track_integral_m_s = 0.0
        self.saturated = False

    def gain(self, u_m_s: float) -> np.ndarray:
        if u_m_s not in self._gains:
            self._gains[u_m_s] = lqr_gain(self.model, max(u_m_s, 0.1), self.settings)
        return self._gains[u_m_s]

    def deviation(self, x: np.ndarray, speed_m_s: float) -> tuple[np.ndarray, object]:
        """x̃ over DESIGN_STATE_NAMES from the EKF state x, and the path point."""
        point = self.path.locate(float(x[N]), float(x[E]))
        u = max(speed_m_s, 0.1)
        r_ref = u * point.curvature_1_m
        v_ref, delta_ref = self.model.trim(u, r_ref, float(x[BR]))
        course = math.radians(point.course_deg)
        cross_current = -math.sin(course) * x[CN] + math.cos(course) * x[CE]
        ratio = max(-0.9, min(0.9, -cross_current / math.hypot(u, v_ref)))
        e_ref = math.asin(ratio) - math.atan2(v_ref, u)
        return np.array([x[V] - v_ref, x[R] - r_ref, wrap_rad(x[PSI] - course) - e_ref,
                         point.cross_track_m, self.rudder_rad - delta_ref,
                         self.cross_track_integral_m_s]), point

    def update(self, dt_s: float, est: Estimate, guidance: GuidanceOutput) -> float:
        """Rudder command (deg, + turns the bow to port) for this tick."""
        if dt_s < 0.0:
            raise ValueError(f"dt must be >= 0, got {dt_s}")
        x = self.ekf.state()
        speed = self.route.leg_speeds_m_s[self.path.segments[self.path.index].leg]
        deviation, point = self.deviation(x, speed)
        speed = self.route.leg_speeds_m_s[point.leg]
        rate = -float((self.gain(speed) @ deviation)[0])
        rate = min(max(rate, -self.rate_limit_rad_s), self.rate_limit_rad_s)
        unsaturated = self.rudder_rad + rate * dt_s
        self.rudder_rad = min(max(unsaturated, -self.rudder_limit_rad), self.rudder_limit_rad)
        self.saturated = self.rudder_rad != unsaturated
        if not self.saturated:
            limit = 3.0 * self.settings.cross_track_integral_max_m_s
            self.cross_track_integral_m_s = min(max(self.cross_track_integral_m_s
                                                    + point.cross_track_m * dt_s, -limit), limit)
        command_deg = math.degrees(self.rudder_rad)
        self.ekf.set_rudder(command_deg)
        return command_deg

    def commanded(self, rudder_cmd_deg: float) -> None:
        """The rudder actually sent this tick (deg): the pilot's own rudder state and its EKF's
        input follow it. The step sends something else whenever the alarm matrix takes over
        (midships, stop, the rate-bounded slew after a change of action): without this the EKF would
        predict the turn the pilot asked for while the rudder stands midships, and the pilot would
        resume from a rudder it no longer has."""
        self.rudder_rad = min(max(math.radians(rudder_cmd_deg), -self.rudder_limit_rad),
                              self.rudder_limit_rad)
        self.ekf.set_rudder(math.degrees(self.rudder_rad))
