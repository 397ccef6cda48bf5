"""One identification of a steering structure from trials, as `hil identify` reports it (issue 21).

identify_steering: reversal check → modulating-function estimate with the slow disturbance and HAC
intervals (hil.ident.steering) → optional output-error refinement (hil.ident.refine) → speed-scaled
parameters → residual whiteness and fit (hil.ident.diagnostics) → verdict (hil.ident.verdict).
The JSON keys are the issue's "Interface the checks use"; docs/identification.md has the reasoning.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hil.ident import diagnostics, steering, structures, verdict
from hil.ident.excitation import (
    excitation_problem,
    rudder_amplitude_deg,
    rudder_periods,
    unanswered_rudder,
)
from hil.ident.modulating import IdentificationError
from hil.ident.quantiles import t_quantile
from hil.ident.refine import refine_output_error
from hil.ident.result import Options, SteeringResult, json_clean, refused  # noqa: F401 (re-exported)
from hil.ident.steering import Trial

# "auto" adds the heading term when a trial's mean disturbance exceeds this (deg) and its interval
# excludes zero: a steady yaw moment comes from wind (and the screw), and the wind's moment changes
# with the heading; in calm water the term only costs precision.
HEADING_TERM_DEG = 1.0


# Records shorter than this (s) are not judged closed-loop (a short open-loop step holds no 20 s span).
CLOSED_LOOP_MIN_S = 120.0
CLOSED_LOOP = ("closed loop: no window holds the rudder still (a controller steered, its rudder answering "
               "the heading, so rudder and disturbance are correlated and the estimate is biased; on "
               "the calm silm-3leg mission nomoto1 predicts zig-zags at 67-84 %, norrbin at 93-96 %); "
               "validate on a zig-zag (--validate)")


def excitation_problems(trials: Sequence[Trial], options: Options) -> tuple[list[str], list[str]]:
    """(why the trials are poorly excited: too little rudder or heading, hil.ident.excitation;
    warnings: a closed-loop record with no held rudder at all, a mission log)."""
    poor = [p for p in (excitation_problem(tr.t_s, tr.delta_deg, tr.psi_deg) for tr in trials) if p]
    long_enough = sum(tr.t_s[-1] - tr.t_s[0] for tr in trials) >= CLOSED_LOOP_MIN_S
    held = any(rudder_periods(tr.t_s, tr.delta_deg, diagnostics.start_rate(tr.t_s, tr.psi_deg, tr.r_deg_s),
                              options.rudder_turns_bow_to_port) for tr in trials)
    return poor, ([CLOSED_LOOP] if long_enough and not held else [])


def reversal_problem(trials: Sequence[Trial], options: Options) -> str | None:
    """The first trial whose heading never answered a held rudder (hil.ident.excitation), or None."""
    for tr in trials:
        rate = diagnostics.start_rate(tr.t_s, tr.psi_deg, tr.r_deg_s)
        why = unanswered_rudder(rudder_periods(tr.t_s, tr.delta_deg, rate, options.rudder_turns_bow_to_port))
        if why:
            return f"{tr.source or 'record'}: {why}" if len(trials) > 1 else why
    return None


DEFAULT_OPTIONS = Options()


def identify_steering(trials: Sequence[Trial], options: Options = DEFAULT_OPTIONS) -> SteeringResult:
    """The whole identification of one structure from pooled trials (module docstring)."""
    if not trials:
        raise IdentificationError("no windows to identify from")
    why = reversal_problem(trials, options)
    if why:
        return refused(options.model, why, trials)
    poor, notes = excitation_problems(trials, options)
    try:
        regression, estimate = _weak_estimate(trials, options, options.heading == "on")
        if options.heading == "auto" and _steady_disturbance(regression, estimate):
            regression, estimate = _weak_estimate(trials, options, True)
        physical = steering.physical_from_alpha(options.model, estimate.alpha)
    except steering.PoorlyExcited as exc:
        if poor:  # a straight line: no estimate, and that is the finding, not an input error
            return refused(options.model, f"{poor[0]} ({exc})", trials, status="poorly excited")
        raise
    result = _mf_result(options, trials, regression, estimate, physical)
    if options.refine:
        result = refine_output_error(result, trials, options)
    finish(result, trials, options, poor, notes)
    return result


def _weak_estimate(trials: Sequence[Trial], options: Options, heading: bool
                   ) -> tuple[steering.WeakRegression, steering.Estimate]:
    regression = steering.weak_regression(options.model, trials, options.support_s,
                                          options.knot_spacing_s(), heading)
    return regression, steering.solve(regression)


def _steady_disturbance(regression: steering.WeakRegression, estimate: steering.Estimate) -> bool:
    """Whether some trial's mean disturbance is larger than HEADING_TERM_DEG and significant."""
    quantile = float(t_quantile(0.975, estimate.dof))
    for i, knots_s in enumerate(regression.knots_s):
        first, _ = regression.disturbance_columns(i)
        weights = np.zeros(estimate.alpha.size)
        weights[first:first + len(knots_s)] = 1.0 / len(knots_s)
        mean = float(weights @ estimate.alpha)
        half = quantile * math.sqrt(max(float(weights @ estimate.covariance @ weights), 0.0))
        if abs(mean) > HEADING_TERM_DEG and abs(mean) > half:
            return True
    return False


