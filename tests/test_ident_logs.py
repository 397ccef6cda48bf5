"""Identification straight from the gateway's own logs of the bundled mission's simulator: the
gyro's HDT and THS of one sample are taken once, the yaw rate starts with the first ROT, and
--window auto finds the zig-zag (whose median rudder is ±A, not midships)."""
from __future__ import annotations

import numpy as np
import pytest

from hil.config.mission import load_mission
from hil.core.trials import TrialSettings, trial_mission
from hil.ident.nomoto import identify_record
from hil.ident.sources import find_manoeuvre_windows, read_record
from hil.run.lockstep import run_lockstep


@pytest.fixture(scope="module")
def zigzag_log(tmp_path_factory):
    settings = TrialSettings(kind="zigzag", amplitude_deg=10.0, approach_speed_m_s=0.5,
                             approach_s=60.0, duration_s=300.0)
    mission = trial_mission(load_mission(), settings)  # silm-3leg's gyro sends HDT as well as THS
    assert mission.sim.gyro.hdt_every > 0
    return run_lockstep(mission, tmp_path_factory.mktemp("z") / "zigzag.mcap").log_path


def test_heading_record_has_one_sample_per_gyro_instant(zigzag_log):
    record = read_record(zigzag_log)
    assert np.all(np.diff(record.t_s) > 0)
    assert np.median(np.diff(record.t_s)) == pytest.approx(0.1, abs=1e-6)
    assert record.r_deg_s is not None and np.all(np.isfinite(record.r_deg_s))


def test_auto_window_covers_the_zigzag_and_identifies(zigzag_log):
    record = read_record(zigzag_log)
    windows = find_manoeuvre_windows(record)
    assert len(windows) == 1
    t0, tk = windows[0]
    assert t0 <= 60.0 + 1.0 and tk >= record.t_s[-1] - 1.0
    result = identify_record(record.t_s, record.delta_deg, record.psi_deg, windows_s=windows,
                             order=1, output="psi")
    # Blue Lady at 0.5 m/s, 10/10: |K| and T below the linear 0.0235 1/s, 44 s (amplitude effect)
    assert -0.0235 < result.K < -0.012 and 15.0 < result.T < 44.0
