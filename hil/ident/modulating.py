"""The modulating-function method for a linear ODE (Wysocki, eq. 1–18).

Model (eq. 1), with an optional constant input offset u0 (the rudder bias of nomoto.py):
    Σ_{i∈I} a_i y⁽ⁱ⁾ = Σ_{i=1..m} b_i u⁽ⁱ⁾ + u − u0,
where I ⊆ {0 … n} lists the output orders present (the heading form of Nomoto has no a_0).
Multiplying by a modulating function f_ν of degree n and integrating by parts over the window
(eq. 3–5) leaves no derivative of a measured signal:
    Σ_{i∈I} (−1)ⁱ a_i ∫ f_ν⁽ⁱ⁾ y + Σ_i (−1)^{i+1} b_i ∫ f_ν⁽ⁱ⁾ u + u0 ∫ f_ν = ∫ f_ν u,   ν = 1 … k,
i.e. A α = w with α = [a_i (i ∈ I), b_1 … b_m, u0] in the order of eq. (7), columns v_i (eq. 8–9)
and w (eq. 10).

Quadrature: the measured signals are taken as their piecewise-linear interpolants, so every
integral is Σ_j x_j ∫ f⁽ⁱ⁾ φ_j with φ_j the hat function of sample j. The hat moments
∫ f⁽ⁱ⁾ φ_j are computed with Gauss–Legendre per sample interval (split at the support ends), exact
for the polynomial bumps and accurate to rounding for smooth typed functions at ordinary rates.

Solve: α minimizes J_f = ‖A α − w‖ (eq. 15). ``solver="lstsq"`` (default) uses an SVD least-squares
solve of the column-scaled matrix; ``solver="normal"`` solves the paper's normal equations
C α = d, C = AᵀA the Gram matrix (eq. 17–18). ``weighting="gls"`` whitens the rows by the covariance
the sample noise induces in them (overlapping functions make rows correlated), iterated, which is the
maximum-likelihood weighting for white sample noise (cf. Bortz et al., WENDy, 2023).
"""
from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg
import scipy.sparse

from hil.ident.quantiles import t_quantile

if TYPE_CHECKING:
    from hil.ident.functions import ModulatingFunction

DEFAULT_GAUSS_NODES = 6
DEFAULT_MAX_CONDITION = 1e8
DEFAULT_GAP_FACTOR = 5.0
GLS_ITERATIONS = 3
# A support of fewer samples cannot average the noise; the fit would be noise, not dynamics.
MIN_SUPPORT_INTERVALS = 8


class IdentificationError(ValueError):
    """Data that cannot identify the model (rank, conditioning, window, excitation, NaN, gaps)."""


@dataclass(frozen=True)
class WeakModel:
    """Which terms of eq. (1) are estimated: output orders I, input orders 1 … m, offset u0."""
    output_orders: tuple[int, ...]
    input_orders: tuple[int, ...] = ()
    offset: bool = False

    @property
    def degree(self) -> int:
        """n: the highest output order; modulating functions must have this degree (eq. 2)."""
        return max(self.output_orders)

    @property
    def parameter_names(self) -> list[str]:
        return ([f"a{i}" for i in self.output_orders] + [f"b{i}" for i in self.input_orders]
                + (["u0"] if self.offset else []))

    def __post_init__(self) -> None:
        if not self.output_orders or min(self.output_orders) < 0:
            raise ValueError("output orders must be a non-empty set of orders >= 0")
        if self.input_orders and (min(self.input_orders) < 1 or max(self.input_orders) > self.degree):
            raise ValueError("input orders must lie in 1 … n (m <= n, eq. 1)")


