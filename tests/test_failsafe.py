"""Failsafes in lockstep with the receivers' own outage reports (quality-0 GGA, THS mode V): the
alarm matrix (hil/core/alarms.py) hears them at once; see tests/test_fault_matrix.py for the faults."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hil.config.mission import load_mission
from hil.report.run_report import load_run
from hil.run.lockstep import run_lockstep


def sail_with(tmp_path, **sim_changes):
    mission = load_mission()
    mission = dataclasses.replace(mission, sim=dataclasses.replace(mission.sim, **sim_changes))
    return load_run(run_lockstep(mission, tmp_path / "f.mcap", duration_s=150.0).log_path), mission


def event_times(run, name):
    return [t for t, event_name, _ in run.events if event_name == name]


def test_dgps_outage_dead_reckons_then_holds_heading_then_recovers(tmp_path):
    mission = load_mission()
    run, mission = sail_with(tmp_path, dgps=dataclasses.replace(mission.sim.dgps, outages=((40.0, 110.0),)))
    settings = mission.failsafe
    raised, = event_times(run, "alarm.position.no_fix")
    lost, = event_times(run, "failsafe.dead_reckoning")
    hold, = event_times(run, "failsafe.hold_heading")
    cleared, = event_times(run, "failsafe.normal")
    # the receiver's first quality-0 GGA (sampled at 40 s, 0.1 s latency) raises the alarm at once
    assert raised == lost == pytest.approx(40.1, abs=0.05)
    assert hold - lost == pytest.approx(settings.dead_reckoning_max_s, abs=0.2)
    assert cleared == pytest.approx(110.0, abs=0.8)
    assert any("no fix" in text for _, name, text in run.events if name == "dgps.rejected")
    # while holding heading the rudder keeps the boat straight: heading stays within a few degrees
    estimate = run.topic("/estimate")
    holding = (estimate["t_s"] > hold + 5) & (estimate["t_s"] < cleared)
    assert np.ptp(estimate["psi_deg"][holding]) < 3.0
    # dead reckoning kept the position estimate close to the truth through the outage
    truth = run.topic("/sim/truth")
    at = np.searchsorted(truth["t_s"], estimate["t_s"][holding] - 1e-6)
    drift = np.hypot(estimate["x_m"][holding] - truth["x_m"][at], estimate["y_m"][holding] - truth["y_m"][at])
    assert np.max(drift) < 10.0


def test_heading_loss_puts_rudder_midships_and_propeller_slow(tmp_path):
    mission = load_mission()
    run, mission = sail_with(tmp_path, gyro=dataclasses.replace(mission.sim.gyro, outages=((50.0, 80.0),)))
    invalid, = event_times(run, "alarm.heading.invalid")
    lost, = event_times(run, "failsafe.midships")
    # the gyro's first THS with mode V (sampled at 50 s, 0.02 s latency) raises the alarm at once
    assert invalid == pytest.approx(50.02, abs=1e-6) and lost == pytest.approx(50.1, abs=1e-6)
    cleared, = event_times(run, "failsafe.normal")
    assert cleared == pytest.approx(80.0, abs=0.3)
    control = run.topic("/control")
    during = (control["t_s"] > lost + 0.05) & (control["t_s"] < cleared - 0.05)
    assert during.sum() > 200
    # from the alarm's tick the rudder command goes to midships at the steering gear's rate
    rate = mission.failsafe.steering_rate_deg_s
    before = control["rudder_cmd_deg"][control["t_s"] < lost][-1]
    at_zero = lost + abs(before) / rate + 0.1
    assert np.all(control["rudder_cmd_deg"][during & (control["t_s"] >= at_zero)] == 0.0)
    assert np.all(np.abs(np.diff(control["rudder_cmd_deg"][during])) <= rate * 0.1 + 1e-9)
    slow = 292.0 * mission.failsafe.slow_speed_m_s + 84.8  # f(u) of eq. 47
    assert np.allclose(control["propeller_cmd"][during], slow)
    assert np.any(control["rudder_cmd_deg"][control["t_s"] > cleared + 1] != 0.0)
