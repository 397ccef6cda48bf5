"""Every identification carries a verdict (issue 21, part 6), from the rules of docs/identification.md
(hil.ident.verdict): on the gateway's own simulated logs a straight line is `poorly excited`, a
zig-zag that never reversed (the lake's steady yaw moment at 0.5 m/s) is `refused` with that reason,
and a mission log's result carries its residual whiteness and a verdict."""
from __future__ import annotations

import contextlib
import io
import json

import pytest

from hil.cli.ident import run_trial
from hil.cli.main import main
from hil.config.mission import bundled_mission_path, load_mission
from hil.core.trials import TrialSettings
from hil.ident.verdict import judge
from hil.run.lockstep import run_lockstep


def identify_json(*args: str) -> tuple[int, dict]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(["identify", *args, "--json"])
    return status, json.loads(out.getvalue().strip().splitlines()[-1])


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("verdict")
    calm = load_mission(bundled_mission_path("silm-3leg"))
    straight = run_lockstep(calm, folder / "straight.mcap", duration_s=120.0)
    mission = run_lockstep(calm, folder / "mission.mcap", duration_s=900.0)
    lake = load_mission(bundled_mission_path("silm-lake"))
    stuck, _ = run_trial(lake, TrialSettings(kind="zigzag", amplitude_deg=10.0, approach_speed_m_s=0.5,
                                             duration_s=400.0), folder / "lake-0.5.mcap")
    return {"straight": str(straight.log_path), "mission": str(mission.log_path),
            "stuck": str(stuck.log_path)}


def test_a_straight_line_is_poorly_excited(logs):
    status, out = identify_json(logs["straight"])
    assert status == 0
    assert out["verdict"]["status"] == "poorly excited"
    assert "rudder" in out["verdict"]["reason"] or "interval" in out["verdict"]["reason"]


def test_a_zigzag_that_never_reversed_is_refused(logs):
    status, out = identify_json(logs["stuck"])
    assert status == 1
    assert out["verdict"]["status"] == "refused" and out["parameters"] is None
    assert "never reversed" in out["verdict"]["reason"] and "starboard" in out["verdict"]["reason"]


def test_a_mission_log_carries_its_whiteness_and_a_verdict(logs):
    status, out = identify_json(logs["mission"])
    assert status in (0, 1)
    residuals = out["residuals"]
    assert residuals["count"] > 20
    assert 0.0 <= residuals["whiteness_p"] <= 1.0 and -1.0 <= residuals["lag1_autocorrelation"] <= 1.0
    assert out["verdict"]["status"] in ("trustworthy", "poorly excited", "model inadequate", "refused")
    assert out["verdict"]["reason"]


def test_rules_refuse_negative_time_and_flag_intervals_through_zero():
    residuals = {"whiteness_p": 0.5, "lag1_autocorrelation": 0.1, "rms_deg": 0.2, "horizon_s": 10.0}
    verdict, _ = judge("nomoto1", {"K": -0.02, "T": -3.0}, {"K": [-0.03, -0.01], "T": [-9.0, 3.0]},
                       residuals, 95.0, [])
    assert verdict["status"] == "refused" and "T = -3" in verdict["reason"]
    verdict, warnings = judge("nomoto1", {"K": -0.02, "T": 6.8}, {"K": [-0.03, -0.01], "T": [-2.7, 16.3]},
                              residuals, 95.0, [])
    assert verdict["status"] == "poorly excited" and "non-positive" in verdict["reason"]
    verdict, _ = judge("nomoto1", {"K": -0.02, "T": 15.0}, {"K": [-0.03, 0.001], "T": [12.0, 18.0]},
                       residuals, 95.0, [])
    assert verdict["status"] == "poorly excited" and "zero" in verdict["reason"]


def test_rules_call_coloured_residuals_or_a_low_fit_inadequate():
    good = {"K": [-0.021, -0.019], "T": [14.0, 16.0]}
    params = {"K": -0.02, "T": 15.0}
    coloured = {"whiteness_p": 1e-6, "lag1_autocorrelation": 0.8, "rms_deg": 0.5, "horizon_s": 10.0}
    verdict, _ = judge("nomoto1", params, good, coloured, 95.0, [])
    assert verdict["status"] == "model inadequate" and "not white" in verdict["reason"]
    white = {"whiteness_p": 0.4, "lag1_autocorrelation": 0.05, "rms_deg": 0.5, "horizon_s": 10.0}
    verdict, _ = judge("nomoto1", params, good, white, 95.0, [], validation_fits=[70.0])
    assert verdict["status"] == "model inadequate" and "validation" in verdict["reason"]
    verdict, _ = judge("nomoto1", params, good, white, 95.0, [], validation_fits=[93.0])
    assert verdict["status"] == "trustworthy"