@dataclass
class WeakSystem:
    """The stacked rows A α = w of one or more windows, with the noise sensitivities of the rows.

    sens_y, sens_u[i]: sparse k × N matrices with rows ∫ f_ν⁽ⁱ⁾ φ_j (sample j) for every window,
    block-diagonal over windows (for the residual covariance); noise_y, noise_u: sample-noise
    standard deviations estimated per window from second differences, one per row.
    """
    model: WeakModel
    matrix: np.ndarray
    rhs: np.ndarray
    moments: list[scipy.sparse.csr_matrix]
    noise_y: np.ndarray
    noise_u: np.ndarray
    windows_s: list[tuple[float, float]] = field(default_factory=list)
    _products: dict[tuple[int, int], np.ndarray] = field(default_factory=dict, repr=False)

    def moment_products(self) -> dict[tuple[int, int], np.ndarray]:
        """W_i W_jᵀ (dense k × k) for all order pairs, computed once (they do not depend on α)."""
        if not self._products:
            for i in range(len(self.moments)):
                for j in range(i, len(self.moments)):
                    self._products[i, j] = (self.moments[i] @ self.moments[j].T).toarray()
                    self._products[j, i] = self._products[i, j].T
        return self._products


@dataclass
class WeakSolution:
    """α (eq. 7 order), its covariance, J_f (eq. 15), condition numbers and the residual."""
    alpha: np.ndarray
    covariance: np.ndarray
    dof: int
    J_f: float
    condition: float
    gram_condition: float
    residual: np.ndarray
    names: list[str]

    def ci95(self) -> np.ndarray:
        """95 % intervals [[lo, hi], …] of α from the Student t quantile (NaN when dof = 0)."""
        if self.dof <= 0:
            return np.full((len(self.alpha), 2), np.nan)
        half = t_quantile(0.975, self.dof) * np.sqrt(np.diag(self.covariance))
        return np.column_stack([self.alpha - half, self.alpha + half])


def hat_moments(t_s: np.ndarray, function: ModulatingFunction, max_order: int,
                nodes: int = DEFAULT_GAUSS_NODES, rtol: float = 1e-12) -> tuple[int, np.ndarray]:
    """∫ f⁽ⁱ⁾ φ_j dt for i = 0 … max_order and the samples j touching the support.

    Returns (first sample index, array (max_order + 1, samples)). Gauss–Legendre with ``nodes``
    points per panel, each sample interval (clipped to the support) split into P panels. A
    polynomial shape needs P = 1 when 2·nodes − 1 ≥ its degree + 1 (exact); any other shape is
    refined, P = 1, 2, 4, … 256, until two successive results agree to ``rtol`` of their scale,
    so a function oscillating faster than the sampling is still integrated against the linear
    interpolant correctly.
    """
    a, b = function.support_s
    span = t_s[-1] - t_s[0]
    if a < t_s[0] - 1e-9 * span or b > t_s[-1] + 1e-9 * span:
        raise IdentificationError(
            f"modulating function support [{a:g}, {b:g}] s is outside the data [{t_s[0]:g}, {t_s[-1]:g}] s")
    lo = max(int(np.searchsorted(t_s, a, side="right")) - 1, 0)
    hi = min(int(np.searchsorted(t_s, b, side="left")), len(t_s) - 1)
    if hi - lo < MIN_SUPPORT_INTERVALS:
        raise IdentificationError(
            f"modulating function support [{a:g}, {b:g}] s spans only {hi - lo} sample intervals "
            f"(at least {MIN_SUPPORT_INTERVALS} are needed): the window is too short for the sampling")
    degree = function.shape.polynomial_degree
    if degree is not None and 2 * nodes - 1 >= degree + 1:
        return lo, _panel_moments(t_s, lo, hi, function, max_order, nodes, 1)
    previous = _panel_moments(t_s, lo, hi, function, max_order, nodes, 1)
    panels = 1
    while panels < 256:
        panels *= 2
        current = _panel_moments(t_s, lo, hi, function, max_order, nodes, panels)
        scale = np.max(np.abs(current), axis=1, keepdims=True)
        if np.all(np.abs(current - previous) <= rtol * np.maximum(scale, 1e-300)):
            return lo, current
        previous = current
    raise IdentificationError(f"modulating function {function.label!r}: quadrature did not converge "
                              "(the function oscillates too fast for the window)")


