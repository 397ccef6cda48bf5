"""Output-error refinement of a modulating-function estimate (`hil identify --refine`, issue 21).

The prediction-error criterion of an output-error model: minimise Σ (ψ − ψ̂)² over every trial, ψ̂
the free run of the structure (hil.ident.structures) from the trial's first heading, with the
measured rudder. Unknowns: the structure's parameters at the reference speed (every trial rescaled to
its own speed, as in the weak form), and per trial its initial rate, a constant δ0 and, when the
estimate has one, the heading gain of the disturbance. Seeded by the modulating-function estimate
(scipy.optimize.least_squares, trust region), on the record resampled every OE_STEP_S.

Intervals: the sandwich (JᵀJ)⁻¹ S (JᵀJ)⁻¹ with S the Newey–West sum over the residual's own memory
(the first lag where its autocorrelation falls below 0.2, times 1.5, as for the weak form), and a
Student t quantile on ν = 1.5 n/L − p: output-error residuals are strongly coloured under a
disturbance, and these intervals say so.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from hil.ident import diagnostics, steering, structures
from hil.ident.quantiles import t_quantile
from hil.ident.result import Options, SteeringResult
from hil.ident.steering import Trial

OE_STEP_S = 0.5


def _resampled(trial: Trial) -> Trial:
    dt = float(np.median(np.diff(trial.t_s)))
    stride = max(1, int(round(OE_STEP_S / dt)))
    r = None if trial.r_deg_s is None else diagnostics.start_rate(trial.t_s, trial.psi_deg, trial.r_deg_s)
    return Trial(trial.t_s[::stride], trial.delta_deg[::stride], trial.psi_deg[::stride],
                 None if r is None else r[::stride], trial.speed_m_s, trial.source)


def _names(model: str) -> list[str]:
    return [n for n in structures.parameter_names(model) if n != "delta0_deg"]


def refine_output_error(result: SteeringResult, trials: Sequence[Trial], options: Options) -> SteeringResult:
    """The output-error estimate seeded by result (a modulating-function estimate), in a new result."""
    assert result.parameters is not None
    model, names = result.model, _names(result.model)
    data = [_resampled(t) for t in trials]
    scales, _ = steering.speed_scales(trials)
    heading = bool(result.disturbance.get("heading_term"))
    seed = [result.parameters[n] for n in names]
    for i, tr in enumerate(data):
        rate = diagnostics.start_rate(tr.t_s, tr.psi_deg, tr.r_deg_s)
        seed += [float(rate[0]), result.disturbance["per_trial_mean_deg"][i]]
        seed += [result.disturbance["per_trial_psi_gain"][i]] if heading else []
    per_trial = 2 + int(heading)

    def unpack(x: np.ndarray, i: int) -> tuple[dict, float]:
        params = _at_scale(model, dict(zip(names, x[:len(names)])), scales[i])
        r0, d0, *gain = x[len(names) + per_trial * i:len(names) + per_trial * (i + 1)]
        params.update(delta0_deg=float(d0), psi_gain=float(gain[0]) if gain else 0.0,
                      psi_ref_deg=float(np.mean(data[i].psi_deg)))
        return params, float(r0)

    def residual(x: np.ndarray) -> np.ndarray:
        out = []
        for i, tr in enumerate(data):
            params, r0 = unpack(x, i)
            try:
                psi, _ = structures.simulate(model, params, tr.t_s, tr.delta_deg, float(tr.psi_deg[0]), r0)
            except FloatingPointError:
                psi = np.full_like(tr.psi_deg, 1e6)
            out.append(tr.psi_deg - psi)
        return np.concatenate(out)

    import scipy.optimize  # here: only --refine needs it, and it takes a third of a second to import

    fit = scipy.optimize.least_squares(residual, np.asarray(seed, dtype=float), x_scale="jac", max_nfev=60)
    return _refined_result(result, fit, names, data, unpack, options)


def _at_scale(model: str, params: dict, scale: float) -> dict:
    """Parameters at the reference speed moved to a trial's (time constants × s, K ÷ s, n3 × s²)."""
    out = dict(params)
    for name in ("T", "T1", "T2", "T3"):
        if name in out:
            out[name] = out[name] * scale
    out["K"] = out["K"] / scale
    if "n3" in out:
        out["n3"] = out["n3"] * scale ** 2
    return out


def _refined_result(seed: SteeringResult, fit, names: list[str], data: list[Trial], unpack,
                    options: Options) -> SteeringResult:
    jac, res = fit.jac, fit.fun
    trial_of_row = np.concatenate([np.full(len(tr.t_s), i) for i, tr in enumerate(data)])
    memory = next((lag for lag in range(1, len(res) // 3)
                   if diagnostics.autocorrelation(res, lag) < steering.CORRELATION_FLOOR), len(res) // 3)
    lag = max(1, int(round(steering.BANDWIDTH_FACTOR * memory)))
    bread = np.linalg.pinv(jac.T @ jac)
    n, p = jac.shape
    cov = bread @ steering.newey_west(jac, res, trial_of_row, lag) @ bread * n / max(n - p, 1)
    dof = max(steering.DOF_PER_ROW_BLOCK * n / lag - p, 1.0)
    quantile = float(t_quantile(0.975, dof))
    x = fit.x
    parameters = dict(zip(names, (float(v) for v in x[:len(names)])))
    trial_terms = [unpack(x, i)[0] for i in range(len(data))]
    means = [float(t["delta0_deg"]) for t in trial_terms]
    parameters["delta0_deg"] = float(np.mean(means))
    ci95 = {name: [float(x[j] - quantile * math.sqrt(max(cov[j, j], 0.0))),
                   float(x[j] + quantile * math.sqrt(max(cov[j, j], 0.0)))] for j, name in enumerate(names)}
    if "T1" in parameters:
        parameters["T"] = parameters["T1"] + parameters["T2"] - parameters["T3"]
    disturbance = {**seed.disturbance, "kind": "constant (output error)", "knot_spacing_s": None,
                   "per_trial_mean_deg": means,
                   "per_trial_psi_gain": [float(t["psi_gain"]) for t in trial_terms]}
    details = {**seed.details, "seed_parameters": seed.parameters, "oe_cost": float(fit.cost),
               "oe_bandwidth_samples": lag, "interval_dof": dof, "oe_step_s": OE_STEP_S}
    return dataclasses.replace(
        seed, parameters=parameters, ci95=ci95, method="output error (seeded by modulating functions)",
        disturbance=disturbance, details=details,
        trial_disturbances=[{k: t[k] for k in ("delta0_deg", "psi_gain", "psi_ref_deg")}
                            for t in trial_terms])
