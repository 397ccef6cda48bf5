"""Modulating-function estimates of the structures of hil.ident.structures, with a slowly varying
yaw disturbance, speed scaling over pooled trials and HAC intervals (issue 21; docs/identification.md).

Weak form (ψ-based; the constant of the heading drops out, no derivative of a signal is taken). Each
structure divided by K, with d(t) the rudder-equivalent disturbance δ0(t):
    nomoto1:  a1 ψ'' + a0 ψ'            + d = δ        a0 = 1/K, a1 = T/K
    norrbin:  a1 ψ'' + a0 ψ' + a3 r³    + d = δ        a3 = n3/K (r measured: gyro ROT or estimate)
    nomoto2:  a2 ψ''' + a1 ψ'' + a0 ψ' − b1 δ' + d = δ  a2 = T1 T2/K, a1 = (T1+T2)/K, b1 = T3
Multiplied by f_ν and integrated by parts: ∫ f ψ⁽ʲ⁾ = (−1)ʲ ∫ f⁽ʲ⁾ ψ, −b1 ∫ f δ' = b1 ∫ f' δ.

Disturbance: d(t) = Σ_k c_k B_k(t), B_k the hat functions (linear B-splines) on knots every
``disturbance_s`` seconds across each trial, its own c_k per trial; ∞ (``"constant"``) is one bias per
trial, ``"none"`` no term. It is estimated with the parameters (columns ∫ f_ν B_k).

Speed scaling: trial i at speed U_i has time scale τ_i = L/U_i; at the pooled reference speed U_ref
(the trials' mean), s_i = U_ref/U_i, and the dimensional parameters of trial i are those at U_ref with
every time constant × s_i and K ÷ s_i (n3 × s_i²). The column of ψ-order j is multiplied by s_iʲ
(r³ by s_i³, δ' by s_i), so one α, at U_ref, fits every trial: the non-dimensional model.

Intervals: α is the column-scaled least-squares solution; its covariance is the HAC (Newey–West)
sandwich (AᵀA)⁻¹ S (AᵀA)⁻¹ with S = Σ_|l|≤L (1 − |l|/(L+1)) Σ_ν g_ν g_{ν+l}ᵀ, g_ν = A_ν e_ν, over
rows of the same trial only; bandwidth L rows = the rows whose supports overlap plus those the
residual's own correlation spans (``hac_bandwidth``). The parameters' intervals are the delta method
with a Student t quantile on the effective number of independent row blocks.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from hil.ident import modulating
from hil.ident.excitation import smoothed
from hil.ident.functions import compact_support_family
from hil.ident.modulating import (
    DEFAULT_MAX_CONDITION,
    IdentificationError,
    check_samples,
    column_scaled,
    moment_matrices,
    noise_std,
    uniform_step_s,
)

DEFAULT_SUPPORT_S = 60.0
DEFAULT_DISTURBANCE_S = 900.0
RATE_SMOOTH_S = 2.0
# Equivalent degrees of freedom of the Bartlett HAC variance: ν ≈ 1.5 k/L (its variance is
# (4/3)(L/k) of S², that of a χ²_ν/ν), less the parameters.
DOF_PER_ROW_BLOCK = 1.5
BANDWIDTH_FACTOR = 1.5
# A row correlation below this is taken as the end of the residual's memory (HAC bandwidth).
CORRELATION_FLOOR = 0.2


@dataclass(frozen=True)
class Trial:
    """One window of one record: t (s), δ (deg), unwrapped ψ (deg), r (deg/s, or None), the measured
    mean speed over the window (m/s, or None) and where it came from."""
    t_s: np.ndarray
    delta_deg: np.ndarray
    psi_deg: np.ndarray
    r_deg_s: np.ndarray | None = None
    speed_m_s: float | None = None
    source: str = ""

    @property
    def window_s(self) -> tuple[float, float]:
        return float(self.t_s[0]), float(self.t_s[-1])


class PoorlyExcited(IdentificationError):
    """A regression the data cannot determine (ill-conditioned, a vanishing regressor): with a record
    that barely moved, the finding "poorly excited" rather than bad input."""


@dataclass
class WeakRegression:
    """Stacked weak-form rows: A (k × p), w (k), the trial of each row, the names of A's columns
    (physical α first, then the disturbance coefficients) and each trial's disturbance basis."""
    matrix: np.ndarray
    rhs: np.ndarray
    row_trial: np.ndarray
    names: list[str]
    n_alpha: int
    overlap_rows: int
    knots_s: list[np.ndarray] = field(default_factory=list)
    scales: list[float] = field(default_factory=list)
    heading_term: bool = False
    heading_ref_deg: list[float] = field(default_factory=list)

    def disturbance_columns(self, trial_index: int) -> tuple[int, int]:
        """(first column, number of columns) of one trial's disturbance (knots, then heading)."""
        per = [len(k) + int(self.heading_term) for k in self.knots_s]
        return self.n_alpha + sum(per[:trial_index]), per[trial_index] if per else 0