def _panel_moments(t_s: np.ndarray, lo: int, hi: int, function: ModulatingFunction, max_order: int,
                   nodes: int, panels: int) -> np.ndarray:
    a, b = function.support_s
    left, right = t_s[lo:hi], t_s[lo + 1:hi + 1]
    clip_l, clip_r = np.maximum(left, a), np.minimum(right, b)
    x_g, w_g = _gauss_legendre(nodes)
    # panel p of P covers [clip_l + p·Δ, clip_l + (p + 1)·Δ], Δ = (clip_r − clip_l)/P
    sub = (np.arange(panels)[:, None] + 0.5 * (x_g[None, :] + 1.0)).ravel() / panels
    length = (clip_r - clip_l)[:, None]
    x = clip_l[:, None] + length * sub[None, :]
    qw = 0.5 * length / panels * np.tile(w_g, panels)[None, :]
    h = (right - left)[:, None]
    to_left, to_right = qw * (right[:, None] - x) / h, qw * (x - left[:, None]) / h
    out = np.zeros((max_order + 1, hi - lo + 1))
    for order in range(max_order + 1):
        f = function.derivative(order, x)
        out[order, :-1] += np.sum(f * to_left, axis=1)
        out[order, 1:] += np.sum(f * to_right, axis=1)
    return out


