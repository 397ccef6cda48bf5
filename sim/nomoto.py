"""Nomoto steering models as plants: exact responses, sampled-record simulation and zig-zag trials.

First order (Wysocki eq. 19):  T r' + r = K δ,  ψ' = r.
Second order (eq. 24):         T1 T2 r'' + (T1 + T2) r' + r = K (T3 δ' + δ),  ψ' = r.
Units: δ in degrees, r in deg/s, ψ in degrees, K in 1/s, time constants in s. The Mariner-class
figures are those of the identification paper (eq. 20 and 26, after Hansen 1996).

State space (used by ``simulate``): first order x = [r, ψ]; second order x = [z, z', ψ] with
T1 T2 z'' + (T1 + T2) z' + z = δ and r = K (z + T3 z'), so δ' never appears.
Sampled rudder records are simulated exactly for their piecewise-linear interpolant
(first-order hold, ``method="foh"``) or their sample-and-hold (``"zoh"``), by the matrix exponential
of the augmented system.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

MARINER_K_PER_S = 0.1830
MARINER_T_S = 105.64
MARINER_T1_S = 7.91
MARINER_T2_S = 116.28
MARINER_T3_S = 18.55
MARINER_MAX_RUDDER_RATE_DEG_S = 3.5


@dataclass(frozen=True)
class NomotoFirstOrder:
    """T r' + r = K δ."""
    K_per_s: float
    T_s: float

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) with x = [r, ψ], outputs [r, ψ]."""
        a = np.array([[-1.0 / self.T_s, 0.0], [1.0, 0.0]])
        b = np.array([self.K_per_s / self.T_s, 0.0])
        return a, b, np.eye(2)

    def state_from_outputs(self, r_deg_s: float, psi_deg: float) -> np.ndarray:
        return np.array([r_deg_s, psi_deg])


@dataclass(frozen=True)
class NomotoSecondOrder:
    """T1 T2 r'' + (T1 + T2) r' + r = K (T3 δ' + δ); T = T1 + T2 − T3 (eq. 25)."""
    K_per_s: float
    T1_s: float
    T2_s: float
    T3_s: float

    @property
    def T_s(self) -> float:
        return self.T1_s + self.T2_s - self.T3_s

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) with x = [z, z', ψ], outputs [r, ψ]."""
        p = self.T1_s * self.T2_s
        s = self.T1_s + self.T2_s
        k = self.K_per_s
        a = np.array([[0.0, 1.0, 0.0], [-1.0 / p, -s / p, 0.0], [k, k * self.T3_s, 0.0]])
        b = np.array([0.0, 1.0 / p, 0.0])
        c = np.array([[k, k * self.T3_s, 0.0], [0.0, 0.0, 1.0]])
        return a, b, c

    def state_from_outputs(self, r_deg_s: float, psi_deg: float, z_rate: float = 0.0) -> np.ndarray:
        """A state with the given r, ψ (z' chosen, z solved from r = K (z + T3 z'))."""
        return np.array([r_deg_s / self.K_per_s - self.T3_s * z_rate, z_rate, psi_deg])


Plant = NomotoFirstOrder | NomotoSecondOrder

MARINER_FIRST_ORDER = NomotoFirstOrder(MARINER_K_PER_S, MARINER_T_S)
MARINER_SECOND_ORDER = NomotoSecondOrder(MARINER_K_PER_S, MARINER_T1_S, MARINER_T2_S, MARINER_T3_S)


@dataclass(frozen=True)
class SteeringRecord:
    """A sampled rudder–yaw record: t (s), δ (deg), r (deg/s), ψ (deg, unwrapped)."""
    t_s: np.ndarray
    delta_deg: np.ndarray
    r_deg_s: np.ndarray
    psi_deg: np.ndarray


def ramp_step_rudder_deg(t_s: np.ndarray, slope_deg_s: float = 1.4, hold_deg: float = 7.0) -> np.ndarray:
    """δ(t) = slope·t until it reaches hold, then hold (Wysocki eq. 22: 1.4 t, 7° from t = 5 s)."""
    t = np.asarray(t_s, dtype=float)
    return np.where(t < hold_deg / slope_deg_s, slope_deg_s * t, hold_deg)


