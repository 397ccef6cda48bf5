"""`--model auto`: rank the structures by their simulated fit on records they were not fitted to.

Score of a structure: the smallest free-run heading fit (hil.ident.diagnostics.fit_percent, as
MATLAB's ``compare``) over the validation records when they are given; otherwise held out from the
training records themselves: leave one trial out when there are several (each trial predicted by the
model fitted on the others), else the record's two halves, each predicted by the model fitted on the
other. A validation record is simulated from its first heading and rate with its measured rudder, the
model rescaled to its measured speed (the non-dimensional parameters) and the training's mean δ0.
A structure that is refused or poorly excited gets no score. The best score wins; a more complex
structure must beat a simpler one (nomoto1 < norrbin < nomoto2) by PARSIMONY_PERCENT to be chosen.
If the winner is not trustworthy and another structure is (on the whole record: held-out halves can
be too short for it), the trustworthy one is chosen, scored by its whole-record fit, and the reason
says so.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from hil.ident import diagnostics
from hil.ident.modulating import IdentificationError
from hil.ident.pipeline import Options, SteeringResult, identify_steering
from hil.ident.records import split_in_halves
from hil.ident.steering import Trial

CANDIDATES = ("nomoto1", "norrbin", "nomoto2")
PARSIMONY_PERCENT = 1.0


def validation_fit(result: SteeringResult, trial: Trial) -> float:
    """Free-run heading fit (%) of an identified model on a record it was not fitted to."""
    if result.parameters is None:
        return math.nan
    params = result.params_at(trial.speed_m_s, {"delta0_deg": result.parameters.get("delta0_deg", 0.0)})
    try:
        simulated = diagnostics.free_run(result.model, params, trial.t_s, trial.delta_deg, trial.psi_deg,
                                         trial.r_deg_s)
    except FloatingPointError:
        return -math.inf
    return diagnostics.fit_percent(trial.psi_deg, simulated)


def _held_out_score(trials: Sequence[Trial], options: Options) -> float:
    """The smallest fit over the held-out folds (module docstring)."""
    if len(trials) >= 2:
        folds = [([t for j, t in enumerate(trials) if j != i], [trials[i]]) for i in range(len(trials))]
    else:
        first, second = split_in_halves(trials[0])
        folds = [([first], [second]), ([second], [first])]
    fits = []
    for train, held in folds:
        try:
            fold = identify_steering(train, options)
        except IdentificationError:
            return math.nan
        if fold.parameters is None:  # a poorly excited fold still predicts: score it
            return math.nan
        fits += [validation_fit(fold, trial) for trial in held]
    return min(fits)


def rank_models(trials: Sequence[Trial], options: Options, validation: Sequence[Trial] = ()
                ) -> SteeringResult:
    """The chosen structure's result, with ``selection`` (each candidate's score) and the reason."""
    rows, results = [], {}
    for model in CANDIDATES:
        if model == "norrbin" and any(t.r_deg_s is None for t in trials):
            rows.append({"model": model, "score_percent": None, "status": "refused",
                         "reason": "needs the yaw rate r for r³"})
            continue
        opts = dataclasses.replace(options, model=model)
        try:
            result = identify_steering(trials, opts)
        except IdentificationError as exc:
            rows.append({"model": model, "score_percent": None, "status": "refused", "reason": str(exc)})
            continue
        score = math.nan
        if result.parameters is not None and result.verdict["status"] not in ("refused", "poorly excited"):
            score = (min(validation_fit(result, v) for v in validation) if validation
                     else _held_out_score(trials, opts))
        results[model] = result
        rows.append({"model": model, "score_percent": score if math.isfinite(score) else None,
                     "status": result.verdict["status"], "reason": result.verdict["reason"]})
    return _choose(rows, results, "validation" if validation else "held-out")


def _choose(rows: list[dict], results: dict[str, SteeringResult], basis: str) -> SteeringResult:
    scored = [r for r in rows if r["score_percent"] is not None]
    if not scored:
        if not results:
            raise IdentificationError("no structure could be identified: "
                                      + "; ".join(f"{r['model']}: {r['reason']}" for r in rows))
        chosen = results.get("nomoto1") or next(iter(results.values()))
        why = f"no structure could be scored on {basis} data; reporting {chosen.model}"
    else:
        best = scored[0]
        for row in scored[1:]:  # candidates in order of complexity
            if row["score_percent"] > best["score_percent"] + PARSIMONY_PERCENT:
                best = row
        chosen = results[best["model"]]
        trusted = [r for r in results.values() if r.verdict["status"] == "trustworthy"]
        if chosen.verdict["status"] != "trustworthy" and trusted:
            # the held-out folds could not score it (each too short for it), the whole record trusts it
            best = next(r for r in rows if r["model"] == trusted[0].model)
            chosen = trusted[0]
            basis = f"whole-record (the only trustworthy structure; {basis} folds too short for it)"
            best["score_percent"] = best["score_percent"] if best["score_percent"] is not None \
                else chosen.fit_percent
        others = ", ".join(f"{r['model']} {r['score_percent']:.1f} %" if r["score_percent"] is not None
                           else f"{r['model']} unscored ({r['status']})" for r in rows if r is not best)
        why = (f"chose {best['model']}: {basis} fit {best['score_percent']:.1f} % against {others} "
               f"(a more complex structure must gain > {PARSIMONY_PERCENT:g} point)")
    chosen.selection = rows
    chosen.details["selection_reason"] = why
    return chosen
