"""Standard manoeuvres (hil/core/trials.py) and their reports (hil/report/trial_report.py): the rudder
laws on a synthetic heading, then zig-zag and turning circle sailed in lockstep by the simulated Blue Lady."""
from __future__ import annotations

import math
from dataclasses import replace as dataclasses_replace

import numpy as np
import pytest

from hil.config.mission import bundled_mission_path, load_mission
from hil.core.estimator import Estimate
from hil.core.trials import TrialSettings, make_manoeuvre
from hil.report.run_report import load_run
from hil.report.trial_report import (
    first_crossing_s,
    fit_circle,
    format_trial_report,
    overshoot_limits_deg,
    trial_report,
    zigzag_overshoots,
)

DT_S = 0.1


def sail_nomoto(settings: TrialSettings, K: float = -0.0235, T: float = 44.0, psi0_deg: float = 0.0,
                seconds: float = 2000.0, bias_deg: float = 0.0):
    """Drive the manoeuvre with a first-order Nomoto boat (T r' + r = K δ, δ positive to port, so
    K < 0 as in our frame): (t, ψ, rudder, events) until it finishes."""
    manoeuvre = make_manoeuvre(settings)
    psi, r = psi0_deg, 0.0
    times, headings, rudders, events = [], [], [], []
    for k in range(int(seconds / DT_S)):
        t = k * DT_S
        out = manoeuvre.update(t, Estimate(0.0, 0.0, ((psi + 180.0) % 360.0) - 180.0, 0.5, 0.0, r))
        if out.event:
            events.append((t, out.event))
        if out.finished:
            return np.array(times), np.array(headings), np.array(rudders), events
        times.append(t)
        headings.append(psi)
        rudders.append(out.rudder_cmd_deg)
        r += DT_S * (K * (out.rudder_cmd_deg - bias_deg) - r) / T
        psi += DT_S * r
    raise AssertionError("the manoeuvre never finished")


def test_zigzag_reverses_at_the_switch_heading_and_ends_after_the_last_overshoot():
    settings = TrialSettings(kind="zigzag", amplitude_deg=10.0, approach_s=20.0, reversals=2)
    t, psi, rudder, events = sail_nomoto(settings)
    assert np.all(rudder[t < 20.0] == 0.0)  # approach: midships
    assert rudder[np.searchsorted(t, 20.0)] == -10.0  # execute: starboard is negative δ (frames.py)
    flips = np.flatnonzero(np.diff(rudder[t >= 20.0]) != 0) + np.searchsorted(t, 20.0) + 1
    assert len(flips) == 2
    # reversed when the heading change reached ±10 deg (within one tick of turning)
    assert psi[flips[0]] == pytest.approx(10.0, abs=0.05)
    assert psi[flips[1]] == pytest.approx(-10.0, abs=0.05)
    # the run ends once the heading has turned back after the second overshoot
    assert psi[-1] > psi.min() and psi.min() < -10.0
    assert events[0][1].startswith("trial zigzag 10/10 deg")
    assert [e for _, e in events if e.startswith("reversal")][1].startswith("reversal 2")


def test_zigzag_to_port_across_north_and_a_20_20():
    # base course 179 deg: the heading crosses ±180, the heading change must not jump by 360
    settings = TrialSettings(kind="zigzag", amplitude_deg=20.0, approach_s=0.0, reversals=1,
                             first_to_starboard=False)
    t, psi, rudder, _ = sail_nomoto(settings, psi0_deg=179.0)
    assert rudder[1] == 20.0  # to port: positive δ, the heading decreases
    flip = int(np.flatnonzero(np.diff(rudder) != 0)[-1]) + 1
    assert psi[flip] == pytest.approx(179.0 - 20.0, abs=0.1)
    settings = TrialSettings(kind="zigzag", amplitude_deg=10.0, approach_s=0.0, reversals=1)
    t, psi, rudder, _ = sail_nomoto(settings, psi0_deg=175.0)
    flip = int(np.flatnonzero(np.diff(rudder) != 0)[-1]) + 1
    assert psi[flip] == pytest.approx(185.0, abs=0.05)  # crossed +180 on the way