def _mf_result(options: Options, trials: Sequence[Trial], regression: steering.WeakRegression,
               estimate: steering.Estimate, physical: dict[str, float]) -> SteeringResult:
    n = regression.n_alpha
    errors = steering.delta_method(options.model, estimate.alpha[:n], estimate.covariance[:n, :n])
    quantile = float(t_quantile(0.975, estimate.dof))
    disturbances = [_trial_disturbance(regression, estimate.alpha, i) for i in range(len(trials))]
    means = [float(np.mean([d["delta0_deg"](float(x)) for x in tr.t_s[::10]]))
             for d, tr in zip(disturbances, trials)]
    parameters = {**physical, "delta0_deg": float(np.average(means, weights=[len(tr.t_s) for tr in trials]))}
    ci95 = {name: ([value - quantile * errors[name], value + quantile * errors[name]]
                   if math.isfinite(errors.get(name, math.nan)) else None)
            for name, value in physical.items()}
    ci95["delta0_deg"] = _disturbance_interval(regression, estimate, quantile)
    result = SteeringResult(options.model, parameters, ci95, None, {}, {},
                            windows=[list(tr.window_s) for tr in trials],
                            sources=[tr.source for tr in trials], trial_disturbances=disturbances)
    result.disturbance = {"kind": options.disturbance, "heading_term": regression.heading_term,
                          "knot_spacing_s": options.disturbance_s if options.disturbance == "slow" else None,
                          "per_trial_mean_deg": means,
                          "per_trial_psi_gain": [d.get("psi_gain", 0.0) for d in disturbances],
                          "per_trial_psi_ref_deg": [d.get("psi_ref_deg", 0.0) for d in disturbances]}
    result.details = {"alpha": [float(a) for a in estimate.alpha[:n]], "condition": estimate.condition,
                      "hac_bandwidth_rows": estimate.bandwidth_rows, "interval_dof": estimate.dof,
                      "output": "psi"}
    return result


def _disturbance_interval(regression: steering.WeakRegression, estimate: steering.Estimate,
                          quantile: float) -> list[float] | None:
    """The interval of the mean of the knot coefficients (δ0 as one number)."""
    weights = np.zeros(estimate.alpha.size)
    for i, knots_s in enumerate(regression.knots_s):
        first, _ = regression.disturbance_columns(i)
        weights[first:first + len(knots_s)] = 1.0
    if not weights.any():
        return None
    weights /= weights.sum()
    mean = float(weights @ estimate.alpha)
    half = quantile * math.sqrt(max(float(weights @ estimate.covariance @ weights), 0.0))
    return [mean - half, mean + half]


def _trial_disturbance(regression: steering.WeakRegression, alpha: np.ndarray, index: int
                       ) -> dict[str, Any]:
    """One trial's disturbance as structures' parameters: δ0(t) and the heading term."""
    out: dict[str, Any] = {"delta0_deg": _disturbance_function(regression, alpha, index)}
    if regression.heading_term:
        first, count = regression.disturbance_columns(index)
        out.update(psi_gain=float(alpha[first + count - 1]), psi_ref_deg=regression.heading_ref_deg[index])
    return out


def _disturbance_function(regression: steering.WeakRegression, alpha: np.ndarray,
                          index: int) -> Callable[[float], float]:
    """d(t) of one trial as a fast scalar function (piecewise linear on its knots, held outside);
    the heading term is not in it (see _heading_terms)."""
    if not regression.knots_s:
        return lambda _t: 0.0
    offset, _ = regression.disturbance_columns(index)
    knots_s = [float(x) for x in regression.knots_s[index]]
    values = [float(x) for x in alpha[offset:offset + len(knots_s)]]
    if len(knots_s) == 1 or not math.isfinite(knots_s[-1] - knots_s[0]):
        return lambda _t, v=values[0]: v
    t0, step, last = knots_s[0], (knots_s[-1] - knots_s[0]) / (len(knots_s) - 1), len(knots_s) - 1

    def d(t: float) -> float:
        x = min(max((t - t0) / step, 0.0), float(last))
        j = min(int(x), last - 1)
        return values[j] + (values[j + 1] - values[j]) * (x - j)
    return d


