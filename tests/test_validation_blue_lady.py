"""Issue 21's validation done-when items on the simulated Blue Lady, sailed here by `hil trial`'s
engine (hil.cli.ident.run_trial, lockstep): a Norrbin model identified from zig-zags at two
amplitudes predicts trials at other amplitudes and another speed at >= 90 % fit, recomputed from
its JSON alone; under silm-lake weather a model from one lake trial predicts another 30 s ahead at
>= 80 %. The estimator is hil.ident.steering (identmodels' weak forms, merged from their branch)."""
from __future__ import annotations

import json
import math

import pytest

from hil.cli.ident import run_trial, trial_settings
from hil.config.mission import bundled_mission_path, load_mission
from hil.ident import read_record, structures
from hil.ident.steering import Trial, physical_from_alpha, solve, speed_scales, weak_regression
from hil.ident.validation import recompute_fit, validate


@pytest.fixture(scope="module")
def sail(tmp_path_factory):
    """sail(mission, amplitude, speed) -> the trial's record (cached per module)."""
    directory = tmp_path_factory.mktemp("trials")
    cache = {}

    def sailed(mission_name: str, amplitude_deg: float, speed_m_s: float):
        key = (mission_name, amplitude_deg, speed_m_s)
        if key not in cache:
            mission = load_mission(bundled_mission_path(mission_name))
            settings = trial_settings(mission, "zigzag", amplitude_deg, speed_m_s, 600.0)
            path = directory / f"{mission_name}-{amplitude_deg:g}-{speed_m_s:g}.mcap"
            result, report = run_trial(mission, settings, path)
            assert report["passed"], report["reversal_check"]["reason"]
            cache[key] = read_record(result.log_path)
        return cache[key]
    return sailed


def identified_json(model: str, records, disturbance_s: float) -> dict:
    """The model as `hil identify --json` carries it (model, parameters, nondimensional), through
    a JSON text so that nothing but its numbers survives."""
    trials = [Trial(r.t_s, r.delta_deg, r.psi_deg, r.r_deg_s, r.mean_speed_m_s()) for r in records]
    regression = weak_regression(model, trials, disturbance_s=disturbance_s)
    estimate = solve(regression)
    params = physical_from_alpha(model, estimate.alpha)
    extra = estimate.alpha[regression.n_alpha:]
    params["delta0_deg"] = float(extra.mean()) if extra.size else 0.0
    _, speed = speed_scales(trials)
    nd = structures.to_nondimensional(model, params, speed, structures.BLUE_LADY_LENGTH_M)
    out = {"model": model, "parameters": params,
           "nondimensional": {**nd, "speed_m_s": speed, "length_m": structures.BLUE_LADY_LENGTH_M}}
    return json.loads(json.dumps(out))


def test_norrbin_from_two_amplitudes_predicts_other_amplitudes_and_speed(sail):
    train = [sail("silm-trial", 5.0, 0.5), sail("silm-trial", 20.0, 0.5)]
    model = identified_json("norrbin", train, math.inf)
    assert model["parameters"]["K"] < 0.0 and model["parameters"]["n3"] > 0.0
    for amplitude, speed in ((10.0, 0.5), (15.0, 0.8)):
        record = sail("silm-trial", amplitude, speed)
        entry = validate(model, record)
        assert entry["speed_m_s"] == pytest.approx(speed, rel=0.05)
        assert entry["fit_percent"] >= 90.0, (amplitude, speed, entry["fit_percent"])
        assert recompute_fit(model, record) == pytest.approx(entry["fit_percent"], abs=1e-9)


def test_a_lake_trial_predicts_another_30_s_ahead(sail):
    model = identified_json("nomoto1", [sail("silm-lake", 20.0, 1.0)], 600.0)
    record = sail("silm-lake", 15.0, 1.0)
    entry = validate(model, record, horizon_s=30.0)
    assert entry["fit_percent"] >= 80.0
    # the free run beside it: the lake's heading-dependent yaw moment is not a constant δ0
    assert entry["free_run_fit_percent"] < entry["fit_percent"]
    assert recompute_fit(model, record, horizon_s=30.0) == pytest.approx(entry["fit_percent"], abs=1e-9)
