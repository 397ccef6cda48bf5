"""The lake's weather as random processes: gusty wind, a slowly varying current, wave forces.

Usage::

    weather = Weather(environment, np.random.default_rng([seed, 3]))
    sample = weather.advance(0.05)   # the weather over the next 0.05 s (held over the plant step)

``sim.environment.Environment`` holds the settings (all off by default, so a mission without them
sails the constant wind and current exactly as before, draw for draw). Every process is a linear
filter driven by Gaussian white noise and discretized exactly for the step h (a Gauss–Markov
process x_{k+1} = e^{−h/T} x_k + σ √(1 − e^{−2h/T}) w_k; the wave filter by Van Loan's method), so
its statistics do not depend on the plant step. One generator feeds all of them, seeded from the
mission seed by the caller: the same seed gives the same weather.

Processes (sources):

- **Gusts** (wind speed): U(t) = max(0, U_mean + u_g(t)), u_g first-order Gauss–Markov with standard
  deviation gust_sigma_m_s and correlation time gust_time_constant_s. A first-order Gauss–Markov gust
  is the low-order stand-in for a Davenport/Harris gust spectrum that Fossen (2021, *Handbook of
  Marine Craft Hydrodynamics and Motion Control*, 2nd ed., §10.1.2) and Sørensen (2011) use in
  simulation; over a lake a turbulence intensity σ_u/U of 0.15–0.25 is typical near the surface
  (ESDU 85020; Stull 1988). The wind direction wanders the same way (wind_direction_sigma_deg,
  wind_direction_time_constant_s).
- **Current**: each of the north and east components is the mean plus a first-order Gauss–Markov
  process (current_sigma_m_s, current_time_constant_s): Fossen §10.3 ("slowly varying current,
  a first-order Gauss–Markov process"). A small lake has wind-driven drift and seiche currents of a
  few cm/s that change over minutes. The current's own acceleration is left out of ν̇ (with σ of
  a few cm/s over hundreds of seconds it is below 1e-4 m/s²).
- **First-order wave forces** (sway force, yaw moment): Fossen §10.2.4's linear wave response
  approximation, y(s) = K_w s / (s² + 2 λ ω_0 s + ω_0²) · w(s), fitted to a JONSWAP spectrum with
  ω_0 = 2π / T_p (wave_peak_period_s) and λ ≈ 0.1 (wave_damping_ratio); K_w is set so that the output
  has the standard deviation wave_sway_sigma_n (N) and wave_yaw_sigma_nm (N·m). A lake's sea is
  fetch-limited: ``fetch_limited_sea`` gives its H_s and T_p (JONSWAP, Hasselmann et al. 1973, as
  in the Shore Protection Manual, CERC 1984). The waves are the lake's own (the 1:24 model sails
  real water), so they are short against the 13.78 m hull (T_p ≈ 1.3 s, λ ≈ 2.6 m at 4 m/s wind and
  a 2 km fetch) and their yaw moment is small and fast; the sway and yaw sigmas are settings.
  The sea is treated as short-crested and direction-independent, and the encounter frequency is
  taken as ω_0: the shift ω_0² U cos β / g reaches 40 % at 0.8 m/s, but it only moves the force in
  frequency, far above the boat's yaw bandwidth (0.02–0.2 rad/s), where the hull filters it out.
- **Slowly varying wave drift** (sway force, yaw moment): the second-order forces as Fossen §10.2.4
  writes them for simulation, a slowly varying bias; here first-order Gauss–Markov with
  drift_sway_sigma_n, drift_yaw_sigma_nm and drift_time_constant_s (zero mean: the mean drift of a
  short-crested sea with the boat sailing several courses is taken into the current).
- **Steady yaw moment** (yaw_moment_bias_nm, body axes, N·m): what the hull model has no term for and
  a real single-screw model has: the propeller's transverse force, an asymmetric trim or windage.
  It sets the rudder the boat needs on a straight leg (the paper's lake δ_E of 11.5° on a route of
  long straight legs says that rudder was large).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.environment import Environment

GRAVITY_M_S2 = 9.81
_NOISE_BLOCK = 4096  # normal draws fetched at once (one generator call per block keeps the step cheap)
_CHANNELS = 10       # gust, direction, current N, current E, wave sway (2), wave yaw (2),
                     # drift sway, drift yaw


def fetch_limited_sea(wind_m_s: float, fetch_m: float) -> tuple[float, float]:
    """Significant wave height H_s (m) and peak period T_p (s) of a fetch-limited sea (JONSWAP).

    g H_s / U² = 1.6e−3 (g F / U²)^½,  g T_p / U = 0.286 (g F / U²)^⅓  (CERC 1984, eq. 3-33, 3-34,
    with U the wind at 10 m). Lake Silm: a 4 m/s wind over a 2 km fetch gives H_s ≈ 0.09 m, T_p ≈ 1.25 s.
    """
    if wind_m_s <= 0.0 or fetch_m <= 0.0:
        raise ValueError(f"wind and fetch must be > 0, got {wind_m_s}, {fetch_m}")
    nondimensional_fetch = GRAVITY_M_S2 * fetch_m / wind_m_s ** 2
    height = 1.6e-3 * math.sqrt(nondimensional_fetch) * wind_m_s ** 2 / GRAVITY_M_S2
    period = 0.286 * nondimensional_fetch ** (1.0 / 3.0) * wind_m_s / GRAVITY_M_S2
    return height, period


@dataclass(slots=True)
class WeatherSample:
    """The weather held over one plant step: wind (FROM deg, m/s), current (north, east m/s) and the
    wave forces on the hull in body axes (sway N, yaw moment N·m; first order plus slow drift).

    A value, not declared frozen for speed, as ``sim.truth.Truth``: one is built per plant step.
    """
    wind_speed_m_s: float
    wind_from_deg: float
    current_north_m_s: float
    current_east_m_s: float
    wave_sway_n: float
    wave_yaw_nm: float


class _GaussMarkov:
    """x' = −x/T + w, stationary standard deviation sigma, discretized exactly per step length."""

    __slots__ = ("sigma", "time_constant_s", "value", "_cache")

    def __init__(self, sigma: float, time_constant_s: float, initial: float) -> None:
        self.sigma = sigma
        self.time_constant_s = time_constant_s
        self.value = initial
        self._cache: dict[float, tuple[float, float]] = {}

    def advance(self, h: float, noise: float) -> float:
        coefficients = self._cache.get(h)
        if coefficients is None:
            decay = math.exp(-h / self.time_constant_s)
            coefficients = (decay, self.sigma * math.sqrt(1.0 - decay * decay))
            self._cache[h] = coefficients
        self.value = coefficients[0] * self.value + coefficients[1] * noise
        return self.value