def finish(result: SteeringResult, trials: Sequence[Trial], options: Options, poor: list[str],
           notes: Sequence[str] = ()) -> None:
    """Speed-scaled parameters, residuals, fit, physical checks and the verdict, in place."""
    assert result.parameters is not None
    _, reference = steering.speed_scales(trials)
    if reference:
        result.nondimensional = {**structures.to_nondimensional(result.model, result.parameters,
                                                                reference, options.length_m),
                                 "speed_m_s": reference, "length_m": options.length_m}
    series, fits = [], []
    for tr, d in zip(trials, result.trial_disturbances):
        params = result.params_at(tr.speed_m_s, d)
        try:
            series.append(diagnostics.prediction_residuals(result.model, params, tr.t_s, tr.delta_deg,
                                                           tr.psi_deg, tr.r_deg_s))
            fits.append(diagnostics.fit_percent(tr.psi_deg, diagnostics.free_run(
                result.model, params, tr.t_s, tr.delta_deg, tr.psi_deg, tr.r_deg_s)))
        except FloatingPointError:
            fits.append(-math.inf)
    result.residuals = diagnostics.residual_summary(series)
    result.fit_percent = float(np.min(fits)) if fits else None
    result.verdict, result.warnings = verdict.judge(result.model, result.parameters, result.ci95,
                                                    result.residuals, result.fit_percent, poor,
                                                    asymmetry=asymmetry(result, trials))
    result.warnings += list(notes)


def validated_verdict(result: SteeringResult, trials: Sequence[Trial], validation: Sequence[dict],
                      options: Options = DEFAULT_OPTIONS) -> None:
    """The verdict again with the validation records' fits (`validation` entries of the JSON, each
    with fit_percent), in place: rule 3 then judges the fit on them instead of the training."""
    if result.parameters is None or not validation:
        return
    fits = [v["fit_percent"] for v in validation if v.get("fit_percent") is not None]
    poor, notes = excitation_problems(trials, options)
    result.verdict, result.warnings = verdict.judge(result.model, result.parameters, result.ci95,
                                                    result.residuals, result.fit_percent, poor,
                                                    validation_fits=fits, asymmetry=asymmetry(result, trials))
    result.warnings += list(notes)


def asymmetry(result: SteeringResult, trials: Sequence[Trial]) -> float:
    """The largest |mean disturbance| / rudder amplitude (95th percentile of |δ|) over the windows."""
    means = result.disturbance.get("per_trial_mean_deg") or [0.0] * len(trials)
    ratios = [abs(d) / max(rudder_amplitude_deg(tr.delta_deg), 1e-9) for d, tr in zip(means, trials)]
    return max(ratios, default=0.0)


def wrap_legacy(legacy: Any, trials: Sequence[Trial], options: Options) -> SteeringResult:
    """A hil.ident.nomoto result (the paper's functions or the r form) with the issue-21 report:
    speed scaling, residuals, verdict; its intervals assume white sample noise (said in warnings)."""
    parameters = {"K": legacy.K, "T": legacy.T}
    if legacy.model == "nomoto2":
        parameters.update(T1=legacy.T1, T2=legacy.T2, T3=legacy.T3)
    parameters["delta0_deg"] = legacy.bias_deg or 0.0
    ci95 = dict(legacy.ci95)
    ci95.setdefault("delta0_deg", ci95.pop("bias_deg", None))
    result = SteeringResult(legacy.model, parameters, ci95, None, {}, {},
                            method="modulating functions (issue-5 estimator)",
                            windows=[list(w) for w in legacy.windows], sources=[tr.source for tr in trials],
                            disturbance={"kind": "constant" if legacy.bias_deg is not None else "none",
                                         "heading_term": False},
                            details={"output": legacy.output, "alpha": legacy.alpha, "J_f": legacy.J_f,
                                     "condition": legacy.condition, "legacy_fit_percent": legacy.fit_percent},
                            trial_disturbances=[{"delta0_deg": parameters["delta0_deg"]} for _ in trials])
    if legacy.bias_deg is not None:
        result.details["bias_deg"] = legacy.bias_deg
    poor, notes = excitation_problems(trials, options)
    finish(result, trials, options, poor, notes)
    result.warnings.append("intervals of this estimator assume white sample noise (the default "
                           "estimator's HAC intervals hold under coloured residuals)")
    return result
