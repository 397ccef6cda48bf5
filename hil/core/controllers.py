"""Track-keeping and speed controllers (Tomera 2016, §3.3–3.5, eq. 31–32 and 41–47, Tables 4–6).

Units and signs (brief, "Units and signs"; proved in tests/test_closed_loop_linear.py): the Table 4
and 5 gains give a stable loop only with δ in deg, v in m/s, r in deg/s, ψ in deg, y in m, y_I in m·s,
and with δ of hil/base/frames.py (positive turns the bow to port, B = [−Y_δ, −N_δ] as printed). Both track
controllers are then one state feedback, δ = K · x, on the state

    x = [v m/s, r deg/s, wrap(ψ − ψ_k) deg, y m (+ starboard), y_I m·s]      (STATE_NAMES)

- LQG (eq. 31): K = [k1, k2, k3, k4, k5]. The paper prints δ = −K·x; that is its rudder sign (positive
  turns the bow to starboard) with y positive to starboard (eq. 25): flipping δ gives δ = +K·x here.
- PDPI (eq. 32): δ_paper = K_P e_ψ + K_D r_ψ + k4 y + k5 y_I, e_ψ = ψ_z − ψ, r_ψ = ė_ψ = −r on a leg
  (ψ_z = ψ_k constant). As printed this is consistent with the paper's starboard-positive δ and eq. 27's
  port-positive y; in our signs (δ and y both flipped) it reads
  δ = −K_P e_ψ − K_D r_ψ + k4 y + k5 y_I = K_P (ψ − ψ_k) + K_D r + k4 y + k5 y_I, i.e.
  K = [0, K_D, K_P, k4, k5]. This is the reading with the brief's eigenvalues at 0.5 m/s
  (−0.262, −0.040, −0.0018 ± 0.0098i, −0.0073); eq. 32 taken literally in our signs is unstable.
  r_ψ uses the estimated r (no differentiation of the noisy heading).

Integral of the cross-track error, ẏ_I = y (eq. 28), forward Euler. Anti-windup: conditional
integration (the integral is frozen while the rudder is saturated and the error would drive it further
into saturation) plus a clamp |y_I| ≤ rudder_limit / k5 (beyond it the integral alone would saturate
the rudder). The integral is reset to 0 on a leg switch: it holds the previous leg's steady offset
(wind, current) measured across a different line, which is meaningless for the new leg's geometry.

Speed (eq. 44–47): n = f(u_z) + K_Pu e_u + K_Iu ξ_u, ξ̇_u = e_u = u_z − u, f(u) = a u + b, with the
same anti-windup against the propeller limits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from hil.base.frames import wrap_deg
from hil.base.ranges import Range
from hil.core.estimator import Estimate
from hil.core.guidance import GuidanceOutput

STATE_NAMES = ("v_m_s", "r_deg_s", "heading_error_deg", "cross_track_m", "cross_track_integral_m_s")
"""Order of the feedback state x of ``feedback_vector()``: δ_deg = K · x."""

DEFAULT_RUDDER_LIMIT_DEG = 35.0
DEFAULT_PROPELLER_LIMITS = (0.0, 550.0)
"""Propeller command limits (paper's units). Not in the paper: 0 (no astern on a track) and
f(1.6 m/s) = 552 (1.6 m/s ≈ 15 kn at full scale by Froude scaling, 1:24), rounded."""


LqgGain = Annotated[float, Range(-1000.0, 1000.0,
                                  "Table 4 gains are 0.01 to 20: three decades either way")]
"""A gain of Table 4, in the unit its field's docstring gives."""


@dataclass(frozen=True)
class LqgGains:
    """Table 4: k1 deg/(m/s), k2 deg/(deg/s), k3 deg/deg, k4 deg/m, k5 deg/(m·s)."""
    k1: LqgGain = 10.67
    k2: LqgGain = 19.92
    k3: LqgGain = 1.60
    k4: LqgGain = 2.1215
    k5: LqgGain = 0.01

    def feedback_vector(self) -> np.ndarray:
        """K over STATE_NAMES (δ_deg = K · x)."""
        return np.array([self.k1, self.k2, self.k3, self.k4, self.k5])


@dataclass(frozen=True)
class PdpiGains:
    """Table 5: kp deg/deg, kd deg/(deg/s), k4 deg/m, k5 deg/(m·s)."""
    kp: Annotated[float, Range(-1000.0, 1000.0, "Table 4: kp 1.95; three decades either way")] = 1.95
    kd: Annotated[float, Range(-10000.0, 10000.0, "Table 4: kd 92.5; two decades either way")] = 92.5
    k4: Annotated[float, Range(-1000.0, 1000.0, "Table 4: k4 2.12; three decades either way")] = 2.1215
    k5: Annotated[float, Range(-1000.0, 1000.0, "Table 4: k5 0.01; three decades either way")] = 0.01

    def feedback_vector(self) -> np.ndarray:
        """K over STATE_NAMES (δ_deg = K · x); no sway feedback."""
        return np.array([0.0, self.kd, self.kp, self.k4, self.k5])


@dataclass(frozen=True)
class SpeedGains:
    """Table 6: kp (propeller units)/(m/s), ki (propeller units)/m."""
    kp: Annotated[float, Range(0.0, 100000.0, "propeller units per m/s of speed error (default 500)")] = 500.0
    ki: Annotated[float, Range(0.0, 1000.0, "propeller units per m of integrated speed error")] = 0.01


def natural_frequency_rad_s(bandwidth_rad_s: float, damping: float) -> float:
    """ω_n (rad/s) of the second-order closed loop whose bandwidth is ω_b (rad/s) at damping ζ:
    ω_n = ω_b / sqrt(1 − 2ζ² + sqrt(4ζ⁴ − 4ζ² + 2)) (Tomera 2016, the ω_n of eq. 41–43)."""
    z2 = damping * damping
    return bandwidth_rad_s / math.sqrt(1.0 - 2.0 * z2 + math.sqrt(4.0 * z2 * z2 - 4.0 * z2 + 2.0))


def pd_gains_from_nomoto(K: float, T: float, bandwidth_rad_s: float = 0.0247, damping: float = 0.83,
                         k4: float = PdpiGains.k4, k5: float = PdpiGains.k5) -> PdpiGains:
    """PD heading gains from a first-order Nomoto model (eq. 41–43).

    ω_n = ω_b / sqrt(1 − 2ζ² + sqrt(4ζ⁴ − 4ζ² + 2)),  K_P = ω_n² T / K,  K_D = (2 ζ ω_n T − 1) / K.
    K (1/s) is used by magnitude: an identified K is negative with our rudder sign (positive δ turns
    the bow to port), and the controller's sign reading (module docstring) already accounts for that.
    T in s. The cross-track gains k4, k5 are passed through (Table 5 by default).
    """
    if K == 0.0 or T <= 0.0 or bandwidth_rad_s <= 0.0 or damping <= 0.0:
        raise ValueError(f"need K != 0, T > 0, bandwidth > 0, damping > 0; got {K}, {T}, "
                         f"{bandwidth_rad_s}, {damping}")
    natural = natural_frequency_rad_s(bandwidth_rad_s, damping)
    gain = abs(K)
    return PdpiGains(kp=natural ** 2 * T / gain, kd=(2.0 * damping * natural * T - 1.0) / gain, k4=k4, k5=k5)


# Clamps written out: min(max(x, low), high) is written in the tick's code as
# ``x = low if low > x else x; x = high if high < x else x``, the same value (max and min keep their
# first argument unless the other compares greater, or less: the same for ties, -0.0 and NaN), for on
# this interpreter each builtin min or max call first builds a tuple of its arguments, five times the
# cost of the comparison, and the tick made a dozen (tests/test_controllers.py holds the two together).


def _conditional_integral(integral: float, rate: float, dt_s: float, saturated_sign: float,
                          limit: float) -> float:
    """Integrate unless the output is saturated (sign ±1, 0 if not) and `rate` pushes it further."""
    if saturated_sign != 0.0 and math.copysign(1.0, rate) == saturated_sign and rate != 0.0:
        return integral
    value, low = integral + rate * dt_s, -limit
    value = low if low > value else value  # min(max(value, low), limit): clamps written out, above
    return limit if limit < value else value


class _StateFeedbackTrackController:
    """δ = sat(K · x) with the cross-track integral and anti-windup of the module docstring."""

    def __init__(self, feedback: np.ndarray, rudder_limit_deg: float) -> None:
        if not rudder_limit_deg > 0.0:
            raise ValueError(f"rudder limit must be > 0, got {rudder_limit_deg}")
        self.feedback = np.asarray(feedback, dtype=float)
        # the tick's product on plain floats: a 5-vector through numpy costs more than the sum
        # (the same left-to-right sum numpy gives for five terms)
        self._gains = tuple(float(k) for k in self.feedback)
        self._integral_sign = math.copysign(1.0, self._gains[4])
        self.rudder_limit_deg = rudder_limit_deg
        # a Python float: a gain too small to divide by gives inf, as 0 does, without numpy's warning
        k5 = self._gains[4]
        self.integral_limit_m_s = rudder_limit_deg / abs(k5) if k5 != 0.0 else math.inf
        self.cross_track_integral_m_s = 0.0
        self.saturated = False

    def reset(self) -> None:
        self.cross_track_integral_m_s = 0.0
        self.saturated = False

    def update(self, dt_s: float, est: Estimate, guidance: GuidanceOutput) -> float:
        """Rudder command (deg, + turns the bow to port) for this tick; dt_s (s) ≥ 0 integrates y."""
        if dt_s < 0.0:
            raise ValueError(f"dt must be >= 0, got {dt_s}")
        if guidance.switched:
            self.cross_track_integral_m_s = 0.0
        k1, k2, k3, k4, k5 = self._gains  # K · x, x over STATE_NAMES
        unsaturated = (k1 * est.v_m_s + k2 * est.r_deg_s + k3 * wrap_deg(est.psi_deg - guidance.psi_k_deg)
                       + k4 * guidance.cross_track_m + k5 * self.cross_track_integral_m_s)
        low, high = -self.rudder_limit_deg, self.rudder_limit_deg
        command = low if low > unsaturated else unsaturated  # min(max(...)): clamps written out, above
        command = high if high < command else command
        self.saturated = command != unsaturated
        saturated_sign = math.copysign(1.0, unsaturated) if self.saturated else 0.0
        # the integral's effect on δ has the sign of k5 · y
        self.cross_track_integral_m_s = _conditional_integral(
            self.cross_track_integral_m_s, guidance.cross_track_m, dt_s,
            saturated_sign * self._integral_sign, self.integral_limit_m_s)
        return command


class LqgTrackController(_StateFeedbackTrackController):
    """Eq. 31, Table 4: δ = k1 v + k2 r + k3 wrap(ψ − ψ_k) + k4 y + k5 y_I (deg), saturated."""

    def __init__(self, gains: LqgGains = LqgGains(),
                 rudder_limit_deg: float = DEFAULT_RUDDER_LIMIT_DEG) -> None:
        self.gains = gains
        super().__init__(gains.feedback_vector(), rudder_limit_deg)


class PdpiTrackController(_StateFeedbackTrackController):
    """Eq. 32, Table 5: δ = −K_P e_ψ − K_D r_ψ + k4 y + k5 y_I (deg; e_ψ = ψ_k − ψ, r_ψ = −r), saturated."""

    def __init__(self, gains: PdpiGains = PdpiGains(),
                 rudder_limit_deg: float = DEFAULT_RUDDER_LIMIT_DEG) -> None:
        self.gains = gains
        super().__init__(gains.feedback_vector(), rudder_limit_deg)


class SpeedController:
    """Eq. 44–47, Table 6: n = f(u_z) + K_Pu e_u + K_Iu ξ_u, saturated to ``limits``.

    f(u) = map_a u + map_b (eq. 47: a = 292.0, b = 84.8) is the steady-state feed-forward.
    Anti-windup: ξ_u is frozen while n is saturated and e_u pushes it further, and clamped so that
    K_Iu |ξ_u| never exceeds the width of the command range.
    """

    def __init__(self, gains: SpeedGains = SpeedGains(), map_a: float = 292.0, map_b: float = 84.8,
                 limits: tuple[float, float] = DEFAULT_PROPELLER_LIMITS) -> None:
        low, high = limits
        if not low < high:
            raise ValueError(f"propeller limits must be (low, high) with low < high, got {limits}")
        self.gains = gains
        self.map_a = map_a
        self.map_b = map_b
        self.limits = (float(low), float(high))
        self.integral_limit_m = (high - low) / gains.ki if gains.ki != 0.0 else math.inf
        self.speed_error_integral_m = 0.0
        self.saturated = False

    def reset(self) -> None:
        self.speed_error_integral_m = 0.0
        self.saturated = False

    def feed_forward(self, speed_m_s: float) -> float:
        """f(u) of eq. 47 (propeller units)."""
        return self.map_a * speed_m_s + self.map_b

    def update(self, dt_s: float, u_m_s: float, speed_set_m_s: float) -> float:
        """Propeller command for this tick from the estimated surge u and the set speed u_z (m/s)."""
        if dt_s < 0.0:
            raise ValueError(f"dt must be >= 0, got {dt_s}")
        error = speed_set_m_s - u_m_s
        gains = self.gains
        unsaturated = (self.feed_forward(speed_set_m_s) + gains.kp * error
                       + gains.ki * self.speed_error_integral_m)
        low, high = self.limits
        command = low if low > unsaturated else unsaturated  # min(max(...)): clamps written out, above
        command = high if high < command else command
        self.saturated = command != unsaturated
        saturated_sign = math.copysign(1.0, unsaturated - command) if self.saturated else 0.0
        self.speed_error_integral_m = _conditional_integral(
            self.speed_error_integral_m, error, dt_s,
            saturated_sign * math.copysign(1.0, gains.ki), self.integral_limit_m)
        return command