@functools.lru_cache(maxsize=8)
def _gauss_legendre(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(nodes)


def uniform_step_s(t_s: np.ndarray) -> float | None:
    """The sample interval if t_s is uniformly sampled (to 1e-9 relative), else None."""
    dt = np.diff(t_s)
    if dt.size and dt[0] > 0 and np.ptp(dt) <= 1e-9 * dt[0] * max(1.0, dt.size * 1e-3):
        return float((t_s[-1] - t_s[0]) / (len(t_s) - 1))
    return None


def moment_matrices(t_s: np.ndarray, functions: Sequence[ModulatingFunction], max_order: int,
                    nodes: int = DEFAULT_GAUSS_NODES) -> list[scipy.sparse.csr_matrix]:
    """W_i (k × N), W_i[ν, j] = ∫ f_ν⁽ⁱ⁾ φ_j dt, so that ∫ f_ν⁽ⁱ⁾ x dt = (W_i @ x)[ν].

    On a uniform grid, translates of one shape whose supports start on samples have identical
    moments: they are computed once and shifted (this is what makes hour-long records cheap).
    """
    rows, cols, vals = [], [], [[] for _ in range(max_order + 1)]
    step = uniform_step_s(t_s)
    reuse: dict[tuple[int, float], np.ndarray] = {}
    for nu, function in enumerate(functions):
        a, b = function.support_s
        key, offset = None, None
        if step is not None:
            position = (a - t_s[0]) / step
            offset = int(round(position))
            if abs(position - offset) < 1e-7 and 0 <= offset < len(t_s):
                key = (id(function.shape), round((b - a) / step, 6))
        if key is not None and key in reuse:
            lo, moments = offset, reuse[key]
            if lo + moments.shape[1] > len(t_s):
                lo, moments = hat_moments(t_s, function, max_order, nodes)
        else:
            lo, moments = hat_moments(t_s, function, max_order, nodes)
            if key is not None and lo == offset:
                reuse[key] = moments
        rows.append(np.full(moments.shape[1], nu))
        cols.append(np.arange(lo, lo + moments.shape[1]))
        for order in range(max_order + 1):
            vals[order].append(moments[order])
    r, c = np.concatenate(rows), np.concatenate(cols)
    shape = (len(functions), len(t_s))
    return [scipy.sparse.csr_matrix((np.concatenate(v), (r, c)), shape=shape) for v in vals]


def noise_std(x: np.ndarray) -> float:
    """Robust white-noise standard deviation of a smooth sampled signal from its second differences.

    For x = smooth + ε, Δ²x ≈ Δ²ε with variance 6σ²; the MAD (×1.4826) ignores the few kinks of
    a rate-limited rudder.
    """
    d2 = np.diff(x, 2)
    if d2.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def check_samples(t_s: np.ndarray, signals: dict[str, np.ndarray],
                  gap_factor: float = DEFAULT_GAP_FACTOR) -> None:
    """Refuse NaN/inf, non-increasing time and gaps longer than gap_factor × the median interval."""
    if t_s.ndim != 1 or t_s.size < 8:
        raise IdentificationError(f"window holds {t_s.size} samples; at least 8 are needed")
    for name, x in {"t": t_s, **signals}.items():
        if x.shape != t_s.shape:
            raise IdentificationError(f"{name} has {x.shape} samples, t has {t_s.shape}")
        bad = ~np.isfinite(x)
        if bad.any():
            where = t_s[np.argmax(bad)] if name != "t" else np.argmax(bad)
            raise IdentificationError(f"{name} has {int(bad.sum())} NaN/inf values (first at "
                                      f"{'index' if name == 't' else 't ='} {where:g})")
    problem = time_base_problem(t_s, gap_factor)
    if problem:
        raise IdentificationError(f"{problem}; split the record into windows")


def time_base_problem(t_s: np.ndarray, gap_factor: float | None = DEFAULT_GAP_FACTOR) -> str | None:
    """What is wrong with a sampled time base, or None: time not increasing, or (unless gap_factor
    is None) a gap longer than gap_factor × the median sampling interval."""
    dt = np.diff(t_s)
    if np.any(dt <= 0):
        return f"time is not increasing at t = {t_s[1:][np.argmax(dt <= 0)]:g} s"
    if gap_factor is None:
        return None
    median = float(np.median(dt))
    gaps = dt > gap_factor * median
    if gaps.any():
        j = int(np.argmax(gaps))
        return f"gap of {dt[j]:.3g} s at t = {t_s[j]:g} s (median interval {median:.3g} s)"
    return None


def build_system(t_s: np.ndarray, u: np.ndarray, y: np.ndarray, model: WeakModel,
                 functions: Sequence[ModulatingFunction], nodes: int = DEFAULT_GAUSS_NODES,
                 gap_factor: float = DEFAULT_GAP_FACTOR) -> WeakSystem:
    """Rows A α = w of eq. (6)–(10) for one window (the samples t_s, input u, output y)."""
    t_s, u, y = (np.asarray(x, dtype=float) for x in (t_s, u, y))
    check_samples(t_s, {"input": u, "output": y}, gap_factor)
    k, p = len(functions), len(model.parameter_names)
    if k < p:
        raise IdentificationError(f"{k} modulating functions for {p} parameters; eq. (6) needs "
                                  f"k >= m + n + 1 = {p}")
    noise_u = noise_std(u)
    if np.ptp(u) <= max(10.0 * noise_u, 1e-9 * max(1.0, float(np.max(np.abs(u))))):
        raise IdentificationError(
            f"the input is constant over [{t_s[0]:g}, {t_s[-1]:g}] s (range {np.ptp(u):.3g}, noise "
            f"{noise_u:.3g}): no excitation, the model is not identifiable")
    moments = moment_matrices(t_s, functions, model.degree, nodes)
    columns = [(-1) ** i * (moments[i] @ y) for i in model.output_orders]
    columns += [(-1) ** (i + 1) * (moments[i] @ u) for i in model.input_orders]
    if model.offset:
        columns.append(moments[0] @ np.ones_like(u))
    return WeakSystem(model, np.column_stack(columns), moments[0] @ u, moments,
                      np.full(k, noise_std(y)), np.full(k, noise_u), [(float(t_s[0]), float(t_s[-1]))])


def stack_systems(systems: Sequence[WeakSystem]) -> WeakSystem:
    """One system from several windows or trials of the same model: rows stacked, α shared."""
    if not systems:
        raise IdentificationError("no windows to identify from")
    model = systems[0].model
    if any(s.model != model for s in systems):
        raise IdentificationError("windows of different model structures cannot be stacked")
    moments = [scipy.sparse.block_diag([s.moments[i] for s in systems], format="csr")
               for i in range(len(systems[0].moments))]
    return WeakSystem(model, np.vstack([s.matrix for s in systems]),
                      np.concatenate([s.rhs for s in systems]), moments,
                      np.concatenate([s.noise_y for s in systems]),
                      np.concatenate([s.noise_u for s in systems]),
                      [w for s in systems for w in s.windows_s])


def row_covariance(system: WeakSystem, alpha: np.ndarray) -> np.ndarray:
    """Covariance of the rows of A α − w induced by white noise on the samples of y and u.

    e_ν = Σ_j (G_y)_νj ε^y_j + (G_u)_νj ε^u_j with G_y = Σ_{i∈I} (−1)ⁱ a_i W_i and
    G_u = Σ_i (−1)^{i+1} b_i W_i − W_0; Σ = σ_y² G_y G_yᵀ + σ_u² G_u G_uᵀ (σ per row's window).
    """
    model, names = system.model, system.model.parameter_names
    coef = dict(zip(names, alpha))
    orders = range(len(system.moments))
    c_y = [(-1) ** i * coef.get(f"a{i}", 0.0) if i in model.output_orders else 0.0 for i in orders]
    c_u = [(-1) ** (i + 1) * coef.get(f"b{i}", 0.0) - (i == 0) for i in orders]
    products = system.moment_products()
    cov_y = sum(c_y[i] * c_y[j] * products[i, j] for i in orders for j in orders)
    cov_u = sum(c_u[i] * c_u[j] * products[i, j] for i in orders for j in orders)
    cov = (system.noise_y[:, None] * cov_y * system.noise_y[None, :]
           + system.noise_u[:, None] * cov_u * system.noise_u[None, :])
    scale = float(np.trace(cov)) / len(cov)
    if not scale > 0.0:
        # noise-free samples (exact records): no noise to weight by, fall back to equal weights
        return np.eye(len(cov))
    # A floor keeps Σ invertible when noise estimates are of rounding size.
    return cov + 1e-12 * scale * np.eye(len(cov))


def solve(system: WeakSystem, solver: str = "lstsq", weighting: str = "gls",
          max_condition: float = DEFAULT_MAX_CONDITION) -> WeakSolution:
    """α minimizing J_f (eq. 15) or its noise-whitened form; refuses non-identifiable systems.

    condition: 2-norm condition number of the (whitened, column-scaled) regression matrix, the
    number that bounds the relative error of α; gram_condition: that of the Gram matrix C of
    eq. (18) (unweighted, unscaled), the paper's identifiability measure.
    """
    if solver not in ("lstsq", "normal"):
        raise ValueError(f"solver {solver!r}: use 'lstsq' or 'normal'")
    if weighting not in ("none", "gls"):
        raise ValueError(f"weighting {weighting!r}: use 'none' or 'gls'")
    a, w = system.matrix, system.rhs
    k, p = a.shape
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(w))):
        raise IdentificationError("the regression contains NaN/inf (check the signals)")
    gram_condition = float(np.linalg.cond(a.T @ a))
    alpha, condition = _least_squares(a, w, solver, max_condition)
    whiten = None
    if weighting == "gls" and k > p:
        for _ in range(GLS_ITERATIONS):
            whiten = scipy.linalg.cholesky(row_covariance(system, alpha), lower=True)
            white = scipy.linalg.solve_triangular(whiten, np.column_stack([a, w]), lower=True,
                                                  check_finite=False)
            alpha, condition = _least_squares(white[:, :-1], white[:, -1], solver, max_condition)
    residual = a @ alpha - w
    dof = k - p
    covariance = np.full((p, p), np.nan)
    if dof > 0:
        if whiten is None:
            # Sandwich covariance: rows are correlated even when fitted unweighted.
            sigma = row_covariance(system, alpha)
            hat = a @ np.linalg.pinv(a)
            scale = float(residual @ residual) / max(float(np.trace((np.eye(k) - hat) @ sigma)), 1e-300)
            bread = np.linalg.pinv(a.T @ a)
            covariance = scale * bread @ a.T @ sigma @ a @ bread
        else:
            white = scipy.linalg.solve_triangular(whiten, np.column_stack([a, residual]), lower=True,
                                                  check_finite=False)
            wa, we = white[:, :-1], white[:, -1]
            covariance = float(we @ we) / dof * np.linalg.pinv(wa.T @ wa)
    return WeakSolution(alpha, covariance, dof, float(np.linalg.norm(residual)), condition,
                        gram_condition, residual, system.model.parameter_names)


