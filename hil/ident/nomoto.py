"""Nomoto steering models identified by the modulating-function method (Wysocki, Examples 1 and 2).

Equations, with an optional rudder bias δ0 (the rudder angle that holds a straight course):
- first order from r (eq. 19):   (T/K) r' + (1/K) r = δ − δ0            α = [a0, a1, (δ0)]
- first order from ψ:            (T/K) ψ'' + (1/K) ψ' = δ − δ0          α = [a1, a2, (δ0)]
- second order from r (eq. 24):  a2 r'' + a1 r' + a0 r = b1 δ' + δ − δ0  α = [a0, a1, a2, b1, (δ0)]
- second order from ψ:           a2 ψ''' + a1 ψ'' + a0 ψ' = b1 δ' + δ − δ0 (the same a's, one order up)
with a0 = 1/K, a1 = (T1 + T2)/K, a2 = T1 T2/K, b1 = T3 and T = T1 + T2 − T3 (eq. 25).
The heading form integrates once more instead of differentiating: the constant of ψ drops out
(∫ f⁽ⁱ⁾ = 0 for i ≥ 1), so a gyrocompass record is used as it is (unwrapped).

T1, T2 are the roots of s² − (a1/a0) s + a2/a0 = 0, T1 ≤ T2 (the identification paper's order:
T1 = 7.91 s, T2 = 116.28 s for the Mariner); complex roots are refused.

Uncertainty: α's covariance comes from the least-squares residual (modulating.solve: whitened by the
row covariance that white sample noise induces, scaled by the residual). It is propagated to
(K, T, T1, T2, T3, δ0) by the delta method, Σ_θ = J Σ_α Jᵀ with J = ∂θ/∂α by central differences;
95 % intervals are θ ± t_{0.975, k−p} σ_θ. They are first-order (linearization) intervals: good
while σ_θ/θ is small, optimistic for a near-singular second-order fit.

Fit: the identified model is simulated on the measured rudder (initial state of each window fitted by
linear least squares) and compared with the measured output: NRMSE fit
100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖) in %.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hil.ident.functions import (
    ModulatingFunction,
    compact_support_family,
    expression_functions,
    hartley_family,
    loeb_cahen_family,
)
from hil.ident.modulating import (
    DEFAULT_MAX_CONDITION,
    IdentificationError,
    WeakModel,
    WeakSolution,
    build_system,
    delta_method,
    json_clean,
    solve,
    stack_systems,
    uniform_step_s,
)
from hil.ident.quantiles import t_quantile
from sim.nomoto import NomotoFirstOrder, NomotoSecondOrder, response_with_free_basis

FAMILIES = ("compact", "loeb-cahen", "hartley")
DEFAULT_SUPPORT_S = 60.0


@dataclass(frozen=True)
class Segment:
    """One window or trial: time (s), rudder δ (deg) and the output (r in deg/s or ψ in deg)."""
    t_s: np.ndarray
    delta_deg: np.ndarray
    output: np.ndarray


@dataclass
class NomotoResult:
    """An identified Nomoto model, with the fields of the CLI JSON (issue 5, part 5)."""
    model: str
    output: str
    K: float
    T: float
    alpha: list[float]
    alpha_names: list[str]
    J_f: float
    condition: float
    gram_condition: float
    ci95: dict[str, list[float] | None]
    std_error: dict[str, float | None]
    fit_percent: float
    window: list[float]
    windows: list[list[float]]
    T1: float | None = None
    T2: float | None = None
    T3: float | None = None
    bias_deg: float | None = None
    functions: list[str] = field(default_factory=list)

    def plant(self) -> NomotoFirstOrder | NomotoSecondOrder:
        if self.model == "nomoto1":
            return NomotoFirstOrder(self.K, self.T)
        return NomotoSecondOrder(self.K, self.T1, self.T2, self.T3)

    def to_json_dict(self) -> dict[str, Any]:
        """The JSON object of ``hil identify --json``: only the documented keys, NaN as null."""
        out: dict[str, Any] = {"model": self.model, "output": self.output, "K": self.K, "T": self.T}
        if self.model == "nomoto2":
            out.update(T1=self.T1, T2=self.T2, T3=self.T3)
        if self.bias_deg is not None:
            out["bias_deg"] = self.bias_deg
        out.update(alpha=self.alpha, J_f=self.J_f, condition=self.condition, ci95=self.ci95,
                   fit_percent=self.fit_percent, window=self.window)
        return json_clean(out)


def weak_model(order: int, output: str, bias: bool) -> WeakModel:
    """The eq. (1) structure of each Nomoto form (see the module docstring)."""
    if order not in (1, 2):
        raise ValueError(f"order {order}: Nomoto models are of order 1 or 2")
    if output not in ("r", "psi"):
        raise ValueError(f"output {output!r}: use 'r' (yaw rate) or 'psi' (heading)")
    shift = 1 if output == "psi" else 0
    outputs = tuple(range(shift, shift + order + 1))
    return WeakModel(outputs, (1,) if order == 2 else (), bias)


def default_functions(window_s: tuple[float, float], degree: int, family: str = "compact",
                      count: int | None = None, width_s: float | None = None,
                      power: int | None = None, grid_step_s: float | None = None
                      ) -> list[ModulatingFunction]:
    """Built-in functions for one window.

    compact (default): bumps (4 s (1 − s))^{n+2} of support min(60 s, window/3) with stride a
    quarter of the support (every instant under four functions). On simulated Mariner zig-zags
    (5 % yaw-rate noise, 30 seeds) supports of 30, 60, 100 and 150 s gave median errors of K and T
    within 0.11–0.18 % from r and 0.02–0.04 % from ψ, so the choice is not critical; 60 s is
    short enough for the Blue Lady (T ≈ 41 s) and keeps second-order fits unbiased under noise
    (30 s supports without the noise weighting biased T1, T3 by ~3 %). The paper's setting (a few
    functions spanning the window) gave about 0.5 % at 5 % noise (issue 5, design note).
    loeb-cahen and hartley: ``count`` (default 2 (n + 2)) functions spanning the whole window, the
    paper's setting.
    """
    if family not in FAMILIES:
        raise ValueError(f"family {family!r}: use one of {', '.join(FAMILIES)}")
    if family == "compact":
        length = window_s[1] - window_s[0]
        width = min(DEFAULT_SUPPORT_S, length / 3.0) if width_s is None else min(width_s, length)
        return compact_support_family(window_s, degree, count=count, width_s=width, power=power,
                                      grid_step_s=grid_step_s)
    count = 2 * (degree + 2) if count is None else count
    builder = loeb_cahen_family if family == "loeb-cahen" else hartley_family
    return builder(window_s, degree, count, power)


def segments_from_record(t_s: np.ndarray, delta_deg: np.ndarray, output: np.ndarray,
                         windows_s: Sequence[tuple[float, float]] | None = None) -> list[Segment]:
    """Cut a record into the given windows [t0, tk] (default: the whole record)."""
    t = np.asarray(t_s, dtype=float)
    d, y = np.asarray(delta_deg, dtype=float), np.asarray(output, dtype=float)
    if not windows_s:
        return [Segment(t, d, y)]
    segments = []
    for t0, tk in windows_s:
        if not tk > t0:
            raise IdentificationError(f"window [{t0:g}, {tk:g}] s is empty")
        if t0 < t[0] - 1e-9 or tk > t[-1] + 1e-9:
            raise IdentificationError(f"window [{t0:g}, {tk:g}] s is outside the record "
                                      f"[{t[0]:g}, {t[-1]:g}] s")
        inside = (t >= t0 - 1e-9) & (t <= tk + 1e-9)
        segments.append(Segment(t[inside], d[inside], y[inside]))
    return segments


def identify(segments: Sequence[Segment], order: int = 1, output: str = "r", bias: bool = False,
             functions: Sequence[str] | None = None, family: str = "compact",
             count: int | None = None, width_s: float | None = None, power: int | None = None,
             solver: str = "lstsq", weighting: str | None = None,
             max_condition: float = DEFAULT_MAX_CONDITION) -> NomotoResult:
    """Identify a Nomoto model from one or more segments stacked into one estimate.

    functions: typed expressions in absolute t, used on every segment's own window (they must meet
    eq. 2 there); otherwise the built-in ``family``. weighting: 'gls' (default for the built-in
    families) or 'none' (the paper's unweighted J_f; default for typed functions).
    Raises IdentificationError for data that cannot identify the model.
    """
    model = weak_model(order, output, bias)
    if weighting is None:
        weighting = "none" if functions else "gls"
    systems, labels = [], []
    for seg in segments:
        t = np.asarray(seg.t_s, dtype=float)
        if t.size < 2:
            raise IdentificationError(f"a window holds {t.size} samples")
        window = (float(t[0]), float(t[-1]))
        fs = (expression_functions(functions, window, model.degree) if functions
              else default_functions(window, model.degree, family, count, width_s, power,
                                     uniform_step_s(t)))
        labels = [f.label for f in fs]
        systems.append(build_system(t, seg.delta_deg, seg.output, model, fs))
    system = stack_systems(systems)
    solution = solve(system, solver=solver, weighting=weighting, max_condition=max_condition)
    return _result(solution, model, order, output, bias, segments, system.windows_s, labels)


def identify_record(t_s: np.ndarray, delta_deg: np.ndarray, response: np.ndarray,
                    windows_s: Sequence[tuple[float, float]] | None = None, **options: Any
                    ) -> NomotoResult:
    """``identify`` on windows of one record (default: the whole record); response is r or ψ
    as ``options["output"]`` says."""
    return identify(segments_from_record(t_s, delta_deg, response, windows_s), **options)


def physical_parameters(alpha: np.ndarray, order: int, bias: bool) -> dict[str, float]:
    """(K, T[, T1, T2, T3][, bias_deg]) from α (r-form coefficients; the ψ-form has the same)."""
    a0, a1 = alpha[0], alpha[1]
    if a0 == 0.0:
        raise IdentificationError("identified a0 = 0: K is unbounded (no steady turning rate)")
    out = {"K": 1.0 / a0}
    if order == 1:
        out["T"] = a1 / a0
    else:
        total, product = a1 / a0, alpha[2] / a0
        disc = total * total - 4.0 * product
        if disc < 0.0:
            raise IdentificationError(
                f"second-order fit has complex time constants (T1 + T2 = {total:.4g} s, "
                f"T1 T2 = {product:.4g} s²): the data does not support a second-order Nomoto model "
                "with real T1, T2; use order 1 or a more exciting manoeuvre")
        root = math.sqrt(disc)
        out.update(T1=(total - root) / 2.0, T2=(total + root) / 2.0, T3=alpha[3])
        out["T"] = out["T1"] + out["T2"] - out["T3"]
    if bias:
        out["bias_deg"] = alpha[-1]
    return out


def _refuse_unstable(params: dict[str, float], order: int) -> None:
    """A steering model with a non-positive time constant describes no ship: refuse it rather than
    report it (it comes from records too short or too quiet for the model's order)."""
    names = ("T",) if order == 1 else ("T1", "T2")
    for name in names:
        if not params[name] > 0.0:
            raise IdentificationError(
                f"identified {name} = {params[name]:.4g} s is not a positive time constant: the data "
                f"does not support a {'first' if order == 1 else 'second'}-order Nomoto model "
                "(window too short or too little rudder activity); use a longer window or order 1")


def _delta_method(alpha: np.ndarray, covariance: np.ndarray, order: int, bias: bool
                  ) -> dict[str, float]:
    """Standard errors of the physical parameters (hil.ident.modulating.delta_method)."""
    return delta_method(lambda a: physical_parameters(a, order, bias), alpha, covariance)


def _result(solution: WeakSolution, model: WeakModel, order: int, output: str, bias: bool,
            segments: Sequence[Segment], windows: list[tuple[float, float]],
            labels: list[str]) -> NomotoResult:
    alpha = solution.alpha
    params = physical_parameters(alpha, order, bias)
    _refuse_unstable(params, order)
    errors = _delta_method(alpha, solution.covariance, order, bias)
    quantile = t_quantile(0.975, solution.dof) if solution.dof > 0 else math.nan
    ci95 = {n: ([params[n] - quantile * errors[n], params[n] + quantile * errors[n]]
                if math.isfinite(errors[n]) and solution.dof > 0 else None) for n in params}
    std_error = {n: (errors[n] if solution.dof > 0 and math.isfinite(errors[n]) else None)
                 for n in params}
    result = NomotoResult(
        model=f"nomoto{order}", output=output, K=params["K"], T=params["T"],
        alpha=[float(a) for a in alpha], alpha_names=solution.names, J_f=solution.J_f,
        condition=solution.condition, gram_condition=solution.gram_condition, ci95=ci95,
        std_error=std_error, fit_percent=math.nan,
        window=[min(w[0] for w in windows), max(w[1] for w in windows)],
        windows=[list(w) for w in windows], T1=params.get("T1"), T2=params.get("T2"),
        T3=params.get("T3"), bias_deg=params.get("bias_deg"), functions=labels)
    result.fit_percent = fit_percent(result, segments)
    return result


def model_response(result: NomotoResult, segment: Segment) -> np.ndarray:
    """The identified model's output (r in deg/s or ψ in deg) on a segment's measured rudder, its
    initial state fitted by least squares: the simulated side of fit_percent, and what a plot of
    the fit draws beside the measurement."""
    column = 0 if result.output == "r" else 1
    t = np.asarray(segment.t_s, dtype=float)
    u = np.asarray(segment.delta_deg, dtype=float) - (result.bias_deg or 0.0)
    forced_all, free_all = response_with_free_basis(result.plant(), t, u)
    forced, basis = forced_all[:, column], free_all[:, column, :]
    y = np.asarray(segment.output, dtype=float)
    x0 = np.linalg.lstsq(basis, y - forced, rcond=None)[0]
    return forced + basis @ x0


def fit_percent(result: NomotoResult, segments: Sequence[Segment]) -> float:
    """NRMSE fit (%) of the identified model simulated on the measured rudder, all segments pooled."""
    y = np.concatenate([np.asarray(seg.output, dtype=float) for seg in segments])
    y_hat = np.concatenate([model_response(result, seg) for seg in segments])
    spread = float(np.linalg.norm(y - np.mean(y)))
    if spread == 0.0:
        return math.nan
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / spread)