@dataclass
class Estimate:
    """The least-squares α with its HAC covariance, the row residual and the t quantile's dof."""
    alpha: np.ndarray
    covariance: np.ndarray
    residual: np.ndarray
    bandwidth_rows: int
    dof: float
    condition: float


def alpha_names(model: str) -> list[str]:
    """The physical columns of the weak form, in order."""
    return {"nomoto1": ["a0", "a1"], "norrbin": ["a0", "a1", "a3"],
            "nomoto2": ["a0", "a1", "a2", "b1"]}[model]


def degree(model: str) -> int:
    """The order the modulating functions must vanish to (the highest ψ derivative)."""
    return 3 if model == "nomoto2" else 2


def speed_scales(trials: Sequence[Trial]) -> tuple[list[float], float | None]:
    """s_i = U_ref/U_i and U_ref (the trials' mean speed); all 1 (and None) without speeds."""
    speeds = [tr.speed_m_s for tr in trials]
    if any(u is None or not u > 0.0 for u in speeds):
        return [1.0] * len(trials), None
    reference = float(np.mean(speeds))
    return [reference / u for u in speeds], reference


def knots(window_s: tuple[float, float], spacing_s: float) -> np.ndarray:
    """Knots of the disturbance's hat basis: evenly spaced, at least spacing_s apart (so that it stays
    slower than the manoeuvre), ends included; one knot (a constant) for a window shorter than
    spacing_s or an infinite spacing."""
    t0, tk = window_s
    count = int(math.floor((tk - t0) / spacing_s + 1e-9)) if math.isfinite(spacing_s) else 0
    if count == 0:
        return np.array([t0])
    return np.linspace(t0, tk, count + 1)


def hat_basis(t_s: np.ndarray, knots_s: np.ndarray) -> np.ndarray:
    """N × M values of the hat functions on the knots (a partition of unity)."""
    eye = np.eye(len(knots_s))
    return np.column_stack([np.interp(t_s, knots_s, eye[k]) for k in range(len(knots_s))])


def cubic_rate(t_s: np.ndarray, r_deg_s: np.ndarray) -> np.ndarray:
    """r³ of the rate smoothed over RATE_SMOOTH_S: the cube of a noisy rate is biased by 3 σ² r
    (E (r + ε)³ = r³ + 3 σ² r), which leaks into the linear term; the gyro's rate of turn has
    σ ≈ 0.05 deg/s against |r| ≈ 0.2–0.5 deg/s, a bias of several % in n3 unsmoothed."""
    rate = smoothed(t_s, r_deg_s, RATE_SMOOTH_S)
    return rate * rate * rate


