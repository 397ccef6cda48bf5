"""The steering-model structures of issue 21, written once: the equations, their simulation and the
speed scaling. Both the estimators (hil.ident.steering) and the validation simulate through these.

Units and signs: r in deg/s, δ in deg, ψ in deg, t in s; K in 1/s, time constants in s, n3 in
s²/deg²; the project's convention (rudder + turns the bow to port, so K < 0 for the Blue Lady).

    nomoto1:  T r' + r = K (δ − δ0)                                    state (ψ, r)
    norrbin:  T r' + r + n3 r³ = K (δ − δ0)                            state (ψ, r)
    nomoto2:  T1 T2 r'' + (T1 + T2) r' + r = K (δ − δ0 + T3 δ')        state (ψ, r, r')

with ψ' = r in every one. δ0 is the rudder-equivalent disturbance (deg): a number, or a function
of t for a slowly varying one. Optionally (``psi_gain``, deg of rudder per deg of heading, and
``psi_ref_deg``) it also varies with the heading, δ0 + psi_gain (ψ − psi_ref): the wind's yaw moment
changes with the heading through a zig-zag (hil.ident.steering estimates it per trial). δ' is the
rudder's rate (deg/s); on a sampled record it is the slope of the linear interpolant.

Non-dimensional form (time unit L/U, U the speed through the water, L the length):
    K' = K L/U,  T' = T U/L  (T1', T2', T3' alike),  n3' = n3 (U/L)²,  r' = r L/U (deg),
so T' dr'/dt' + r' + n3' r'³ = K' δ: the same equation in t' = t U/L. Several trials at different
speeds share one non-dimensional model; a trial at speed U uses K = K' U/L, T = T' L/U,
n3 = n3' (L/U)².
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

MODELS = ("nomoto1", "nomoto2", "norrbin")
BLUE_LADY_LENGTH_M = 13.78
# RK4 on steps of at most this (s): the fastest Blue Lady mode (T2 ≈ 5 s, or 3 n3 r²/T in Norrbin)
# is far slower, so the truncation error is negligible beside a sample's noise.
MAX_STEP_S = 0.1

Params = Mapping[str, float]
Disturbance = float | Callable[[float], float]


def parameter_names(model: str) -> tuple[str, ...]:
    """The physical parameters of a structure, in the JSON's names."""
    return {"nomoto1": ("K", "T", "delta0_deg"),
            "norrbin": ("K", "T", "n3", "delta0_deg"),
            "nomoto2": ("K", "T1", "T2", "T3", "delta0_deg")}[_check_model(model)]


def state_size(model: str) -> int:
    """2 for (ψ, r), 3 for (ψ, r, r')."""
    return 3 if _check_model(model) == "nomoto2" else 2


def _check_model(model: str) -> str:
    if model not in MODELS:
        raise ValueError(f"model {model!r}: use one of {', '.join(MODELS)}")
    return model


def _delta0(params: Params, t_s: float) -> float:
    d0 = params.get("delta0_deg", 0.0)
    return float(d0(t_s)) if callable(d0) else float(d0 or 0.0)


def nomoto1_rhs(state: np.ndarray, delta_deg: float, params: Params, t_s: float = 0.0) -> np.ndarray:
    """(ψ', r') of T r' + r = K (δ − δ0)."""
    r = state[1]
    return np.array([r, (params["K"] * (delta_deg - _delta0(params, t_s)) - r) / params["T"]])


def norrbin_rhs(state: np.ndarray, delta_deg: float, params: Params, t_s: float = 0.0) -> np.ndarray:
    """(ψ', r') of T r' + r + n3 r³ = K (δ − δ0)."""
    r = state[1]
    drive = params["K"] * (delta_deg - _delta0(params, t_s))
    # r * r * r, not r ** 3: numpy's power is ~18x slower on arrays of negative rates, and the
    # horizon predictions run this on every start at once
    return np.array([r, (drive - r - params["n3"] * (r * r * r)) / params["T"]])


