"""The truth row's figures are the truth's own (issue 22 part 5): its cross-track error is the true
position's from the active leg, not the estimate's copied from /guidance, in the report and in the
batch table."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil.batch.results import table_rows
from hil.config.mission import load_mission
from hil.report.run_report import load_run, quality_indices, summarize
from hil.run.lockstep import run_lockstep


@pytest.fixture(scope="module")
def outage_run(tmp_path_factory):
    """200 s of silm-3leg with the DGPS silent from 40 s to 160 s: the estimate dead-reckons and
    drifts off the true position, so its cross-track error is not the truth's."""
    mission = load_mission()
    dgps = dataclasses.replace(mission.sim.dgps, outages=((40.0, 160.0),))
    mission = dataclasses.replace(mission, sim=dataclasses.replace(mission.sim, dgps=dgps))
    log = tmp_path_factory.mktemp("truth") / "outage.mcap"
    run_lockstep(mission, log, duration_s=200.0)
    return load_run(log)


def test_the_truth_row_has_the_true_cross_track_error(outage_run):
    run = outage_run
    estimate, truth = quality_indices(run), quality_indices(run, "/sim/truth")
    guidance, true = run.signals["/guidance"], run.signals["/sim/truth"]
    assert np.all(guidance["leg"] == 0)  # 200 s at 0.8 m/s: still on the first leg, course north
    at = np.clip(np.searchsorted(true["t_s"], guidance["t_s"] - 1e-6), 0, true["t_s"].size - 1)
    # the first leg runs north from (0, 0): e_y is the true east coordinate (frames.py, + starboard)
    assert truth["e_yE"] == pytest.approx(float(np.mean(np.abs(true["y_m"][at]))), rel=1e-9)
    assert estimate["e_yE"] == pytest.approx(float(np.mean(np.abs(guidance["cross_track_m"]))))
    assert not math.isclose(truth["e_yE"], estimate["e_yE"], rel_tol=0.05), (truth, estimate)


def test_report_and_batch_table_carry_the_truths_own_figure(outage_run):
    summary = summarize(outage_run)
    assert summary["indices_truth"]["e_yE"] != summary["indices"]["e_yE"]
    case = dict(summary, case=0, axes={}, seed=1, error=None, alarms=0, wall_seconds=1.0)
    row = table_rows([case], [])[0]
    assert row["truth_e_yE"] == summary["indices_truth"]["e_yE"]
    assert row["e_yE"] == summary["indices"]["e_yE"]