def test_switch_heading_other_than_the_amplitude():
    settings = TrialSettings(kind="zigzag", amplitude_deg=10.0, switch_heading_deg=5.0,
                             approach_s=0.0, reversals=1)
    _, psi, rudder, events = sail_nomoto(settings)
    flip = int(np.flatnonzero(np.diff(rudder) != 0)[-1]) + 1
    assert psi[flip] == pytest.approx(5.0, abs=0.05)
    assert events[0][1].startswith("trial zigzag 10/5 deg")


def test_step_holds_the_rudder_and_turn_ends_at_its_heading_change():
    t, psi, rudder, _ = sail_nomoto(TrialSettings(kind="step", amplitude_deg=5.0, approach_s=10.0,
                                                  duration_s=300.0))
    assert set(rudder[t >= 10.0]) == {-5.0}
    assert t[-1] == pytest.approx(10.0 + 300.0 - DT_S, abs=1e-9)
    t, psi, rudder, _ = sail_nomoto(TrialSettings(kind="turn", amplitude_deg=35.0, approach_s=0.0,
                                                  duration_s=5000.0, turn_heading_change_deg=400.0),
                                    seconds=6000.0)
    assert psi[-1] == pytest.approx(400.0, abs=0.2)  # unwrapped through ±180 twice


def test_settings_problems_name_the_field():
    assert TrialSettings().problems() == []
    problems = TrialSettings(kind="spin", amplitude_deg=40.0, duration_s=-1.0).problems()
    assert [p.split(":")[0] for p in problems] == ["kind", "amplitude_deg", "duration_s"]
    assert TrialSettings(approach_speed_m_s=math.nan).problems()[0].startswith("approach_speed_m_s")


def test_bundled_trial_mission_loads():
    mission = load_mission(bundled_mission_path("silm-trial"))
    assert mission.trial == TrialSettings(kind="zigzag", amplitude_deg=10.0, approach_speed_m_s=0.5,
                                          approach_s=30.0, duration_s=600.0)
    assert mission.sim.initial.u_m_s == 0.5


# -- report pieces on exact geometry -----------------------------------------------------------
def test_circle_fit_and_crossings_are_exact():
    angle = np.linspace(0.3, 2.5, 50)
    cx, cy, radius = fit_circle(12.0 + 75.0 * np.cos(angle), -4.0 + 75.0 * np.sin(angle))
    assert (cx, cy, radius) == pytest.approx((12.0, -4.0, 75.0), abs=1e-9)
    t = np.arange(10.0)
    assert first_crossing_s(t, 2.0 * t, 5.0) == pytest.approx(2.5)
    assert first_crossing_s(t, 2.0 * t, 50.0) is None


def test_overshoots_of_a_synthetic_zigzag():
    t = np.linspace(0.0, 300.0, 3001)
    change = 14.0 * np.sin(2 * np.pi * t / 200.0)  # peaks +14 at 50 s, -14 at 150 s
    reversals = [float(first_crossing_s(t, change, 10.0)), 120.0]
    shots = zigzag_overshoots(t, change, reversals, 10.0, end_s=300.0)
    assert shots == pytest.approx([4.0, 4.0], abs=1e-3)
    # a trial cut before the second peak does not report a second overshoot
    assert zigzag_overshoots(t, change, reversals, 10.0, end_s=140.0) == pytest.approx([4.0], abs=1e-3)


def test_imo_overshoot_bands():
    # MSC.137(76) 5.2.3: 10/10 first <= 10, 5 + L/2V, 20 deg; second <= 25, 17.5 + 0.75 L/V, 40 deg
    assert overshoot_limits_deg(8.0, 10.0) == (10.0, 25.0)
    assert overshoot_limits_deg(20.0, 10.0) == (15.0, 32.5)
    assert overshoot_limits_deg(135.0, 10.0) == (20.0, 40.0)
    assert overshoot_limits_deg(135.0, 20.0) == (25.0, None)
    assert overshoot_limits_deg(135.0, 5.0) == (None, None)