def trial_columns(model: str, trial: Trial, scale: float, support_s: float, disturbance_s: float | None,
                  heading_term: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, int]:
    """(physical columns k × p, rhs k, disturbance columns k × M or None, overlap rows); the heading
    term's column (∫ f (ψ − ψ̄)) last among the disturbance's."""
    t = np.asarray(trial.t_s, dtype=float)
    delta, psi = np.asarray(trial.delta_deg, dtype=float), np.asarray(trial.psi_deg, dtype=float)
    signals = {"rudder": delta, "heading": psi}
    if model == "norrbin":
        if trial.r_deg_s is None:
            raise IdentificationError(
                f"{trial.source or 'record'}: norrbin needs the yaw rate r (the gyro's rate of turn or "
                "the estimator's r) for its r³ term; the heading alone cannot give it")
        signals["yaw rate"] = np.asarray(trial.r_deg_s, dtype=float)
    check_samples(t, signals)
    noise = noise_std(delta)
    if np.ptp(delta) <= max(10.0 * noise, 1e-9 * max(1.0, float(np.max(np.abs(delta))))):
        raise IdentificationError(
            f"the input is constant over [{t[0]:g}, {t[-1]:g}] s (range {np.ptp(delta):.3g}, noise "
            f"{noise:.3g}): no excitation, the model is not identifiable")
    width = min(support_s, (t[-1] - t[0]) / 3.0)
    functions = compact_support_family((t[0], t[-1]), degree(model), width_s=width,
                                       grid_step_s=uniform_step_s(t))
    moments = moment_matrices(t, functions, degree(model))
    cols = [-(moments[1] @ psi) * scale, (moments[2] @ psi) * scale ** 2]
    if model == "norrbin":
        cols.append((moments[0] @ cubic_rate(t, signals["yaw rate"])) * scale ** 3)
    if model == "nomoto2":
        cols += [-(moments[3] @ psi) * scale ** 3, (moments[1] @ delta) * scale]
    disturbance = None
    if disturbance_s is not None:
        basis = hat_basis(t, knots((t[0], t[-1]), disturbance_s))
        disturbance = np.column_stack([moments[0] @ basis[:, k] for k in range(basis.shape[1])])
        if heading_term:
            disturbance = np.column_stack([disturbance, moments[0] @ (psi - np.mean(psi))])
    stride = functions[1].support_s[0] - functions[0].support_s[0] if len(functions) > 1 else width
    overlap = max(0, int(math.ceil(width / max(stride, 1e-9) - 1e-9)) - 1)
    return np.column_stack(cols), moments[0] @ delta, disturbance, overlap


def weak_regression(model: str, trials: Sequence[Trial], support_s: float = DEFAULT_SUPPORT_S,
                    disturbance_s: float | None = DEFAULT_DISTURBANCE_S,
                    heading_term: bool = False) -> WeakRegression:
    """The stacked rows of every trial (see the module docstring), α shared, disturbance per trial."""
    if not trials:
        raise IdentificationError("no windows to identify from")
    heading_term = heading_term and disturbance_s is not None
    scales, _ = speed_scales(trials)
    parts = [trial_columns(model, tr, s, support_s, disturbance_s, heading_term)
             for tr, s in zip(trials, scales)]
    physical = np.vstack([p[0] for p in parts])
    rhs = np.concatenate([p[1] for p in parts])
    row_trial = np.concatenate([np.full(len(p[1]), i) for i, p in enumerate(parts)])
    names = alpha_names(model)
    blocks = [physical]
    knot_list = []
    if disturbance_s is not None:
        sizes = [p[2].shape[1] for p in parts]
        dist = np.zeros((len(rhs), sum(sizes)))
        col = 0
        for i, (p, size) in enumerate(zip(parts, sizes)):
            dist[row_trial == i, col:col + size] = p[2]
            names = names + [f"d{i}_{k}" for k in range(size)]
            col += size
        blocks.append(dist)
        knot_list = [knots(tr.window_s, disturbance_s) for tr in trials]
    return WeakRegression(np.hstack(blocks), rhs, row_trial, names, len(alpha_names(model)),
                          max(p[3] for p in parts), knot_list, scales, heading_term,
                          [float(np.mean(tr.psi_deg)) for tr in trials])


