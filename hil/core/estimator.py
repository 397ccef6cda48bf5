"""State estimation: position (DGPS) and heading (gyrocompass) in, [x, y, ψ, u, v, r] out.

Tomera 2016, §4.4, eq. 48–49: each of x, y, ψ has its own discrete filter on a [position, rate]
pair; the earth-fixed rates are turned into body velocities by eq. 48,
[u, v, r] = R(ψ)ᵀ [ẋ, ẏ, ψ̇]. Two estimators share one interface (and hil.core.ekf.SteeringEkf
the same):

- ``PaperKalman``: the paper's stationary filter, fixed gain L per axis;
- ``FilterpyKalman``: a time-varying Kalman filter (filterpy) whose R follows the DGPS's GST sigmas.

Interface (all times on the run's clock, seconds)::

    predict(t_s)                          advance every initialised axis to t_s (any step, any gap)
    update_position(t_s, north_m, east_m, sigma_north_m=None, sigma_east_m=None)
    update_heading(t_s, psi_deg)
    estimate() -> Estimate | None         None until a position AND a heading have been received
    reset()                               forget everything (back to "no estimate")

No estimate exists before the first fix: ``estimate()`` returns None (and ``initialised`` is False)
until both a position and a heading have arrived; each axis is initialised from its own first
measurement with zero rate. A call stamped earlier than the filter's time is applied at the filter's
time (no retrodiction: samples out of order by a few ms are harmless, and time never runs backwards).

Units: north/east m, ψ deg clockwise from north wrapped to (−180, 180], u, v m/s, r deg/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hil.base.frames import ground_to_body_m_s, wrap_deg

# filterpy and scipy are imported where they are used: filterpy's package imports all of it, with
# scipy.stats (half a second), and the paper's filter at its own interval needs neither

PAPER_GAIN = (0.07945, 0.36869)
"""L = [L1, L2] of eq. 49 (position gain, rate gain 1/s), the same on every axis."""
PAPER_GAIN_INTERVAL_S = 0.1
"""Measurement interval L suits (brief: the filtered form's poles are those of a ~10 Hz loop)."""
PAPER_NOISE_RATIO_PER_S3 = 0.011741533879180182
"""q = S_a / R (1/s³) of the constant-velocity model whose steady-state Kalman gain has L1 = 0.07945
at 0.1 s (solved once with ``noise_ratio_for_position_gain(0.07945, 0.1)``).

No noise ratio, and in fact no positive semi-definite process noise at all, makes the steady-state
Kalman gain of the [position, rate] model equal both components of L at 0.1 s: with L1 = 0.07945 the
Kalman rate gain is 0.0329 1/s, about 1/11 of the printed 0.36869. (L is consistent with that model
only at a ~0.009 s interval.) We match L1, which sets the per-step contraction 1 − L1 of the filtered
form and hence how much position noise is averaged; the rate gain follows from the model. Used for every
measurement interval other than 0.1 s; at 0.1 s the printed L is used as is.
"""


# Not frozen: the step builds an estimate, a guidance output and a result every tick, and a frozen
# dataclass's __init__ (object.__setattr__, or hil.base.quick_init's slot descriptors) costs about
# three times a plain slotted one's. Treated as values all the same: nothing changes them once built.
@dataclass(slots=True)
class Estimate:
    """Estimated state: local north/east (m), heading ψ (deg, (−180, 180]), surge u and sway v
    (m/s, body frame), yaw rate r (deg/s, + turning to starboard)."""
    north_m: float
    east_m: float
    psi_deg: float
    u_m_s: float
    v_m_s: float
    r_deg_s: float


def body_estimate(north_m: float, east_m: float, psi_deg: float, north_rate_m_s: float,
                  east_rate_m_s: float, psi_rate_deg_s: float) -> Estimate:
    """Eq. 48: [u, v, r] = R(ψ)ᵀ [ẋ, ẏ, ψ̇] (hil.base.frames.ground_to_body_m_s for u, v)."""
    u_m_s, v_m_s = ground_to_body_m_s(math.radians(psi_deg), north_rate_m_s, east_rate_m_s)
    return Estimate(north_m, east_m, wrap_deg(psi_deg), u_m_s, v_m_s, psi_rate_deg_s)


def constant_velocity_gain(interval_s: float, noise_ratio_per_s3: float) -> tuple[float, float]:
    """Steady-state Kalman gain (filtered form) of one [position, rate] axis.

    Model: x_{k+1} = F x_k + w, F = [[1, T], [0, 1]], w from continuous white acceleration of spectral
    density S_a: Q = S_a [[T³/3, T²/2], [T²/2, T]]; z = x_pos + n, var n = R; q = S_a / R.
    Returns (L1, L2) with L2 in 1/s, for x⁺ = x⁻ + L (z − x⁻_pos).
    """
    if interval_s <= 0.0 or noise_ratio_per_s3 <= 0.0:
        raise ValueError(f"interval and noise ratio must be > 0, got {interval_s}, {noise_ratio_per_s3}")
    return _cv_gain_cached(float(interval_s), float(noise_ratio_per_s3))


@lru_cache(maxsize=64)
def _cv_gain_cached(interval_s: float, ratio: float) -> tuple[float, float]:
    from scipy.linalg import solve_discrete_are

    t = interval_s
    f = np.array([[1.0, t], [0.0, 1.0]])
    q = ratio * np.array([[t ** 3 / 3.0, t ** 2 / 2.0], [t ** 2 / 2.0, t]])
    h = np.array([[1.0, 0.0]])
    p_prior = solve_discrete_are(f.T, h.T, q, np.array([[1.0]]))
    gain = (p_prior @ h.T / (h @ p_prior @ h.T + 1.0)).ravel()
    return float(gain[0]), float(gain[1])


def noise_ratio_for_position_gain(position_gain: float, interval_s: float) -> float:
    """The q (1/s³) whose steady-state gain at ``interval_s`` has L1 = position_gain (bisection in log q)."""
    from scipy.optimize import brentq
    if not 0.0 < position_gain < 1.0:
        raise ValueError(f"position gain must be in (0, 1), got {position_gain}")
    log_q = brentq(lambda lq: constant_velocity_gain(interval_s, math.exp(lq))[0] - position_gain,
                   -40.0, 40.0, xtol=1e-13)
    return math.exp(log_q)


def paper_gain(interval_s: float) -> tuple[float, float]:
    """The stationary gain for an axis measured every ``interval_s``: eq. 49's L at 0.1 s, otherwise
    the steady-state Kalman gain with ``PAPER_NOISE_RATIO_PER_S3`` (see there for why)."""
    if math.isclose(interval_s, PAPER_GAIN_INTERVAL_S, rel_tol=1e-9):
        return PAPER_GAIN
    return constant_velocity_gain(interval_s, PAPER_NOISE_RATIO_PER_S3)


INTERVAL_SAMPLES = 5
"""Update intervals a PaperKalman axis measures before freezing its design interval (their median)."""
INTERVAL_RESOLUTION_S = 0.01
"""A measured interval is rounded to this (s): receive-time jitter of a few ms must not move the gain."""


class _Axis:
    """One [position, rate] pair of the stationary filter; ``angle`` wraps innovation and state.

    The gain is ``paper_gain(interval)`` for the design interval: given (``interval_s``), or else the
    median of the first INTERVAL_SAMPLES measured update intervals rounded to INTERVAL_RESOLUTION_S
    (the median of those seen so far until then), after which it is frozen.
    """

    __slots__ = ("angle", "interval_s", "gain", "position", "rate", "initialised", "_last_t_s", "_seen")

    def __init__(self, angle: bool, interval_s: float | None) -> None:
        self.angle = angle
        self.interval_s = interval_s
        self.gain: tuple[float, float] | None = paper_gain(interval_s) if interval_s is not None else None
        self.position = 0.0
        self.rate = 0.0
        self.initialised = False
        self._last_t_s = 0.0
        self._seen: list[float] = []

    def predict(self, dt_s: float) -> None:
        if self.initialised:
            position = self.position + self.rate * dt_s
            self.position = wrap_deg(position) if self.angle else position

    def _learn_interval(self, t_s: float) -> None:
        if t_s <= self._last_t_s:
            return
        self._seen.append(t_s - self._last_t_s)
        steps = max(1, round(float(np.median(self._seen)) / INTERVAL_RESOLUTION_S))
        self.gain = paper_gain(steps * INTERVAL_RESOLUTION_S)
        if len(self._seen) == INTERVAL_SAMPLES:
            self.interval_s = steps * INTERVAL_RESOLUTION_S

    def correct(self, t_s: float, measured: float) -> None:
        if not self.initialised:
            self.position, self.rate, self.initialised = measured, 0.0, True
        else:
            if self.interval_s is None:
                self._learn_interval(t_s)
            if self.gain is None:
                return  # a second sample stamped with the first's time: no interval, nothing to learn
            innovation = measured - self.position
            if self.angle:
                innovation = wrap_deg(innovation)
            self.position += self.gain[0] * innovation
            self.rate += self.gain[1] * innovation
        if self.angle:
            self.position = wrap_deg(self.position)
        self._last_t_s = t_s


class PaperKalman:
    """The paper's stationary filter (eq. 48–49), in the filtered form, on asynchronous sensors.

    Per axis, with Δt the time since the last prediction (any Δt, including long gaps)::

        predict:  p ← p + ṗ Δt
        correct:  ν = z − p (ψ: wrapped to ±180°),  p ← p + L1 ν,  ṗ ← ṗ + L2 ν   (ψ wrapped)

    The filtered form's closed-loop determinant is 1 − L1 for any interval (brief). Every call predicts
    all axes; a measurement corrects only its own axes. The gain of an axis is the stationary gain for
    that sensor's own update interval (``paper_gain``): the printed L for a 0.1 s sensor (a 10 Hz
    gyrocompass), the Kalman gain of the model fitted to L1 otherwise (a 2 Hz DGPS: L = [0.2418, 0.0667]
    1/s; the printed L applied every 0.5 s would leave a 0.48 m/s velocity noise with σ = 0.5 m).

    The interval is a setting (position_interval_s, heading_interval_s, s) or, when left None, measured:
    the median of the axis's first 5 update intervals rounded to 10 ms, then frozen, so a stationary
    gain results whatever the receiver's rate and its stamps' jitter. sample_time_s (s) is the loop
    period, kept for reference: prediction is exact for any step. The sigma arguments of
    ``update_position`` are accepted and ignored: a stationary gain does not follow the sensor's noise.
    """

    def __init__(self, sample_time_s: float = PAPER_GAIN_INTERVAL_S, position_interval_s: float | None = None,
                 heading_interval_s: float | None = None) -> None:
        for name, value in (("sample_time_s", sample_time_s), ("position_interval_s", position_interval_s),
                            ("heading_interval_s", heading_interval_s)):
            if value is not None and not value > 0.0:
                raise ValueError(f"{name} must be > 0, got {value}")
        self.sample_time_s = sample_time_s
        self._position_interval_s = position_interval_s
        self._heading_interval_s = heading_interval_s
        self.reset()

    def reset(self) -> None:
        """Back to no estimate; measured intervals are measured again."""
        self._north = _Axis(angle=False, interval_s=self._position_interval_s)
        self._east = _Axis(angle=False, interval_s=self._position_interval_s)
        self._psi = _Axis(angle=True, interval_s=self._heading_interval_s)
        self._t_s: float | None = None

    @property
    def position_gain(self) -> tuple[float, float] | None:
        """(L1, L2 1/s) of the north and east axes (None until an interval is known)."""
        return self._north.gain

    @property
    def heading_gain(self) -> tuple[float, float] | None:
        """(L1, L2 1/s) of the heading axis (None until an interval is known)."""
        return self._psi.gain

    @property
    def position_interval_s(self) -> float | None:
        """Design interval of the position axes (None while still being measured)."""
        return self._north.interval_s

    @property
    def heading_interval_s(self) -> float | None:
        """Design interval of the heading axis (None while still being measured)."""
        return self._psi.interval_s

    @property
    def initialised(self) -> bool:
        return self._north.initialised and self._psi.initialised

    def predict(self, t_s: float) -> None:
        last_t_s = self._t_s
        if last_t_s is None:
            self._t_s = t_s
        elif t_s > last_t_s:
            dt = t_s - last_t_s
            self._north.predict(dt)
            self._east.predict(dt)
            self._psi.predict(dt)
            self._t_s = t_s

    def update_position(self, t_s: float, north_m: float, east_m: float,
                        sigma_north_m: float | None = None, sigma_east_m: float | None = None) -> None:
        self.predict(t_s)
        self._north.correct(self._t_s, north_m)
        self._east.correct(self._t_s, east_m)

    def update_heading(self, t_s: float, psi_deg: float) -> None:
        self.predict(t_s)
        self._psi.correct(self._t_s, wrap_deg(psi_deg))

    def estimate(self) -> Estimate | None:
        north, psi = self._north, self._psi
        if not (north.initialised and psi.initialised):
            return None
        east = self._east
        return body_estimate(north.position, east.position, psi.position,
                             north.rate, east.rate, psi.rate)


# State order of FilterpyKalman: [x m, ẋ m/s, y m, ẏ m/s, ψ deg, ψ̇ deg/s].
_H_POSITION = np.array([[1.0, 0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0, 0]])
_H_HEADING = np.array([[0, 0, 0, 0, 1.0, 0]])


class FilterpyKalman:
    """A 6-state constant-velocity Kalman filter (filterpy) on [x, ẋ, y, ẏ, ψ, ψ̇].

    Process noise: continuous white acceleration per axis, Q(Δt) = S [[Δt³/3, Δt²/2], [Δt²/2, Δt]]
    (filterpy's Q_continuous_white_noise), with S = position_accel_psd_m2_s3 for x and y and
    heading_accel_psd_deg2_s3 for ψ; F(Δt) = [[1, Δt], [0, 1]] per axis, so a gap of any length is one
    exact prediction with the covariance it deserves, and the first fix after a gap gets a large gain.
    Defaults: S = 1e-3 m²/s³ (a turn's centripetal acceleration, ~0.007 m/s² at 0.8 m/s and 0.5 °/s,
    builds up over ~20 s: 0.007² × 20 ≈ 1e-3) and 0.01 deg²/s³ (r changing by ~0.5 °/s in 20 s).

    Measurement noise: R = diag(σ_north², σ_east²) from the DGPS's GST sigmas when given, else
    default_position_sigma_m (1.0 m, a plain DGPS); heading σ heading_sigma_deg (0.1°, a gyrocompass).
    Heading wrap: the measurement is unwrapped to within ±180° of the predicted ψ before filterpy forms
    the innovation (so the innovation is wrap(z − ψ)), and ψ is wrapped after the update.
    Each axis is initialised from its first measurement (rate 0, rate σ initial_rate_sigma_*).
    """

    def __init__(self, position_accel_psd_m2_s3: float = 1e-3, heading_accel_psd_deg2_s3: float = 0.01,
                 default_position_sigma_m: float = 1.0, heading_sigma_deg: float = 0.1,
                 initial_speed_sigma_m_s: float = 1.0, initial_rate_sigma_deg_s: float = 1.0) -> None:
        for name, value in (("position_accel_psd_m2_s3", position_accel_psd_m2_s3),
                            ("heading_accel_psd_deg2_s3", heading_accel_psd_deg2_s3),
                            ("default_position_sigma_m", default_position_sigma_m),
                            ("heading_sigma_deg", heading_sigma_deg),
                            ("initial_speed_sigma_m_s", initial_speed_sigma_m_s),
                            ("initial_rate_sigma_deg_s", initial_rate_sigma_deg_s)):
            if not value > 0.0:
                raise ValueError(f"{name} must be > 0, got {value}")
        self.position_accel_psd_m2_s3 = position_accel_psd_m2_s3
        self.heading_accel_psd_deg2_s3 = heading_accel_psd_deg2_s3
        self.default_position_sigma_m = default_position_sigma_m
        self.heading_sigma_deg = heading_sigma_deg
        self.initial_speed_sigma_m_s = initial_speed_sigma_m_s
        self.initial_rate_sigma_deg_s = initial_rate_sigma_deg_s
        self.reset()

    def reset(self) -> None:
        from filterpy.kalman import KalmanFilter

        self.kf = KalmanFilter(dim_x=6, dim_z=2)
        self.kf.P = np.zeros((6, 6))
        self._t_s: float | None = None
        self._have_position = False
        self._have_heading = False
        self.last_position_noise_m2: np.ndarray | None = None

    @property
    def initialised(self) -> bool:
        return self._have_position and self._have_heading

    def transition(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """F(Δt), Q(Δt) of the whole state."""
        from filterpy.common import Q_continuous_white_noise
        from scipy.linalg import block_diag

        axis_f = np.array([[1.0, dt_s], [0.0, 1.0]])
        f = block_diag(axis_f, axis_f, axis_f)
        q_pos = Q_continuous_white_noise(dim=2, dt=dt_s, spectral_density=self.position_accel_psd_m2_s3)
        q_psi = Q_continuous_white_noise(dim=2, dt=dt_s, spectral_density=self.heading_accel_psd_deg2_s3)
        return f, block_diag(q_pos, q_pos, q_psi)

    def predict(self, t_s: float) -> None:
        if self._t_s is not None and t_s > self._t_s and (self._have_position or self._have_heading):
            f, q = self.transition(t_s - self._t_s)
            self.kf.predict(F=f, Q=q)
            self.kf.x[4, 0] = wrap_deg(self.kf.x[4, 0])
        if self._t_s is None or t_s > self._t_s:
            self._t_s = t_s

    def position_noise(self, sigma_north_m: float | None, sigma_east_m: float | None) -> np.ndarray:
        """R of a fix: the GST sigmas when given (each falls back to the default on its own)."""
        sn = (sigma_north_m if sigma_north_m is not None and sigma_north_m > 0.0
              else self.default_position_sigma_m)
        se = (sigma_east_m if sigma_east_m is not None and sigma_east_m > 0.0
              else self.default_position_sigma_m)
        return np.diag([sn * sn, se * se])

    def update_position(self, t_s: float, north_m: float, east_m: float,
                        sigma_north_m: float | None = None, sigma_east_m: float | None = None) -> None:
        self.predict(t_s)
        r = self.position_noise(sigma_north_m, sigma_east_m)
        self.last_position_noise_m2 = r
        if not self._have_position:
            self.kf.x[0, 0], self.kf.x[1, 0], self.kf.x[2, 0], self.kf.x[3, 0] = north_m, 0.0, east_m, 0.0
            speed_var = self.initial_speed_sigma_m_s ** 2
            self.kf.P[0:4, 0:4] = np.diag([r[0, 0], speed_var, r[1, 1], speed_var])
            self._have_position = True
            return
        self.kf.update(np.array([[north_m], [east_m]]), R=r, H=_H_POSITION)

    def update_heading(self, t_s: float, psi_deg: float) -> None:
        self.predict(t_s)
        r = np.array([[self.heading_sigma_deg ** 2]])
        if not self._have_heading:
            self.kf.x[4, 0], self.kf.x[5, 0] = wrap_deg(psi_deg), 0.0
            self.kf.P[4:6, 4:6] = np.diag([r[0, 0], self.initial_rate_sigma_deg_s ** 2])
            self._have_heading = True
            return
        predicted = self.kf.x[4, 0]
        unwrapped = predicted + wrap_deg(psi_deg - predicted)
        self.kf.update(np.array([[unwrapped]]), R=r, H=_H_HEADING)
        self.kf.x[4, 0] = wrap_deg(self.kf.x[4, 0])

    def estimate(self) -> Estimate | None:
        if not self.initialised:
            return None
        x = self.kf.x[:, 0]
        return body_estimate(float(x[0]), float(x[2]), float(x[4]), float(x[1]), float(x[3]), float(x[5]))
