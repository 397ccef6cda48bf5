"""Residual whiteness and simulated fit of an identified steering model (issue 21, parts 4 and 6).

Residuals: the output-error residual of the heading over a short horizon. Each trial is cut into
spans of ``RESIDUAL_HORIZON_S``, START_RATE_SMOOTH_S apart; on each, the model is simulated
(hil.ident.structures) from the measured heading and (smoothed) rate at the span's start, with the
measured rudder and the estimated disturbance, and ε_j = ψ(t_j + h) − ψ̂_j(t_j + h). A model that
has captured the dynamics leaves ε_j that do not remember one another (measurement noise and the
disturbance's short memory); an error in K, T or the structure shows as a run of residuals of one
sign following the rudder.
(The free-run residual over a whole trial is not usable for a whiteness test: any disturbance
integrates into a heading drift, so it is never white.)

Reported: the lag-1 autocorrelation of ε and the Ljung–Box portmanteau p-value over
m = min(10, n/5) lags, Q = n (n + 2) Σ ρ_l²/(n − l) ~ χ²(m) under whiteness.

Fit: 100 (1 − ‖ψ − ψ̂‖/‖ψ − ψ̄‖) of the free run over a trial, from its first heading and rate
(the measure of MATLAB's ``compare``).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from hil.ident import structures
from hil.ident.excitation import rate_from_heading, smoothed
from hil.ident.quantiles import chi2_survival

RESIDUAL_HORIZON_S = 10.0
# The start rate of each prediction: the rate averaged over this (s), so that the gyro's noise does
# not dominate the residual.
START_RATE_SMOOTH_S = 2.0


def start_rate(t_s: np.ndarray, psi_deg: np.ndarray, r_deg_s: np.ndarray | None) -> np.ndarray:
    """The measured rate smoothed for starting simulations (from the heading if no rate is logged)."""
    rate = rate_from_heading(t_s, psi_deg) if r_deg_s is None else np.asarray(r_deg_s, dtype=float)
    return smoothed(t_s, rate, START_RATE_SMOOTH_S)


def model_params(model: str, parameters: Mapping[str, float],
                 disturbance: Callable[[float], float] | float) -> dict:
    """The structure's parameters with δ0 replaced by the given disturbance (number or d(t))."""
    out = {name: parameters[name] for name in structures.parameter_names(model) if name != "delta0_deg"}
    out["delta0_deg"] = disturbance
    return out


def free_run(model: str, params: Mapping, t_s: np.ndarray, delta_deg: np.ndarray, psi_deg: np.ndarray,
             r_deg_s: np.ndarray | None) -> np.ndarray:
    """ψ̂ of the model simulated over the whole record from its first heading and (smoothed) rate."""
    # r' = 0 at the start: records start on a steady course, and a slope estimated at the record's
    # edge (noise, the rudder's first movement) costs more fit than it gains
    rate = start_rate(t_s, psi_deg, r_deg_s)
    return structures.simulate(model, params, t_s, delta_deg, float(psi_deg[0]), float(rate[0]))[0]


def fit_percent(measured: np.ndarray, simulated: np.ndarray) -> float:
    """100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖), NaN for a constant y."""
    spread = float(np.linalg.norm(measured - np.mean(measured)))
    if spread == 0.0 or not np.all(np.isfinite(simulated)):
        return math.nan if spread == 0.0 else -math.inf
    return 100.0 * (1.0 - float(np.linalg.norm(measured - simulated)) / spread)


def prediction_residuals(model: str, params: Mapping, t_s: np.ndarray, delta_deg: np.ndarray,
                         psi_deg: np.ndarray, r_deg_s: np.ndarray | None,
                         horizon_s: float = RESIDUAL_HORIZON_S) -> np.ndarray:
    """ε_j of consecutive spans of horizon_s (see the module docstring), in deg."""
    t = np.asarray(t_s, dtype=float)
    rate = start_rate(t, psi_deg, r_deg_s)
    accel = np.gradient(rate, t)
    # Spans do not share samples (nor the start rate's averaging): a shared sample would correlate
    # neighbours negatively through its noise.
    stride = horizon_s + START_RATE_SMOOTH_S
    starts = np.searchsorted(t, np.arange(t[0], t[-1] - horizon_s + 1e-9, stride))
    out = []
    for a in starts:
        b = int(np.searchsorted(t, t[a] + horizon_s - 1e-9))
        if b >= len(t) or b - a < 2:
            break
        psi_hat, _ = structures.simulate(model, params, t[a:b + 1], delta_deg[a:b + 1],
                                         float(psi_deg[a]), float(rate[a]), float(accel[a]))
        out.append(float(psi_deg[b] - psi_hat[-1]))
    return np.asarray(out)


def autocorrelation(x: np.ndarray, lag: int) -> float:
    """Sample autocorrelation at a lag (NaN when undefined)."""
    x = np.asarray(x, dtype=float) - float(np.mean(x))
    denominator = float(x @ x)
    if lag >= len(x) or denominator == 0.0:
        return math.nan
    return float(x[lag:] @ x[:-lag]) / denominator


def ljung_box_p(x: np.ndarray, lags: int | None = None) -> float:
    """p-value of the Ljung–Box test of whiteness (NaN for fewer than 10 residuals)."""
    n = len(x)
    if n < 10:
        return math.nan
    m = lags or max(1, min(10, n // 5))
    q = n * (n + 2) * sum(autocorrelation(x, lag) ** 2 / (n - lag) for lag in range(1, m + 1))
    return float(chi2_survival(q, m))


def residual_summary(series: Sequence[np.ndarray], horizon_s: float = RESIDUAL_HORIZON_S) -> dict:
    """lag-1 autocorrelation and Ljung–Box p of the pooled residuals (lags within a trial only)."""
    pooled = [np.asarray(s, dtype=float) for s in series if len(s)]
    if not pooled:
        return {"lag1_autocorrelation": None, "whiteness_p": None, "horizon_s": horizon_s, "count": 0,
                "rms_deg": None}
    # The trials' residuals joined with a gap of NaN-free zeros would invent correlation: pool the
    # per-trial lag products instead.
    centred = [s - np.mean(np.concatenate(pooled)) for s in pooled]
    variance = sum(float(s @ s) for s in centred)
    n = sum(len(s) for s in centred)
    m = max(1, min(10, n // 5))
    rho = [sum(float(s[lag:] @ s[:-lag]) for s in centred if len(s) > lag) / variance if variance else
           math.nan for lag in range(1, m + 1)]
    if n >= 10 and variance > 0.0:
        q = n * (n + 2) * sum(r * r / (n - lag) for lag, r in enumerate(rho, start=1))
        p = float(chi2_survival(q, m))
    else:
        p = math.nan
    return {"lag1_autocorrelation": rho[0], "whiteness_p": p, "horizon_s": horizon_s, "count": n,
            "rms_deg": float(math.sqrt(variance / n)) if n else None}
