"""Validation of identified models on other records (hil/ident/validation.py): compare's fit, the
free run against structures.simulate, the S-seconds-ahead prediction and its disturbance estimate,
the non-dimensional model at another speed, and the fit recomputed from a JSON alone."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from hil.ident import structures
from hil.ident.modulating import IdentificationError
from hil.ident.validation import (
    free_run,
    model_from_json,
    nrmse_fit_percent,
    recompute_fit,
    trailing_line_end,
    validate,
)

NORRBIN = {"K": -0.021, "T": 30.0, "n3": 60.0, "delta0_deg": 0.0}   # a Blue Lady-like Norrbin
LENGTH_M = 13.78


def zigzag_rudder(t_s: np.ndarray, amplitude_deg: float, half_period_s: float) -> np.ndarray:
    """A rate-limited (11.4 deg/s) square wave of the given amplitude (deg)."""
    square = amplitude_deg * np.sign(np.sin(np.pi * (t_s - t_s[0] + 1e-9) / half_period_s))
    out = np.empty_like(square)
    out[0] = 0.0
    for j in range(1, len(t_s)):
        step = 11.4 * (t_s[j] - t_s[j - 1])
        out[j] = out[j - 1] + np.clip(square[j] - out[j - 1], -step, step)
    return out


def record(model: str, params: dict, amplitude_deg: float = 10.0, seconds: float = 600.0,
           speed_m_s: float | None = None, psi0_deg: float = 3.0, r0_deg_s: float = 0.05):
    """A noise-free record of a structure simulated by structures.simulate (the reference)."""
    t = np.arange(0.0, seconds, 0.1)
    delta = zigzag_rudder(t, amplitude_deg, 80.0)
    psi, r = structures.simulate(model, params, t, delta, psi0_deg, r0_deg_s)
    return SimpleNamespace(t_s=t, delta_deg=delta, psi_deg=psi, r_deg_s=r, source=f"{model}.csv",
                           u_m_s=None if speed_m_s is None else np.full(t.size, speed_m_s))


def test_compare_fit_formula():
    y = np.array([0.0, 1.0, 2.0, 3.0])
    assert nrmse_fit_percent(y, y) == 100.0
    assert nrmse_fit_percent(y, np.full(4, y.mean())) == pytest.approx(0.0)
    # ‖y − ŷ‖ = 1, ‖y − ȳ‖ = sqrt(5)
    assert nrmse_fit_percent(y, y + np.array([1.0, 0, 0, 0])) == pytest.approx(100 * (1 - 1 / 5 ** 0.5))


def test_trailing_line_is_exact_on_a_line_and_causal():
    y = 0.3 * np.arange(50.0) - 2.0
    ends = np.array([9, 20, 49])
    assert trailing_line_end(y, ends, 10) == pytest.approx(y[ends])
    later = y.copy()
    later[21:] = 100.0  # what comes after an end does not change its value
    assert trailing_line_end(later, ends[:2], 10) == pytest.approx(y[ends[:2]])


@pytest.mark.parametrize("model, params", [
    ("nomoto1", {"K": -0.0235, "T": 44.0, "delta0_deg": 0.7}),
    ("norrbin", NORRBIN),
    ("nomoto2", {"K": -0.0235, "T1": 5.24, "T2": 51.02, "T3": 12.3, "delta0_deg": -0.4}),
])
def test_free_run_is_structures_simulate(model, params):
    rec = record(model, params)
    psi = free_run(model, params, rec.t_s, rec.delta_deg, 3.0, 0.05)
    assert np.max(np.abs(psi - rec.psi_deg)) < 1e-3 * np.ptp(rec.psi_deg)


def test_the_true_model_fits_its_record_free_and_ahead():
    rec = record("norrbin", NORRBIN)
    result = {"model": "norrbin", "parameters": NORRBIN}
    assert recompute_fit(result, rec) > 99.99
    # the default start state (lines through the last 10 s of ψ and r, for noisy records) cuts
    # the bend after a switch; a start from the last samples is exact on a noise-free record
    assert recompute_fit(result, rec, horizon_s=30.0) > 90.0
    assert validate(result, rec, horizon_s=30.0, rate_fit_s=0.2)["fit_percent"] > 99.9
    # a wrong model does not: the fit measures something
    wrong = {"model": "norrbin", "parameters": {**NORRBIN, "K": -0.014}}
    assert recompute_fit(wrong, rec) < 90.0


def test_the_prediction_estimates_the_disturbance_from_the_data_before_it():
    # the record has a rudder bias of 2 deg the model does not know: the free run drifts off, the
    # 30 s predictions re-estimate δ0 on the minute before each start and stay on the heading
    rec = record("norrbin", {**NORRBIN, "delta0_deg": 2.0})
    result = {"model": "norrbin", "parameters": NORRBIN}
    entry = validate(result, rec, horizon_s=30.0, rate_fit_s=0.2)
    assert entry["free_run_fit_percent"] < 50.0
    assert entry["fit_percent"] > 99.5
    assert entry["horizon_s"] == 30.0 and entry["window"] == [0.0, pytest.approx(599.9)]
    # the fit is over the predictions' end points: one per start with 60 s before and 30 s after
    assert entry["predictions"] == rec.t_s.size - 600 - 300


def test_a_nondimensional_model_is_rescaled_by_the_records_speed():
    speed = 0.8
    nd = structures.to_nondimensional("norrbin", NORRBIN, 0.5, LENGTH_M)  # the model at 0.5 m/s
    at_speed = structures.from_nondimensional("norrbin", nd, speed, LENGTH_M)
    rec = record("norrbin", at_speed, speed_m_s=speed)
    result = {"model": "norrbin", "parameters": NORRBIN,
              "nondimensional": {**nd, "speed_m_s": 0.5, "length_m": LENGTH_M}}
    assert recompute_fit(result, rec) > 99.99
    # the same JSON without its non-dimensional numbers predicts the faster trial badly
    assert recompute_fit({"model": "norrbin", "parameters": NORRBIN}, rec) < 95.0


def test_the_older_json_form_and_bad_models():
    older = model_from_json({"model": "nomoto1", "K": -0.02, "T": 30.0, "bias_deg": 1.5})
    assert older.parameters == {"K": -0.02, "T": 30.0, "delta0_deg": 1.5}
    with pytest.raises(IdentificationError, match="needs a number 'n3'"):
        model_from_json({"model": "norrbin", "parameters": {"K": -0.02, "T": 30.0}})
    with pytest.raises(IdentificationError, match="names no structure"):
        model_from_json({"model": "nomoto3"})
    rec = record("nomoto1", {"K": -0.02, "T": 30.0}, seconds=80.0)
    with pytest.raises(IdentificationError, match="too short"):
        validate({"model": "nomoto1", "K": -0.02, "T": 30.0}, rec, horizon_s=30.0)


@pytest.mark.parametrize("model, params", [
    ("nomoto1", {"K": -0.0235, "T": 44.0, "delta0_deg": 0.0}),
    ("nomoto2", {"K": -0.0235, "T1": 5.24, "T2": 51.02, "T3": 12.3, "delta0_deg": 0.0}),
])
def test_every_structure_predicts_ahead_through_an_unknown_bias(model, params):
    rec = record(model, {**params, "delta0_deg": -1.5})
    entry = validate({"model": model, "parameters": params}, rec, horizon_s=30.0, rate_fit_s=0.2)
    assert entry["fit_percent"] > 99.0 > entry["free_run_fit_percent"]