class _WaveResponse:
    """Fossen's linear wave response y = K_w s / (s² + 2λω_0 s + ω_0²) w on a 2-state filter
    [ξ, ξ'] (ξ'' = −ω_0² ξ − 2λω_0 ξ' + w, y = K_w ξ'), scaled so std(y) = sigma; exact discretization."""

    __slots__ = ("sigma", "omega", "damping", "state", "_cache")

    def __init__(self, sigma: float, peak_period_s: float, damping: float, initial: np.ndarray) -> None:
        self.sigma = sigma
        self.omega = 2.0 * math.pi / peak_period_s
        self.damping = damping
        self.state = initial  # stationary start, in units where std(ξ') = 1
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _discrete(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Φ = e^{Ah} and the Cholesky factor of Q_d of the filter normalised to std(ξ') = 1.

        The white-noise intensity 4λω_0 makes the stationary covariance P = diag(1/ω_0², 1), so
        Q_d = P − Φ P Φᵀ (the discrete Lyapunov equation of a stationary process). Unlike Van
        Loan's method this needs only e^{Ah} of the stable A, which cannot overflow: with a short
        peak period, heavy damping and the longest plant step, Van Loan's e^{−Ah} reached e^125
        and its Q_d was lost to rounding."""
        from scipy.linalg import expm  # here, once per step length: only waves need scipy.linalg

        w0, lam = self.omega, self.damping
        a = np.array([[0.0, 1.0], [-w0 * w0, -2.0 * lam * w0]])
        phi = expm(a * h)
        stationary = np.diag([1.0 / (w0 * w0), 1.0])
        q_d = stationary - phi @ stationary @ phi.T
        q_d = 0.5 * (q_d + q_d.T)
        try:
            return phi, np.linalg.cholesky(q_d + 1e-15 * np.eye(2))
        except np.linalg.LinAlgError:  # rounding left Q_d a hair short of definite: its square root
            values, vectors = np.linalg.eigh(q_d)
            return phi, vectors * np.sqrt(np.clip(values, 0.0, None))

    def advance(self, h: float, noise: tuple[float, float]) -> float:
        matrices = self._cache.get(h)
        if matrices is None:
            matrices = self._discrete(h)
            self._cache[h] = matrices
        phi, chol = matrices
        self.state = phi @ self.state + chol @ np.asarray(noise)
        return self.sigma * float(self.state[1])


class Weather:
    """The random weather of an ``Environment`` (module docstring), advanced one plant step at a time."""

    def __init__(self, environment: Environment, rng: np.random.Generator) -> None:
        self.environment = environment
        self._rng = rng
        self._noise: list[list[float]] = []
        self._row = 0
        env = environment
        first = self._draws()  # the stationary initial state of every process
        self._gust = _GaussMarkov(env.gust_sigma_m_s, env.gust_time_constant_s, env.gust_sigma_m_s * first[0])
        self._direction = _GaussMarkov(env.wind_direction_sigma_deg, env.wind_direction_time_constant_s,
                                       env.wind_direction_sigma_deg * first[1])
        self._current_north = _GaussMarkov(env.current_sigma_m_s, env.current_time_constant_s,
                                           env.current_sigma_m_s * first[2])
        self._current_east = _GaussMarkov(env.current_sigma_m_s, env.current_time_constant_s,
                                          env.current_sigma_m_s * first[3])
        lam, w0 = env.wave_damping_ratio, 2.0 * math.pi / env.wave_peak_period_s
        # stationary [ξ, ξ'] of the normalised filter: var ξ' = 1, var ξ = 1/ω_0², uncorrelated
        self._wave_sway = _WaveResponse(env.wave_sway_sigma_n, env.wave_peak_period_s, lam,
                                        np.array([first[4] / w0, first[5]]))
        self._wave_yaw = _WaveResponse(env.wave_yaw_sigma_nm, env.wave_peak_period_s, lam,
                                       np.array([first[6] / w0, first[7]]))
        self._drift_sway = _GaussMarkov(env.drift_sway_sigma_n, env.drift_time_constant_s,
                                        env.drift_sway_sigma_n * first[8])
        self._drift_yaw = _GaussMarkov(env.drift_yaw_sigma_nm, env.drift_time_constant_s,
                                       env.drift_yaw_sigma_nm * first[9])
        self._mean_north, self._mean_east = env.current_ned_m_s()
        self.sample = self._sample(self._wave_sway.sigma * self._wave_sway.state[1],
                                   self._wave_yaw.sigma * self._wave_yaw.state[1])

    def _draws(self) -> list[float]:
        """The next row of _CHANNELS standard normals, as Python floats: numpy scalars would carry
        into every process value and from there into the plant's RK4, where each arithmetic
        operation on one costs several times a float's (the values are the same IEEE doubles)."""
        if self._row >= len(self._noise):
            self._noise = self._rng.standard_normal((_NOISE_BLOCK, _CHANNELS)).tolist()
            self._row = 0
        row = self._noise[self._row]
        self._row += 1
        return row

    def _sample(self, wave_sway_n: float, wave_yaw_nm: float) -> WeatherSample:
        env = self.environment
        return WeatherSample(
            wind_speed_m_s=(max(0.0, env.wind_speed_m_s + self._gust.value) if env.wind_speed_m_s > 0.0
                            else 0.0),
            wind_from_deg=env.wind_from_deg + self._direction.value,
            current_north_m_s=self._mean_north + self._current_north.value,
            current_east_m_s=self._mean_east + self._current_east.value,
            wave_sway_n=float(wave_sway_n) + self._drift_sway.value,
            wave_yaw_nm=float(wave_yaw_nm) + self._drift_yaw.value + env.yaw_moment_bias_nm)

    def advance(self, h: float) -> WeatherSample:
        """Move every process on by h (s) and return the weather to hold over the next step."""
        noise = self._draws()
        self._gust.advance(h, noise[0])
        self._direction.advance(h, noise[1])
        self._current_north.advance(h, noise[2])
        self._current_east.advance(h, noise[3])
        sway = self._wave_sway.advance(h, (noise[4], noise[5]))
        yaw = self._wave_yaw.advance(h, (noise[6], noise[7]))
        self._drift_sway.advance(h, noise[8])
        self._drift_yaw.advance(h, noise[9])
        self.sample = self._sample(sway, yaw)
        return self.sample