def nomoto2_rhs(state: np.ndarray, delta_deg: float, params: Params, t_s: float = 0.0,
                delta_rate_deg_s: float = 0.0) -> np.ndarray:
    """(ψ', r', r'') of T1 T2 r'' + (T1 + T2) r' + r = K (δ − δ0 + T3 δ')."""
    t1, t2 = params["T1"], params["T2"]
    r, r_dot = state[1], state[2]
    drive = params["K"] * (delta_deg - _delta0(params, t_s) + params["T3"] * delta_rate_deg_s)
    return np.array([r, r_dot, (drive - r - (t1 + t2) * r_dot) / (t1 * t2)])


def rhs(model: str, state: np.ndarray, delta_deg: float, params: Params, t_s: float = 0.0,
        delta_rate_deg_s: float = 0.0) -> np.ndarray:
    """The right-hand side of any structure (δ' is used by nomoto2 only)."""
    if _check_model(model) == "nomoto2":
        return nomoto2_rhs(state, delta_deg, params, t_s, delta_rate_deg_s)
    return (norrbin_rhs if model == "norrbin" else nomoto1_rhs)(state, delta_deg, params, t_s)


def steady_rate_deg_s(model: str, params: Params, delta_deg: float) -> float:
    """The steady turning rate r for a constant rudder (the real root of the Norrbin cubic)."""
    drive = params["K"] * (delta_deg - float(params.get("delta0_deg", 0.0) or 0.0))
    n3 = params.get("n3", 0.0) if model == "norrbin" else 0.0
    if not n3:
        return drive
    roots = np.roots([n3, 0.0, 1.0, -drive])
    real = roots[np.abs(roots.imag) < 1e-9 * max(1.0, abs(drive))].real
    return float(real[np.argmin(np.abs(real - drive))])


