"""Honest intervals (issue 21, part 4): on a first-order ship in a coloured yaw disturbance (OU,
1 deg rudder-equivalent, 20 s correlation), the 95 % HAC intervals of K and T cover the truth, and are
not so wide that they say nothing. The full 30-seed benchmark is tests/bench/bench_ident_coverage.py
(docs/results.md: 100 % and 93 %, ratios 2.3 and 2.7); here a seeded subset of 12 with the same
criteria on the median ratio and coverage >= 11/12 (a 95 % interval misses one seed in 20)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "bench"))
from bench_ident_coverage import coverage  # noqa: E402

from hil.ident import steering  # noqa: E402
from hil.ident.pipeline import Options, identify_steering  # noqa: E402
from ident_disturbed import SHIP_T_S, ou_zigzag  # noqa: E402


@pytest.fixture(scope="module")
def table():
    return coverage(range(12), Options())


@pytest.mark.parametrize("name", ["K", "T"])
def test_intervals_cover_the_truth_under_a_coloured_disturbance(table, name):
    assert table[name]["coverage"] >= 11 / 12
    # wide enough to cover, not so wide as to be useless: an exact interval is 2.9 x the median error
    assert table[name]["ratio"] <= 4.0
    assert table[name]["median_half_width"] < (0.10 if name == "K" else 0.25)


def test_white_noise_intervals_would_not_have_covered():
    """The issue's finding, kept as a test: the intervals of white-noise least squares (no HAC, no
    disturbance) cover far less often on the same records — what the HAC sandwich fixes."""
    covered = []
    for seed in range(12):
        rec = ou_zigzag(seed)
        trial = steering.Trial(rec["t_s"], rec["delta_deg"], rec["psi_deg"], rec["r_deg_s"])
        regression = steering.weak_regression("nomoto1", [trial], disturbance_s=None)
        a, w = regression.matrix, regression.rhs
        alpha = np.linalg.lstsq(a, w, rcond=None)[0]
        residual = a @ alpha - w
        cov = float(residual @ residual) / (len(w) - 2) * np.linalg.inv(a.T @ a)
        se = steering.delta_method("nomoto1", alpha, cov)
        value = steering.physical_from_alpha("nomoto1", alpha)["T"]
        covered.append(abs(value - SHIP_T_S) <= 1.96 * se["T"])
    assert np.mean(covered) < 0.75


def test_bandwidth_spans_the_overlap_and_the_memory():
    rec = ou_zigzag(3)
    trial = steering.Trial(rec["t_s"], rec["delta_deg"], rec["psi_deg"], rec["r_deg_s"])
    regression = steering.weak_regression("nomoto1", [trial])
    estimate = steering.solve(regression)
    assert regression.overlap_rows == 3  # bumps of 60 s every 15 s
    assert estimate.bandwidth_rows >= 1.5 * 2 * regression.overlap_rows
    assert 1.0 <= estimate.dof < len(regression.rhs)


def test_every_result_reports_residual_whiteness():
    rec = ou_zigzag(5)
    trial = steering.Trial(rec["t_s"], rec["delta_deg"], rec["psi_deg"], rec["r_deg_s"])
    out = identify_steering([trial]).to_json_dict()
    residuals = out["residuals"]
    assert -1.0 <= residuals["lag1_autocorrelation"] <= 1.0
    assert 0.0 <= residuals["whiteness_p"] <= 1.0 and residuals["count"] >= 50
    assert out["verdict"]["status"] in ("trustworthy", "model inadequate", "poorly excited")
    assert math.isfinite(out["parameters"]["K"])
