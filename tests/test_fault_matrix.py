"""The fault matrix: the default mission sailed in lockstep through each fault of hil/config/faults.py,
injected on the wires (hil/run/faults.py); each test asserts its alarm's delay and the safe state
reached, and prints the measured delay (the README's table is these lines)."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from hil.config.faults import Fault, FaultPlan
from hil.config.mission import load_mission
from hil.log.mcaplog import read_messages
from hil.report.run_report import load_run
from hil.run.faults import FaultInjector
from hil.run.lockstep import run_lockstep
from sim.actuators import SPEED_MAP_OFFSET, SPEED_MAP_SLOPE

TICK_S = 0.1
MISSION = load_mission()
SETTINGS = MISSION.failsafe


def sail(tmp_path, *faults: Fault, after_s: float = 20.0, mission=MISSION):
    end_s = max(f.start_s + f.duration_s for f in faults) + after_s
    injector = FaultInjector(FaultPlan(faults), mission.frame)
    result = run_lockstep(mission, tmp_path / "fault.mcap", duration_s=end_s,
                          sentence_filter=injector.sentence_filter, actuator_wire=injector.wire())
    return load_run(result.log_path), injector, result


def first(run, name: str, after_s: float = 0.0) -> float:
    times = [t for t, event_name, _ in run.events if event_name == name and t >= after_s]
    assert times, f"no {name} event; events: {[e for e in run.events if 'rejected' not in e[1]]}"
    return times[0]


def last_before(run, topic: str, t_s: float) -> float:
    """Run time of the last message on topic before t_s (the first /control is at run time 0)."""
    t0_ns = next(t for _, t, _ in read_messages(run.path, ["/control"]))
    times = np.array([(t - t0_ns) * 1e-9 for _, t, _ in read_messages(run.path, [topic])])
    return float(times[times < t_s - 1e-9][-1])


def failsafe_names(run) -> list[str]:
    return [name for _, name, _ in run.events if name.startswith("failsafe.")]


def report(fault: str, alarm: str, delay_s: float, since: str, bound_s: float) -> None:
    print(f"\nfault matrix | {fault} | {alarm} | {delay_s:.2f} s after {since} | bound {bound_s:.2f} s")


def control_between(run, t0: float, t1: float):
    control = run.topic("/control")
    inside = (control["t_s"] >= t0) & (control["t_s"] < t1)
    return control["t_s"][inside], control["rudder_cmd_deg"][inside], control["propeller_cmd"][inside]


def assert_midships_at_gear_rate(run, alarm_s: float, until_s: float, propeller: float) -> None:
    """From the alarm's tick the rudder command goes to 0 at the steering gear's rate (no step, no
    slower), then stays there, propeller as the action says."""
    rate = SETTINGS.steering_rate_deg_s
    control = run.topic("/control")
    before = float(control["rudder_cmd_deg"][control["t_s"] < alarm_s][-1])
    t, rudder, prop = control_between(run, alarm_s, until_s)
    assert len(t) > 5
    steps = np.abs(np.diff(np.concatenate([[before], rudder])))
    assert np.all(steps <= rate * TICK_S + 1e-9), "the rudder command stepped"
    reach_s = alarm_s + np.ceil(abs(before) / (rate * TICK_S) - 1e-9) * TICK_S
    assert np.all(rudder[t >= reach_s - 1e-9] == 0.0), "not midships when the gear rate allows"
    assert np.allclose(prop, propeller)


SLOW = SPEED_MAP_SLOPE * SETTINGS.slow_speed_m_s + SPEED_MAP_OFFSET


def test_gyro_dropout_heading_alarm_within_half_a_second_then_midships(tmp_path):
    run, injector, _ = sail(tmp_path, Fault("gyro_dropout", 60.0, 10.0))
    alarm = first(run, "alarm.heading.missing")
    last = last_before(run, "/gyro/heading", 60.0)
    report("gyro_dropout", "heading.missing", alarm - last, "the last heading", 0.5)
    assert 0.0 < alarm - last <= 0.5
    assert first(run, "failsafe.midships") == alarm
    assert_midships_at_gear_rate(run, alarm, 70.0, SLOW)
    back = first(run, "failsafe.normal", 70.0)
    assert back - 70.0 <= 0.2
    assert injector.counts["gyro_dropout"] > 100


def test_gyro_frozen_raises_frozen_heading_while_turning(tmp_path):
    # 500 s: in the turn onto leg 2 (0.3 deg/s), where a frozen heading contradicts the rate of turn
    run, _, _ = sail(tmp_path, Fault("gyro_frozen", 500.0, 10.0), after_s=10.0)
    alarm = first(run, "alarm.heading.frozen")
    report("gyro_frozen", "heading.frozen", alarm - 500.0, "the fault", SETTINGS.frozen_heading_s + 0.1)
    assert SETTINGS.frozen_heading_s - 0.1 <= alarm - 500.0 <= SETTINGS.frozen_heading_s + 0.1
    midships = first(run, "failsafe.midships")
    assert 0.0 <= midships - alarm <= TICK_S
    assert_midships_at_gear_rate(run, midships, 510.0, SLOW)
    # the frozen values did not reach the filter: its heading kept following the truth
    estimate, truth = run.topic("/estimate"), run.topic("/sim/truth")
    at = (estimate["t_s"] > alarm) & (estimate["t_s"] < 510.0)
    k = np.searchsorted(truth["t_s"], estimate["t_s"][at] - 1e-6)
    assert np.max(np.abs(estimate["psi_deg"][at] - truth["psi_deg"][k])) < 3.0
    assert first(run, "alarm.heading.frozen.cleared") == pytest.approx(510.02, abs=0.05)


def test_gyro_offset_is_refused_as_a_jump_then_taken_when_self_consistent(tmp_path):
    """A heading that steps 50 deg cannot be the boat's (hil.core.plausibility): refused, so the
    heading alarm comes as for a missing gyro; once the offset headings agree with each other for
    the gate's count the filter re-initialises on them (a constant offset cannot be told from the
    truth by the gyro alone) and track control resumes."""
    run, _, _ = sail(tmp_path, Fault("gyro_offset", 60.0, 60.0, deg=50.0))
    refused = first(run, "gyro.refused.jump", 60.0)
    assert refused - 60.0 <= 0.1 + 1e-9  # the first offset heading
    alarm = first(run, "alarm.heading.missing", 60.0)
    last = last_before(run, "/gyro/heading", 60.0)
    bound = SETTINGS.heading_timeout_s + TICK_S
    report("gyro_offset 50 deg", "heading.missing", alarm - last, "the last heading used", bound)
    assert SETTINGS.heading_timeout_s < alarm - last <= bound + 1e-9
    assert first(run, "gyro.reinitialised", 60.0) < 62.0
    assert first(run, "alarm.heading.missing.cleared", 60.0) < 62.0


def test_dgps_dropout_dead_reckons(tmp_path):
    run, _, _ = sail(tmp_path, Fault("dgps_dropout", 60.0, 20.0))
    alarm = first(run, "alarm.position.no_fix")
    last = last_before(run, "/dgps/fix", 60.0)
    bound = SETTINGS.dgps_timeout_s + TICK_S
    report("dgps_dropout", "position.no_fix", alarm - last, "the last fix", bound)
    assert SETTINGS.dgps_timeout_s < alarm - last <= bound + 1e-9
    assert first(run, "failsafe.dead_reckoning") == alarm
    # dead reckoning: still steering the route on the prediction, no position drift beyond 5 m
    estimate, truth = run.topic("/estimate"), run.topic("/sim/truth")
    at = (estimate["t_s"] > alarm) & (estimate["t_s"] < 80.0)
    k = np.searchsorted(truth["t_s"], estimate["t_s"][at] - 1e-6)
    assert np.max(np.hypot(estimate["x_m"][at] - truth["x_m"][k],
                           estimate["y_m"][at] - truth["y_m"][k])) < 5.0
    assert first(run, "failsafe.normal", 80.0) - 80.0 <= 1.5


def test_dgps_quality_gps_raises_degraded_and_dead_reckons(tmp_path):
    run, _, _ = sail(tmp_path, Fault("dgps_quality", 60.0, 20.0, quality=1))
    alarm = first(run, "alarm.position.degraded")
    report("dgps_quality 1 (GPS)", "position.degraded", alarm - 60.0, "the fault", 0.6)
    assert alarm - 60.0 <= 0.6  # the first GPS-quality fix (2 Hz, 0.1 s latency)
    assert first(run, "failsafe.dead_reckoning") - alarm <= TICK_S
    assert "alarm.position.no_fix" not in [n for _, n, _ in run.events]  # fixes came, degraded
    assert first(run, "alarm.position.degraded.cleared") - 80.0 <= 1.5


def test_dgps_jump_is_refused_then_taken_and_raises_cross_track(tmp_path):
    """A 25 m step in the fixes (beyond the 2 Hz innovation gate, hil.core.plausibility, and the
    bundled mission's 18 m off-track limit): refused,
    the position.refused alarm dead-reckons; once the shifted fixes agree with each other for the
    gate's count the filter re-initialises on them, and the boat now off its track in the
    estimate's eyes raises the cross-track alarm."""
    run, _, _ = sail(tmp_path, Fault("dgps_jump", 60.0, 30.0, east_m=25.0))
    assert first(run, "dgps.refused.jump", 60.0) - 60.0 <= 0.6  # the first shifted fix
    refused = first(run, "alarm.position.refused", 60.0)
    report("dgps_jump 25 m east", "position.refused", refused - 60.0, "the fault", 1.2)
    assert refused - 60.0 <= 1.2  # two fixes in a row refused (2 Hz)
    assert first(run, "failsafe.dead_reckoning", 60.0) - refused <= TICK_S
    reinitialised = first(run, "dgps.reinitialised", 60.0)
    assert reinitialised - 60.0 <= 6.0  # ten self-consistent fixes at 2 Hz
    alarm = first(run, "alarm.track.cross_track", reinitialised)
    # the estimate jumped 25 m off the track: the limit is passed at once, and the error does not
    # close until the boat has turned towards the track (about 4 s at 11.4 deg/s of rudder)
    bound = SETTINGS.cross_track_s + 6.0
    report("dgps_jump 25 m east", "track.cross_track", alarm - reinitialised,
           "the re-initialisation", bound)
    assert SETTINGS.cross_track_s <= alarm - reinitialised <= bound
    assert "failsafe.midships" not in failsafe_names(run)


def test_actuator_link_down_stops(tmp_path):
    run, injector, _ = sail(tmp_path, Fault("actuator_link_down", 60.0, 5.0))
    alarm = first(run, "alarm.actuator.link_lost")
    last = last_before(run, "/actuators/state", 60.0)
    bound = SETTINGS.actuator_timeout_s + TICK_S
    report("actuator_link_down", "actuator.link_lost", alarm - last, "the last feedback", bound)
    assert SETTINGS.actuator_timeout_s < alarm - last <= bound + 1e-9
    assert first(run, "failsafe.stop") == alarm
    assert_midships_at_gear_rate(run, alarm, 65.0, 0.0)
    # the plant itself (the vehicle's watchdog) went to midships and stop: the boat slows down
    truth = run.topic("/sim/truth")
    u = truth["u_m_s"]
    assert u[np.searchsorted(truth["t_s"], 65.0)] < u[np.searchsorted(truth["t_s"], 60.0)] - 0.03
    assert first(run, "failsafe.normal", 65.0) - 65.0 <= 0.2


def test_rudder_stuck_raises_not_following_and_stops(tmp_path):
    run, _, _ = sail(tmp_path, Fault("rudder_stuck", 60.0, 10.0, deg=10.0))
    alarm = first(run, "alarm.actuator.not_following")
    # the rudder needs (tolerance + its offset) / rate to be out of tolerance, then the mismatch time
    bound = SETTINGS.rudder_mismatch_s + 1.0
    report("rudder_stuck 10 deg", "actuator.not_following", alarm - 60.0, "the fault", bound)
    assert SETTINGS.rudder_mismatch_s <= alarm - 60.0 <= bound
    assert first(run, "failsafe.stop") == alarm
    assert_midships_at_gear_rate(run, alarm, 70.0, 0.0)
    assert first(run, "alarm.actuator.not_following.cleared") > 70.0


def test_latency_spike_raises_heading_missing(tmp_path):
    run, _, _ = sail(tmp_path, Fault("latency_spike", 60.0, 5.0, s=1.0))
    alarm = first(run, "alarm.heading.missing")
    last = last_before(run, "/gyro/heading", alarm)
    report("latency_spike 1 s", "heading.missing", alarm - last, "the last heading", 0.5)
    assert alarm - last <= 0.5
    assert first(run, "failsafe.midships") == alarm


def test_noise_burst_is_refused_byte_by_byte_and_raises_heading_missing(tmp_path):
    run, _, result = sail(tmp_path, Fault("noise_burst", 60.0, 5.0, byte_error_rate=0.2))
    alarm = first(run, "alarm.heading.missing")
    last = last_before(run, "/gyro/heading", alarm)
    report("noise_burst 0.2/byte", "heading.missing", alarm - last, "the last heading", 0.5)
    assert alarm - last <= 0.5
    assert sum(result.rejected.values()) > 100  # counted and logged, never a crash
    assert first(run, "failsafe.midships") == alarm


def test_dgps_and_gyro_dropouts_overlapping_raise_both_and_the_worse_action_wins(tmp_path):
    run, _, _ = sail(tmp_path, Fault("dgps_dropout", 55.0, 20.0), Fault("gyro_dropout", 60.0, 10.0))
    position, heading = first(run, "alarm.position.no_fix"), first(run, "alarm.heading.missing")
    assert position < 60.0 < heading < 60.5
    sequence = failsafe_names(run)
    assert sequence == ["failsafe.dead_reckoning", "failsafe.midships", "failsafe.dead_reckoning",
                        "failsafe.normal"], sequence
    assert first(run, "alarm.heading.missing.cleared") < first(run, "alarm.position.no_fix.cleared")


def test_acknowledgement_required_holds_the_action_until_given(tmp_path):
    mission = dataclasses.replace(MISSION, failsafe=dataclasses.replace(SETTINGS, acknowledge=True))
    run, _, _ = sail(tmp_path, Fault("gyro_dropout", 60.0, 5.0), mission=mission)
    assert failsafe_names(run) == ["failsafe.midships", "failsafe.awaiting_ack"]
    _, rudder, _ = control_between(run, 66.0, 85.0)
    assert np.all(rudder == 0.0)  # nobody acknowledged in lockstep: still midships


def test_hil_sim_faults_json_reports_both_alarms(tmp_path):
    faults = tmp_path / "f.toml"
    faults.write_text('[[fault]]\nkind = "gyro_dropout"\nstart_s = 30.0\nduration_s = 5.0\n\n'
                      '[[fault]]\nkind = "dgps_dropout"\nstart_s = 28.0\nduration_s = 10.0\n')
    out = subprocess.run([sys.executable, "-m", "hil.cli", "sim", "--faults", str(faults), "--json",
                          "--duration", "45", "--no-plots", "--log", str(tmp_path / "s.mcap")],
                         capture_output=True, text=True, check=True)
    summary = json.loads(out.stdout)
    names = [a["name"] for a in summary["alarms"]]
    assert "alarm.heading.missing" in names and "alarm.position.no_fix" in names
    assert summary["faults"] == ["gyro_dropout from 30 s for 5 s", "dgps_dropout from 28 s for 10 s"]
    run = load_run(tmp_path / "s.mcap")
    heading_alarm = first(run, "alarm.heading.missing")
    assert heading_alarm - last_before(run, "/gyro/heading", 30.0) <= 0.5
    assert_midships_at_gear_rate(run, heading_alarm, 35.0, SLOW)


def test_a_bad_fault_file_is_one_line_and_status_2(tmp_path):
    faults = tmp_path / "bad.toml"
    faults.write_text('[[fault]]\nkind = "rudder_stuck"\nstart_s = 1.0\nduration_s = 2.0\ndeg = 40.0\n')
    out = subprocess.run([sys.executable, "-m", "hil.cli", "sim", "--faults", str(faults)],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        f"hil: error: {faults}: fault[0].deg: must be <= 35.0, got 40.0"]
    faults.write_text('[[fault]]\nkind = "gyro_dropout"\nstart_s = 1.0\nduration_s = 2.0\ndeg = 4.0\n')
    out = subprocess.run([sys.executable, "-m", "hil.cli", "sim", "--faults", str(faults)],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "fault[0].deg: not a field of gyro_dropout" in out.stderr