# -- sailed in lockstep ------------------------------------------------------------------------
def sail(tmp_path, settings: TrialSettings):
    from hil.cli.ident import run_trial
    mission = load_mission(bundled_mission_path("silm-trial"))
    return run_trial(mission, settings, tmp_path / f"{settings.kind}.mcap")


def test_zigzag_10_10_in_lockstep(tmp_path):
    result, report = sail(tmp_path, TrialSettings(kind="zigzag", amplitude_deg=10.0, reversals=2))
    assert result.finished
    z = report["zigzag"]
    assert len(z["reversal_s"]) == 2 and len(z["overshoots_deg"]) == 2
    # a straight-line-stable tanker model: small positive overshoots, about 1 deg at 10/10 (simulated)
    assert 0.2 < z["first_overshoot_deg"] < 5.0 and 0.2 < z["second_overshoot_deg"] < 5.0
    # initial turning at 10 deg rudder is the time to the first reversal; distance = speed × time
    turning = report["initial_turning"]
    assert turning["time_s"] == pytest.approx(z["reversal_s"][0] - report["execute_s"], abs=0.2)
    assert turning["distance_m"] == pytest.approx(0.5 * turning["time_s"], rel=0.02)
    assert report["L_over_V_s"] == pytest.approx(13.78 / 0.5, rel=0.01)
    assert report["L_over_V_full_scale_s"] == pytest.approx(13.78 / 0.5 * math.sqrt(24.0), rel=0.01)
    limits = {c["name"]: c["limit"] for c in report["criteria"]}
    assert limits["10/10 zig-zag: first overshoot"] == 20.0  # full-scale L/V = 135 s >= 30 s
    assert limits["10/10 zig-zag: second overshoot"] == 40.0
    text = format_trial_report(report)
    assert "overshoots" in text and "MSC.137(76)" in text
    # on the boat there is no /sim/truth: the report uses what the gateway estimated, and finds the
    # trial's kind in its first event
    run = load_run(result.log_path)
    del run.signals["/sim/truth"]
    estimated = trial_report(run)
    assert estimated["track"] == "/estimate" and estimated["kind"] == "zigzag"
    assert estimated["zigzag"]["overshoots_deg"] == pytest.approx(z["overshoots_deg"], abs=0.3)
    assert estimated["initial_turning"]["distance_m"] == pytest.approx(turning["distance_m"], rel=0.05)


def test_turning_circle_in_lockstep(tmp_path):
    settings = TrialSettings(kind="turn", amplitude_deg=35.0, approach_speed_m_s=0.8, approach_s=20.0,
                             duration_s=2000.0, turn_heading_change_deg=450.0)
    result, report = sail(tmp_path, settings)
    assert result.finished
    turn = report["turn"]
    radius = turn["steady_radius_m"]
    # the steady circle agrees with the kinematics: R = U / r
    assert radius == pytest.approx(turn["steady_speed_m_s"] / math.radians(turn["steady_yaw_rate_deg_s"]),
                                   rel=0.02)
    # the tactical diameter is the steady circle's diameter plus the small outward drift of the
    # entry transient
    assert turn["tactical_diameter_m"] == pytest.approx(2.0 * radius, rel=0.05)
    assert 0.0 < turn["transfer_m"] < turn["advance_m"] < turn["tactical_diameter_m"]
    assert report["max_heading_change_deg"] == pytest.approx(450.0, abs=1.0)
    for c in report["criteria"]:
        if c["limit"] is not None and c["value"] is not None:
            assert c["passed"] == (c["value"] <= c["limit"])
    assert {c["name"]: c["limit"] for c in report["criteria"]}["turning: tactical diameter"] == 5.0


