"""hil identify --batch (issue 13, part 3): each source and each auto window a Dask task, a row
each, the same numbers as `hil identify` on that window alone, and the pooled estimate over all."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from hil.batch.ident import format_batch
from hil.cli.main import main
from sim.nomoto import NomotoFirstOrder, simulate
from tests.test_cli_ident import write_csv

BLUE_LADY_1 = NomotoFirstOrder(-0.02349, 43.97)  # the linearized Blue Lady at 0.5 m/s (brief)


def steps_csv(path, starts_s, amplitude_deg, noise_deg=0.0, seed=0):
    """Rudder steps of 200 s at starts_s in quiet water, 10 Hz, 1500 s; heading noise optional."""
    t = np.arange(0.0, 1500.0, 0.1)
    delta = np.zeros_like(t)
    for start in starts_s:
        delta[(t >= start) & (t < start + 200.0)] = amplitude_deg
    rec = simulate(BLUE_LADY_1, t, delta)
    psi = rec.psi_deg + np.random.default_rng(seed).normal(0.0, noise_deg, t.size)
    return write_csv(path, t, delta, rec.r_deg_s, psi)


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    out = tmp_path_factory.mktemp("ident")
    one = steps_csv(out / "a.csv", [200.0], -10.0, noise_deg=0.05, seed=1)
    two = steps_csv(out / "b.csv", [200.0, 800.0], 8.0, noise_deg=0.05, seed=2)
    bad = out / "c.csv"
    bad.write_text("t,delta_deg\n0.0,1.0\n")
    return out, [one, two, bad]


def test_batch_rows_match_single_runs_and_pool(sources, capsys):
    out, paths = sources
    table = out / "table.csv"
    assert main(["identify", str(out / "*.csv"), "--batch", "--window", "auto", "--workers", "1",
                 "--json", "--csv", str(table)]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = result["rows"]
    assert [(r["source"], r["window_index"]) for r in rows] == [
        (str(paths[0]), 0), (str(paths[1]), 0), (str(paths[1]), 1), (str(paths[2]), None)]
    assert "psi_deg" in rows[3]["error"] and rows[3]["K"] is None
    for row in rows[:3]:
        assert row["error"] is None
        assert row["K"] == pytest.approx(-0.02349, rel=0.02) and row["T"] == pytest.approx(43.97, rel=0.1)
        # the window alone through `hil identify`: --batch keeps the issue-5 estimator (white-noise
        # GLS), `hil identify` alone the issue-21 one (least squares, HAC intervals, a slow
        # disturbance): close numbers, not equal ones
        assert main(["identify", row["source"], "--window", *map(str, row["window"]), "--json"]) == 0
        alone = json.loads(capsys.readouterr().out)
        assert alone["K"] == pytest.approx(row["K"], rel=0.01)
        assert alone["T"] == pytest.approx(row["T"], rel=0.03)
    pooled = result["pooled"]
    assert pooled["error"] is None and (pooled["windows"], pooled["sources"]) == (3, 2)
    lo, hi = pooled["ci95"]["K"]
    assert lo < -0.02349 < hi
    # stacking three windows narrows the interval below any one window's
    assert hi - lo < min(r["ci95"]["K"][1] - r["ci95"]["K"][0] for r in rows[:3])
    with open(table, newline="") as stream:
        written = list(csv.DictReader(stream))
    assert [w["source"] for w in written][-1] == "pooled" and len(written) == 5
    assert float(written[-1]["K"]) == pooled["K"]


def test_batch_text_and_one_source_rules(sources, capsys):
    out, paths = sources
    result = {"rows": [{"source": str(paths[0]), "window_index": None, "window": [0.0, 1499.9],
                        "model": "nomoto1", "K": -0.0235, "T": 44.0, "ci95": {"K": [-0.024, -0.023]},
                        "fit_percent": 99.5, "error": None},
                       {"source": str(paths[2]), "window_index": None, "window": None,
                        "model": None, "K": None, "T": None, "ci95": {}, "fit_percent": None,
                        "error": "c.csv: has no psi_deg"}],
              "pooled": {"K": -0.0235, "T": 44.0, "ci95": {}, "fit_percent": 99.5, "windows": 1,
                         "sources": 1, "error": None}}
    text = format_batch(result)
    assert "pooled (1 windows, 1 sources)" in text and "error: c.csv: has no psi_deg" in text
    assert "[-0.024, -0.023]" in text
    # without --batch several sources pool into one model (issue 21)
    assert main(["identify", str(paths[0]), str(paths[1]), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["windows"]) == 2
    assert main(["identify", str(paths[0]), "--workers", "2"]) == 2
    assert "--workers is for --batch" in capsys.readouterr().err