def ramp_step_response(plant: NomotoFirstOrder, t_s: np.ndarray, slope_deg_s: float = 1.4,
                       hold_deg: float = 7.0) -> tuple[np.ndarray, np.ndarray]:
    """Exact (r, ψ) of the first-order model to ``ramp_step_rudder_deg`` from rest, r(0) = ψ(0) = 0.

    Ramp response R(τ) = K s (τ − T (1 − e^{−τ/T})), its integral
    Ψ(τ) = K s (τ²/2 − T τ + T² (1 − e^{−τ/T})); the step is a ramp minus the ramp delayed by t_r.
    """
    t = np.asarray(t_s, dtype=float)
    k, tc = plant.K_per_s, plant.T_s
    t_ramp = hold_deg / slope_deg_s

    def ramp(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau = np.maximum(tau, 0.0)
        one_minus = -np.expm1(-tau / tc)
        return (k * slope_deg_s * (tau - tc * one_minus),
                k * slope_deg_s * (tau ** 2 / 2 - tc * tau + tc ** 2 * one_minus))

    r_a, psi_a = ramp(t)
    r_b, psi_b = ramp(t - t_ramp)
    return r_a - r_b, psi_a - psi_b


def exponential_rudder_deg(t_s: np.ndarray, amplitude_deg: float = 7.0, rate_per_s: float = 1.78
                           ) -> np.ndarray:
    """δ(t) = A (1 − e^{−κ t}) (Wysocki eq. 27: 7 (1 − e^{−1.78 t}))."""
    return -amplitude_deg * np.expm1(-rate_per_s * np.asarray(t_s, dtype=float))


def exponential_response(plant: NomotoSecondOrder, t_s: np.ndarray, amplitude_deg: float = 7.0,
                         rate_per_s: float = 1.78) -> tuple[np.ndarray, np.ndarray]:
    """Exact (r, ψ) of the second-order model to ``exponential_rudder_deg`` from rest.

    R(s) = K (T3 s + 1) / ((T1 s + 1)(T2 s + 1)) · A κ / (s (s + κ)): four simple poles
    p ∈ {0, −1/T1, −1/T2, −κ} (distinct for the data used), r(t) = Σ c_p e^{p t} with residues
    c_p = N(p)/D'(p); ψ(t) = c_0 t + Σ_{p≠0} c_p (e^{p t} − 1)/p.
    """
    t = np.asarray(t_s, dtype=float)
    k, t1, t2, t3 = plant.K_per_s, plant.T1_s, plant.T2_s, plant.T3_s
    num = np.poly1d([k * amplitude_deg * rate_per_s * t3, k * amplitude_deg * rate_per_s])
    den = np.poly1d([t1, 1.0]) * np.poly1d([t2, 1.0]) * np.poly1d([1.0, rate_per_s, 0.0])
    poles = [0.0, -1.0 / t1, -1.0 / t2, -rate_per_s]
    if min(abs(p - q) for i, p in enumerate(poles) for q in poles[i + 1:]) < 1e-9:
        raise ValueError("repeated poles: the closed form assumes distinct T1, T2, 1/κ")
    dden = den.deriv()
    r = np.zeros_like(t)
    psi = np.zeros_like(t)
    for p in poles:
        c = num(p) / dden(p)
        r += c * np.exp(p * t)
        psi += c * t if p == 0.0 else c * np.expm1(p * t) / p
    return r, psi


def _hold_matrices(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Φ, Γ0, Γ1 with x_{j+1} = Φ x_j + Γ0 u_j + Γ1 u_{j+1}, exact for u linear over the step."""
    n = len(a)
    big = np.zeros((n + 2, n + 2))
    big[:n, :n] = a * dt
    big[:n, n] = b * dt
    big[n, n + 1] = 1.0
    e = scipy.linalg.expm(big)
    phi, gam1_int, gam2 = e[:n, :n], e[:n, n], e[:n, n + 1]
    # u(τ) = u_j + (u_{j+1} − u_j) τ/dt ⇒ x_{j+1} = Φ x_j + ∫Φ(dt−τ)B dτ u_j + (…)(u_{j+1} − u_j)
    return phi, gam1_int - gam2, gam2


def simulate(plant: Plant, t_s: np.ndarray, delta_deg: np.ndarray, x0: np.ndarray | None = None,
             method: str = "foh") -> SteeringRecord:
    """Response (r, ψ) to a sampled rudder record, exact for its hold (``foh`` linear, ``zoh`` steps).

    Uniform sampling runs as one linear filter per mode (fast enough for hour-long records);
    non-uniform sampling steps the exact transition for each interval.
    """
    t = np.asarray(t_s, dtype=float)
    u = np.asarray(delta_deg, dtype=float)
    if method not in ("foh", "zoh"):
        raise ValueError(f"method {method!r}: use 'foh' or 'zoh'")
    a, b, c = plant.state_space()
    n = len(a)
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    dt = np.diff(t)
    if dt.size and np.ptp(dt) <= 1e-9 * dt[0]:
        states = _simulate_uniform(a, b, float(dt[0]), u, x, method)
    else:
        states = np.empty((len(t), n))
        states[0] = x
        for j, h in enumerate(dt):
            phi, g0, g1 = _hold_matrices(a, b, float(h))
            if method == "zoh":
                g0, g1 = g0 + g1, 0.0 * g1
            x = phi @ x + g0 * u[j] + g1 * u[j + 1]
            states[j + 1] = x
    out = states @ c.T
    return SteeringRecord(t, u, out[:, 0], out[:, 1])


def _simulate_uniform(a: np.ndarray, b: np.ndarray, dt: float, u: np.ndarray, x0: np.ndarray,
                      method: str) -> np.ndarray:
    """States on a uniform grid by modal decomposition: each mode q_{j+1} = λ q_j + g0 u_j + g1 u_{j+1}."""
    forced, free = _modal_responses(a, b, dt, u, method)
    return forced + free @ x0


def _modal_responses(a: np.ndarray, b: np.ndarray, dt: float, u: np.ndarray, method: str
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(forced states N × n from rest, free states N × n × n for x0 = each unit vector)."""
    phi, g0, g1 = _hold_matrices(a, b, dt)
    if method == "zoh":
        g0, g1 = g0 + g1, np.zeros_like(g1)
    lam, vec = np.linalg.eig(phi)
    if np.all(np.abs(lam.imag) <= 1e-14):
        lam, vec = lam.real, vec.real
    inv = np.linalg.inv(vec)
    h0, h1 = inv @ g0, inv @ g1
    steps = np.arange(len(u))
    u_prev = np.concatenate([[0.0], u[:-1]])
    modes = np.empty((len(u), len(lam)), dtype=lam.dtype)
    powers = np.empty((len(u), len(lam)), dtype=lam.dtype)
    for i, li in enumerate(lam):
        # q_j = λ q_{j−1} + h1 u_j + h0 u_{j−1} for j ≥ 1, from q_0 = 0
        drive = h1[i] * u + h0[i] * u_prev
        drive[0] = 0.0
        modes[:, i] = scipy.signal.lfilter([1.0], [1.0, -li], drive)
        powers[:, i] = li ** steps
    forced = np.real(modes @ vec.T)
    free = np.real((powers[:, None, :] * vec[None, :, :]) @ inv)  # V Λ^j V⁻¹ for every j
    return forced, free


def response_with_free_basis(plant: Plant, t_s: np.ndarray, delta_deg: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Outputs [r, ψ] forced from rest (N × 2) and the free responses to unit initial states
    (N × 2 × n), exact for the linearly interpolated rudder: y = forced + free @ x0.
    """
    t = np.asarray(t_s, dtype=float)
    u = np.asarray(delta_deg, dtype=float)
    a, b, c = plant.state_space()
    dt = np.diff(t)
    if dt.size and np.ptp(dt) <= 1e-9 * dt[0]:
        forced, free = _modal_responses(a, b, float(dt[0]), u, "foh")
        return forced @ c.T, c[None, :, :] @ free
    forced = simulate(plant, t, u)
    n = len(a)
    free = [simulate(plant, t, np.zeros_like(u), x0=np.eye(n)[j]) for j in range(n)]
    return (np.column_stack([forced.r_deg_s, forced.psi_deg]),
            np.stack([np.column_stack([f.r_deg_s, f.psi_deg]) for f in free], axis=2))


def zigzag(plant: Plant, amplitude_deg: float = 10.0, switch_heading_deg: float | None = None,
           rudder_rate_deg_s: float = MARINER_MAX_RUDDER_RATE_DEG_S, duration_s: float = 600.0,
           dt_s: float = 0.1, substeps: int = 10) -> SteeringRecord:
    """A Kempf zig-zag: rudder to ±A, reversed when the heading change reaches ±A_switch.

    The rudder command flips at sample instants (as a trial controller would) and the rudder
    follows at its rate limit; the plant is stepped exactly for the (piecewise-linear) rudder on
    a grid ``substeps`` times finer than dt_s and returned at dt_s. Works for either sign of K:
    the switch is on the heading change the current rudder produces.
    """
    switch = amplitude_deg if switch_heading_deg is None else switch_heading_deg
    a, b, c = plant.state_space()
    h = dt_s / substeps
    phi, g0, g1 = _hold_matrices(a, b, h)
    n_out = int(round(duration_s / dt_s)) + 1
    x = np.zeros(len(a))
    rudder, command = 0.0, amplitude_deg
    sign_k = np.sign(plant.K_per_s)
    t_out, d_out, y_out = np.arange(n_out) * dt_s, np.empty(n_out), np.empty((n_out, 2))
    max_move = rudder_rate_deg_s * h
    for j in range(n_out):
        y = c @ x
        d_out[j], y_out[j] = rudder, y
        turn = y[1] * sign_k * np.sign(command)
        if turn >= switch:
            command = -command
        for _ in range(substeps):
            nxt = rudder + float(np.clip(command - rudder, -max_move, max_move))
            x = phi @ x + g0 * rudder + g1 * nxt
            rudder = nxt
    return SteeringRecord(t_out, d_out, y_out[:, 0], y_out[:, 1])