# -- the zig-zag's reversal check and the weather warning (issue 21, part 7) ----------------------
def test_reversal_check_passes_a_zigzag_and_fails_one_that_never_reverses():
    from hil.core.trials import check_zigzag_reversals

    settings = TrialSettings(kind="zigzag", amplitude_deg=10.0, approach_s=20.0, reversals=3)
    t, psi, rudder, _ = sail_nomoto(settings)
    check = check_zigzag_reversals(t, rudder, psi, 10.0, end_by_time=False)
    assert check.passed and check.failed_switch is None and len(check.switches) == 3
    assert all(s["heading_change_deg"] >= 9.9 for s in check.switches)
    # the trial ends as the last overshoot turns back 0.5 deg: the earlier switches show the turn
    assert all(s["turned"] for s in check.switches[:-1])
    # a steady yaw moment the rudder cannot beat (a rudder bias of 12 deg against a 10 deg
    # amplitude): against the first rudder the heading never reaches the switch, and the check
    # fails before switch 1; with the first rudder the switch comes, but the heading never turns
    timed = dataclasses_replace(settings, duration_s=600.0, reversals=0)
    t, psi, rudder, _ = sail_nomoto(timed, bias_deg=-12.0)
    check = check_zigzag_reversals(t, rudder, psi, 10.0)
    assert not check.passed and check.failed_switch == 0 and "never reversed" in check.reason
    assert check.to_json_dict()["failed_switch"] == 0
    t, psi, rudder, _ = sail_nomoto(timed, bias_deg=12.0)
    check = check_zigzag_reversals(t, rudder, psi, 10.0)
    assert not check.passed and check.failed_switch == 1 and "did not turn" in check.reason


def test_reversal_check_fails_a_switch_the_heading_did_not_turn_at():
    from hil.core.trials import check_zigzag_reversals

    t = np.arange(0.0, 400.0, 0.1)
    rudder = np.where(t < 100.0, -10.0, 10.0)  # one switch at 100 s
    psi = np.where(t < 100.0, 0.1 * t, 10.0 + 0.02 * (t - 100.0))  # still turning away at the end
    check = check_zigzag_reversals(t, rudder, psi, 10.0)
    assert not check.passed and check.failed_switch == 1
    assert "switch 1 at t = 100.0 s did not turn" in check.reason
    # the same record cut 20 s after the switch is not judged on it (the trial's time ran out)
    short = t < 120.0
    assert check_zigzag_reversals(t[short], rudder[short], psi[short], 10.0).passed


def test_weather_warning_at_the_lake_speeds():
    from hil.report.trial_weather import trial_weather_warning

    lake = load_mission(bundled_mission_path("silm-lake"))
    slow = TrialSettings(kind="zigzag", amplitude_deg=20.0, approach_speed_m_s=0.5)
    needed, warning = trial_weather_warning(lake, slow)
    assert needed > 15.0 and "may not reverse" in warning  # measured: 17.7 deg; no zig-zag reversed
    needed, warning = trial_weather_warning(lake, TrialSettings(kind="zigzag", amplitude_deg=20.0,
                                                                approach_speed_m_s=1.0))
    assert needed < 6.0 and warning is None  # 4.4 deg: the lake trial of docs/commands.md
    calm = load_mission(bundled_mission_path("silm-trial"))
    assert trial_weather_warning(calm, slow) == (pytest.approx(0.0, abs=1e-6), None)


def test_reversal_check_does_not_judge_a_record_cut_before_the_first_switch_was_due():
    """Ended by its duration while the heading was still turning towards the first switch: not a
    failed trial (that is a stall, above) but one not judged, with the reason."""
    from hil.core.trials import check_zigzag_reversals

    settings = TrialSettings(kind="zigzag", amplitude_deg=10.0, approach_s=20.0, reversals=3)
    t, psi, rudder, _ = sail_nomoto(settings)
    first_switch = int(np.flatnonzero(np.diff(np.sign(rudder[np.abs(rudder) > 1.0])) != 0)[0])
    execute = int(np.flatnonzero(np.abs(rudder) > 1.0)[0])
    cut = execute + max(first_switch // 2, 1)   # halfway to the first switch, the heading turning
    check = check_zigzag_reversals(t[:cut], rudder[:cut], psi[:cut], 10.0)
    assert check.passed is None and check.failed_switch is None
    assert check.reason.startswith("not judged") and "still turning" in check.reason
    assert check.to_json_dict()["passed"] is None