def column_scaled(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(column norms, the matrix with unit columns, its condition number), or None when a column
    vanishes (the data does not excite that term): the scaling every weak-form solve uses."""
    norms = np.linalg.norm(a, axis=0)
    if np.any(norms == 0.0):
        return None
    scaled = a / norms
    singular = np.linalg.svd(scaled, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
    return norms, scaled, condition


def delta_method(physical, alpha: np.ndarray, covariance: np.ndarray) -> dict[str, float]:
    """Standard errors of physical parameters p = physical(α) (a dict): sqrt(diag(J Σ_α Jᵀ)), J by
    central differences; NaN where a perturbed α has no physical parameters."""
    names = list(physical(alpha))
    jac = np.empty((len(names), len(alpha)))
    for j in range(len(alpha)):
        step = 1e-6 * max(abs(alpha[j]), 1e-12)
        up, down = alpha.copy(), alpha.copy()
        up[j] += step
        down[j] -= step
        try:
            hi, lo = physical(up), physical(down)
        except IdentificationError:
            return {n: math.nan for n in names}
        jac[:, j] = [(hi[n] - lo[n]) / (2 * step) for n in names]
    var = np.einsum("ij,jk,ik->i", jac, covariance, jac)
    return {n: math.sqrt(v) if v >= 0 else math.nan for n, v in zip(names, var)}


def _least_squares(a: np.ndarray, w: np.ndarray, solver: str,
                   max_condition: float) -> tuple[np.ndarray, float]:
    """Column-scaled least squares; refuses rank-deficient or ill-conditioned matrices."""
    scaling = column_scaled(a)
    if scaling is None:
        vanished = np.flatnonzero(np.linalg.norm(a, axis=0) == 0).tolist()
        raise IdentificationError(f"regressor column(s) {vanished} vanish: "
                                  "the data does not excite those terms (not identifiable)")
    norms, scaled, condition = scaling
    if not condition <= max_condition:
        raise IdentificationError(
            f"regression matrix is ill-conditioned (condition number {condition:.3g} > "
            f"{max_condition:.3g}): the data does not satisfy the identifiability condition (eq. 16); "
            "use a longer window, more rudder activity or fewer parameters")
    if solver == "normal":
        gram = scaled.T @ scaled
        beta = scipy.linalg.solve(gram, scaled.T @ w, assume_a="pos")
    else:
        beta = scipy.linalg.lstsq(scaled, w, lapack_driver="gelsd")[0]
    return beta / norms, condition


def json_clean(value: Any) -> Any:
    """NaN/inf as null, numpy numbers as Python numbers, tuples as lists: a result's JSON."""
    if isinstance(value, dict):
        return {k: json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_clean(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