def simulate(model: str, params: Params, t_s: np.ndarray, delta_deg: np.ndarray, psi0_deg: float,
             r0_deg_s: float, r_dot0_deg_s2: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Free-run (ψ, r) on the sampled rudder, from ψ(t0) = psi0, r(t0) = r0 (and r'(t0) for nomoto2).

    The rudder is its linear interpolant (δ' the slope of each interval); classical RK4 with each
    sample interval split into steps of at most MAX_STEP_S, on plain floats (a 15-minute record at
    10 Hz in a few tens of ms). The steps evaluate the same equations as the *_rhs functions.
    Returns arrays the length of t_s.
    """
    _check_model(model)
    t = [float(x) for x in np.asarray(t_s, dtype=float)]
    u = [float(x) for x in np.asarray(delta_deg, dtype=float)]
    d0 = params.get("delta0_deg", 0.0)
    offset: Callable[[float], float] = (lambda _t: float(d0 or 0.0)) if not callable(d0) else d0
    gain, ref = float(params.get("psi_gain", 0.0) or 0.0), float(params.get("psi_ref_deg", 0.0) or 0.0)
    accel = _acceleration(model, params, offset, gain, ref)
    second_order = model == "nomoto2"
    psi_out, r_out = np.empty(len(t)), np.empty(len(t))
    psi, r, r_dot = float(psi0_deg), float(r0_deg_s), float(r_dot0_deg_s2)
    psi_out[0], r_out[0] = psi, r
    for j in range(len(t) - 1):
        h_total = t[j + 1] - t[j]
        steps = max(1, int(math.ceil(h_total / MAX_STEP_S - 1e-9)))
        h = h_total / steps
        slope = (u[j + 1] - u[j]) / h_total
        for k in range(steps):
            tau = t[j] + k * h
            psi, r, r_dot = _rk4(accel, second_order, psi, r, r_dot, tau, h, u[j] + slope * k * h,
                                 slope)
        psi_out[j + 1], r_out[j + 1] = psi, r
    if not (np.all(np.isfinite(psi_out)) and np.all(np.isfinite(r_out))):
        raise FloatingPointError(f"{model} diverged in the simulation (parameters {dict(params)})")
    return psi_out, r_out


Acceleration = Callable[[float, float, float, float, float, float], float]


def _acceleration(model: str, params: Params, offset: Callable[[float], float], psi_gain: float,
                  psi_ref: float) -> Acceleration:
    """The highest derivative (r' or r'') as a float function of (ψ, r, r', δ, δ', t)."""
    k = float(params["K"])

    def disturbance(psi: float, t: float) -> float:
        return offset(t) + psi_gain * (psi - psi_ref)
    if model == "nomoto2":
        t1, t2, t3 = float(params["T1"]), float(params["T2"]), float(params["T3"])
        return lambda psi, r, r_dot, d, d_rate, t: (k * (d - disturbance(psi, t) + t3 * d_rate) - r
                                                    - (t1 + t2) * r_dot) / (t1 * t2)
    tc = float(params["T"])
    n3 = float(params.get("n3", 0.0)) if model == "norrbin" else 0.0
    return lambda psi, r, _r_dot, d, _d_rate, t: (k * (d - disturbance(psi, t)) - r - n3 * r * r * r) / tc


def _rk4(accel: Acceleration, second_order: bool, psi: float, r: float, r_dot: float, t: float,
         h: float, d: float, slope: float) -> tuple[float, float, float]:
    """One RK4 step of ψ' = r and (second order) r' = r_dot, r_dot' = accel, or (first) r' = accel.
    For first-order structures r_dot is carried as r' itself (unused by the acceleration)."""
    half, d_half, d_end = 0.5 * h, d + 0.5 * h * slope, d + h * slope
    if not second_order:  # state (ψ, r)
        k1 = accel(psi, r, 0.0, d, slope, t)
        r2 = r + half * k1
        k2 = accel(psi + half * r, r2, 0.0, d_half, slope, t + half)
        r3 = r + half * k2
        k3 = accel(psi + half * r2, r3, 0.0, d_half, slope, t + half)
        r4 = r + h * k3
        k4 = accel(psi + h * r3, r4, 0.0, d_end, slope, t + h)
        psi_new = psi + h / 6.0 * (r + 2.0 * r2 + 2.0 * r3 + r4)
        return psi_new, r + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), k4
    a1 = accel(psi, r, r_dot, d, slope, t)
    r2, rd2 = r + half * r_dot, r_dot + half * a1
    a2 = accel(psi + half * r, r2, rd2, d_half, slope, t + half)
    r3, rd3 = r + half * rd2, r_dot + half * a2
    a3 = accel(psi + half * r2, r3, rd3, d_half, slope, t + half)
    r4, rd4 = r + h * rd3, r_dot + h * a3
    a4 = accel(psi + h * r3, r4, rd4, d_end, slope, t + h)
    psi_new = psi + h / 6.0 * (r + 2.0 * r2 + 2.0 * r3 + r4)
    r_new = r + h / 6.0 * (r_dot + 2.0 * rd2 + 2.0 * rd3 + rd4)
    return psi_new, r_new, r_dot + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


def to_nondimensional(model: str, params: Params, speed_m_s: float, length_m: float) -> dict[str, float]:
    """K' = K L/U, T' = T U/L (T1', T2', T3' alike), n3' = n3 (U/L)²; δ0 is an angle, unchanged."""
    scale = _time_scale_s(speed_m_s, length_m)
    out: dict[str, float] = {}
    for name in parameter_names(model):
        value = params[name]
        if name == "K":
            out["K_prime"] = value * scale
        elif name in ("T", "T1", "T2", "T3"):
            out[f"{name}_prime"] = value / scale
        elif name == "n3":
            out["n3_prime"] = value / scale ** 2
        else:
            out[name] = value
    return out


def from_nondimensional(model: str, nondimensional: Params, speed_m_s: float,
                        length_m: float) -> dict[str, float]:
    """The dimensional parameters at speed U (the inverse of to_nondimensional)."""
    scale = _time_scale_s(speed_m_s, length_m)
    out: dict[str, float] = {}
    for name in parameter_names(model):
        if name == "K":
            out[name] = nondimensional["K_prime"] / scale
        elif name in ("T", "T1", "T2", "T3"):
            out[name] = nondimensional[f"{name}_prime"] * scale
        elif name == "n3":
            out[name] = nondimensional["n3_prime"] * scale ** 2
        else:
            out[name] = float(nondimensional.get(name, 0.0))
    return out


def _time_scale_s(speed_m_s: float, length_m: float) -> float:
    """L/U (s), the non-dimensional time unit."""
    if not (speed_m_s > 0.0 and length_m > 0.0):
        raise ValueError(f"speed {speed_m_s} m/s and length {length_m} m must be positive")
    return length_m / speed_m_s
