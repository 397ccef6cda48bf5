"""The verdict of an identification, from the rules of docs/identification.md (issue 21, part 6).

In order, the first rule that applies:
1. ``refused`` — no result is given: the heading never answered a held rudder (a zig-zag that never
   reversed), or a time constant is not positive (T, or T1/T2 of nomoto2: no ship).
2. ``poorly excited`` — the record's rudder or heading barely moved (hil.ident.excitation), or the
   95 % interval of K or of a time constant includes zero or a non-physical value, or is wider than
   ±WIDE_FRACTION of its estimate: the data cannot pin the parameter down.
3. ``model inadequate`` — the structure does not describe the record: the short-horizon residuals are
   not white (Ljung–Box p < WHITENESS_P and lag-1 autocorrelation > RESIDUAL_LAG1, unless their rms
   is below RESIDUAL_FLOOR_DEG, a noise-free record's numerical floor), or the simulated
   fit (free run over each training trial; over each validation record when given) is below
   MIN_FIT_PERCENT, or a Norrbin n3 < 0 (a cubic that makes large turns unstable), or (a linear
   structure) the steady disturbance exceeds MAX_ASYMMETRY of the rudder amplitude.
4. ``trustworthy`` — none of these.
Warnings (any verdict): an interval that includes zero or a non-physical value; an n3 interval that
includes zero (the cubic is not resolved; nomoto1 may do).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

WHITENESS_P = 0.01
RESIDUAL_LAG1 = 0.3
# Residuals smaller than this (deg rms) are at the numerical floor of a noise-free record (the
# rudder's sampling, the RK4 steps): their colour says nothing about the structure.
RESIDUAL_FLOOR_DEG = 0.01
MIN_FIT_PERCENT = 80.0
WIDE_FRACTION = 0.5
TIME_CONSTANTS = ("T", "T1", "T2")
# |δ0| above this fraction of the rudder amplitude: (A + δ0)/(A − δ0) > 3 (rule 3).
MAX_ASYMMETRY = 0.5


def interval_problems(parameters: Mapping[str, float], ci95: Mapping[str, Sequence[float] | None]
                      ) -> list[str]:
    """Intervals of K and the time constants that include zero or negative time, or are too wide."""
    problems = []
    for name in ("K",) + TIME_CONSTANTS:
        if name not in parameters:
            continue
        interval = ci95.get(name)
        value = parameters[name]
        if interval is None:
            problems.append(f"{name} has no interval (too few independent weak-form rows)")
            continue
        low, high = interval
        if name == "K" and low <= 0.0 <= high:
            problems.append(f"the 95 % interval of K [{low:.4g}, {high:.4g}] includes zero")
        elif name != "K" and low <= 0.0:
            problems.append(f"the 95 % interval of {name} [{low:.4g}, {high:.4g}] s includes "
                            "non-positive time constants")
        elif (high - low) / 2.0 > WIDE_FRACTION * abs(value):
            problems.append(f"the 95 % interval of {name} [{low:.4g}, {high:.4g}] is wider than "
                            f"±{100 * WIDE_FRACTION:.0f} % of its value")
    return problems


def judge(model: str, parameters: Mapping[str, float], ci95: Mapping[str, Sequence[float] | None],
          residuals: Mapping[str, Any], fit_percent: float | None, poor: Sequence[str],
          validation_fits: Sequence[float] = (), asymmetry: float = 0.0) -> tuple[dict[str, str], list[str]]:
    """({status, reason}, warnings) by the rules of the module docstring; asymmetry: the largest
    |steady disturbance| / rudder amplitude of the windows."""
    warnings = interval_problems(parameters, ci95)
    n3 = ci95.get("n3") if model == "norrbin" else None
    if n3 and n3[0] <= 0.0 <= n3[1]:
        warnings.append(f"the 95 % interval of n3 [{n3[0]:.4g}, {n3[1]:.4g}] includes zero: the "
                        "cubic is not resolved by these records (nomoto1 may do as well)")
    for name in TIME_CONSTANTS:
        if name in parameters and not parameters[name] > 0.0:
            return ({"status": "refused", "reason": f"identified {name} = {parameters[name]:.4g} s is not "
                     "a positive time constant: the records do not support this structure"}, warnings)
    if poor:
        return {"status": "poorly excited", "reason": poor[0]}, warnings
    excitation = [w for w in warnings if "includes" in w and "n3" not in w or "wider" in w]
    if excitation:
        return {"status": "poorly excited", "reason": excitation[0]}, warnings
    inadequate = _inadequacy(model, parameters, residuals, fit_percent, validation_fits)
    if not inadequate and model != "norrbin" and asymmetry > MAX_ASYMMETRY:
        inadequate = (f"the steady disturbance is {100 * asymmetry:.0f} % of the rudder amplitude: one side "
                      f"of the manoeuvre has over {(1 + MAX_ASYMMETRY) / (1 - MAX_ASYMMETRY):.0f} times the "
                      "other's effective rudder, and a linear model fitted about that operating point is "
                      "not the boat's at midships (use a larger amplitude, or norrbin on several)")
    if inadequate:
        return {"status": "model inadequate", "reason": inadequate}, warnings
    trusted = _why_trusted(residuals, fit_percent, validation_fits)
    return {"status": "trustworthy", "reason": trusted}, warnings


def _inadequacy(model: str, parameters: Mapping[str, float], residuals: Mapping[str, Any],
                fit_percent: float | None, validation_fits: Sequence[float]) -> str | None:
    p, lag1 = residuals.get("whiteness_p"), residuals.get("lag1_autocorrelation")
    floor = (residuals.get("rms_deg") or 0.0) < RESIDUAL_FLOOR_DEG
    if p is not None and lag1 is not None and p < WHITENESS_P and lag1 > RESIDUAL_LAG1 and not floor:
        return (f"the {residuals.get('horizon_s', 0):g} s prediction residuals are not white (lag-1 "
                f"autocorrelation {lag1:.2f}, Ljung-Box p = {p:.2g}): dynamics the structure misses")
    fits = [f for f in validation_fits if f is not None]
    if fits and min(fits) < MIN_FIT_PERCENT:
        return f"validation fit {min(fits):.1f} % < {MIN_FIT_PERCENT:g} %"
    if not fits and fit_percent is not None and (math.isnan(fit_percent) or fit_percent < MIN_FIT_PERCENT):
        return f"simulated fit on the training records {fit_percent:.1f} % < {MIN_FIT_PERCENT:g} %"
    if model == "norrbin" and parameters.get("n3", 0.0) < 0.0:
        return (f"n3 = {parameters['n3']:.3g} s²/deg² < 0: a cubic that makes large turns unstable (one "
                "amplitude cannot resolve it; pool trials of several amplitudes)")
    return None


def _why_trusted(residuals: Mapping[str, Any], fit_percent: float | None,
                 validation_fits: Sequence[float]) -> str:
    p = residuals.get("whiteness_p")
    fit = (f"validation fit >= {min(validation_fits):.1f} %" if validation_fits
           else f"training fit {fit_percent:.1f} %" if fit_percent is not None else "no fit")
    white = f"residuals white enough (Ljung-Box p = {p:.2g})" if p is not None else "no residual test"
    return f"intervals exclude zero and non-physical values, {white}, {fit}"