def hac_bandwidth(residual: np.ndarray, row_trial: np.ndarray, overlap_rows: int) -> int:
    """Rows the residual's correlation spans: the supports' overlap plus the lags (beyond it) until
    the pooled within-trial autocorrelation of the rows first falls below CORRELATION_FLOOR."""
    max_lag = max(overlap_rows + 1, min(np.bincount(row_trial)) // 3)
    centred = residual - np.mean(residual)
    variance = float(centred @ centred)
    if variance == 0.0:
        return overlap_rows
    memory = max_lag
    for lag in range(1, max_lag + 1):
        same = row_trial[lag:] == row_trial[:-lag]
        rho = float(np.sum(centred[lag:][same] * centred[:-lag][same])) / variance
        if rho < CORRELATION_FLOOR:
            memory = lag
            break
    return int(round(BANDWIDTH_FACTOR * (max(overlap_rows, memory) + overlap_rows)))


def newey_west(matrix: np.ndarray, residual: np.ndarray, row_trial: np.ndarray, lag_rows: int) -> np.ndarray:
    """S = Σ_|l|≤L (1 − |l|/(L+1)) Σ_ν g_ν g_{ν+l}ᵀ over rows of the same trial (Bartlett kernel)."""
    scores = matrix * residual[:, None]
    s = scores.T @ scores
    for lag in range(1, lag_rows + 1):
        same = (row_trial[lag:] == row_trial[:-lag])[:, None]
        cross = (scores[lag:] * same).T @ scores[:-lag]
        s += (1.0 - lag / (lag_rows + 1.0)) * (cross + cross.T)
    return s


def solve(regression: WeakRegression, max_condition: float = DEFAULT_MAX_CONDITION) -> Estimate:
    """Column-scaled least squares with the HAC covariance; refuses ill-conditioned systems."""
    a, w = regression.matrix, regression.rhs
    k, p = a.shape
    if k <= p:
        raise IdentificationError(f"{k} weak-form rows for {p} unknowns: the windows are too short for "
                                  "the model and its disturbance (use longer windows or "
                                  "--disturbance constant)")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(w))):
        raise IdentificationError("the regression contains NaN/inf (check the signals)")
    scaling = column_scaled(a)
    if scaling is None:
        raise PoorlyExcited("a regressor vanishes: the data does not excite the model "
                            "(not identifiable)")
    norms, scaled, condition = scaling
    if not condition <= max_condition:
        raise PoorlyExcited(
            f"regression matrix is ill-conditioned (condition number {condition:.3g}): the data does not "
            "identify the model and its disturbance; use more rudder activity, a simpler model or a "
            "longer --disturbance-s")
    beta = scipy.linalg.lstsq(scaled, w, lapack_driver="gelsd")[0]
    alpha = beta / norms
    residual = a @ alpha - w
    lag = hac_bandwidth(residual, regression.row_trial, regression.overlap_rows)
    bread = np.linalg.pinv(a.T @ a)
    meat = newey_west(a, residual, regression.row_trial, lag)
    covariance = bread @ meat @ bread * k / (k - p)
    # Rows within one bandwidth are not independent: count blocks, not rows, for the t quantile.
    dof = max(DOF_PER_ROW_BLOCK * float(k) / lag - p, 1.0)
    return Estimate(alpha, covariance, residual, lag, dof, condition)


def physical_from_alpha(model: str, alpha: np.ndarray) -> dict[str, float]:
    """(K, T[, n3][, T1, T2, T3]) from α (the disturbance is reported separately)."""
    a0, a1 = float(alpha[0]), float(alpha[1])
    if a0 == 0.0:
        raise IdentificationError("identified 1/K = 0: K is unbounded (no steady turning rate)")
    out = {"K": 1.0 / a0, "T": a1 / a0}
    if model == "norrbin":
        out["n3"] = float(alpha[2]) / a0
    if model == "nomoto2":
        total, product = a1 / a0, float(alpha[2]) / a0
        disc = total * total - 4.0 * product
        if disc < 0.0:
            raise PoorlyExcited(
                f"second-order fit has complex time constants (T1 + T2 = {total:.4g} s, T1 T2 = "
                f"{product:.4g} s²): the data does not support nomoto2 with real T1, T2; use nomoto1")
        root = math.sqrt(disc)
        out.update(T1=(total - root) / 2.0, T2=(total + root) / 2.0, T3=float(alpha[3]))
        out["T"] = out["T1"] + out["T2"] - out["T3"]
    return out


def delta_method(model: str, alpha: np.ndarray, covariance: np.ndarray) -> dict[str, float]:
    """Standard errors of the physical parameters of ``model`` (hil.ident.modulating.delta_method)."""
    return modulating.delta_method(lambda a: physical_from_alpha(model, a), alpha, covariance)
