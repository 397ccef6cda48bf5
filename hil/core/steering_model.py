"""The boat's linear sway–yaw model at any speed, as pure numbers for the core.

The core may not import the simulator (docs/architecture.md), so hil/config builds this from the
hull (``hil.config.steering``: Table 2 through ``sim.linearize``) and hands it in. With the Table 2
hull the Davidson–Schiff model (Tomera 2016, eq. 17–19) scales exactly with the surge speed u: the
quasi-linear damping derivatives are Y_v = −Y_|u|v |u|, … (∝ u), the Coriolis terms of N(u) are ∝ u,
and the rudder force is ∝ u² (``sim.actuators``: Y = −Y_δ δ (u/u0)|u/u0|). So

    ν̇1 = A1(u) ν1 + B1(u) δ,   A1(u) = u · A1(1 m/s),   B1(u) = u|u| · B1(1 m/s)

with ν1 = [v m/s, r rad/s], δ rad (positive turns the bow to port: B1[1] < 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SteeringModel:
    """A1 and B1 of the sway–yaw model at 1 m/s (per unit speed), row-major (a11, a12, a21, a22), (b1, b2)."""
    a_per_speed: tuple[float, float, float, float]
    b_per_speed2: tuple[float, float]

    def matrices(self, u_m_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(A1 2×2 1/s, B1 (2,) per rad) at surge speed u (m/s)."""
        a = np.array(self.a_per_speed, dtype=float).reshape(2, 2) * u_m_s
        b = np.array(self.b_per_speed2, dtype=float) * (u_m_s * abs(u_m_s))
        return a, b

    def steady_turn(self, u_m_s: float, rudder_rad: float) -> tuple[float, float]:
        """(v m/s, r rad/s) of the steady turn at rudder δ: ν1 = −A1⁻¹ B1 δ."""
        a, b = self.matrices(u_m_s)
        v, r = -np.linalg.solve(a, b * rudder_rad)
        return float(v), float(r)

    def turning_radius_m(self, rudder_deg: float) -> float:
        """Radius (m) of the steady turn at |rudder_deg|: U / |r|, independent of U in this model."""
        _, r = self.steady_turn(1.0, math.radians(abs(rudder_deg)))
        return 1.0 / abs(r)

    def trim(self, u_m_s: float, r_rad_s: float, yaw_bias_rad_s2: float = 0.0) -> tuple[float, float]:
        """(v m/s, δ rad) that hold the yaw rate r with a yaw acceleration bias b_r in steady state:
        A1 [v, r] + B1 δ + [0, b_r] = 0."""
        a, b = self.matrices(u_m_s)
        lhs = np.array([[a[0, 0], b[0]], [a[1, 0], b[1]]])
        rhs = -np.array([a[0, 1] * r_rad_s, a[1, 1] * r_rad_s + yaw_bias_rad_s2])
        v, delta = np.linalg.solve(lhs, rhs)
        return float(v), float(delta)
