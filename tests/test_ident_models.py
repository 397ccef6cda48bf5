"""The structures of issue 21 identified (hil.ident.pipeline): Norrbin's cubic from pooled amplitudes,
one non-dimensional model from trials at two speeds, `auto` choosing by held-out fit, the
output-error refinement, and the `--model`/`--order` options of `hil identify`."""
from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from hil.cli.main import main  # noqa: E402
from hil.ident import structures  # noqa: E402
from hil.ident.pipeline import Options, identify_steering  # noqa: E402
from hil.ident.select import rank_models, validation_fit  # noqa: E402
from hil.ident.steering import Trial  # noqa: E402
from ident_disturbed import structure_zigzag  # noqa: E402

NORRBIN = {"K": -0.03, "T": 15.0, "n3": 2.0, "delta0_deg": 0.0}
LENGTH_M = 13.78


def trial(record: dict, speed: float | None = None, name: str = "") -> Trial:
    return Trial(record["t_s"], record["delta_deg"], record["psi_deg"], record["r_deg_s"], speed, name)


@pytest.fixture(scope="module")
def norrbin_trials() -> list[Trial]:
    return [trial(structure_zigzag("norrbin", NORRBIN, amplitude_deg=a, seed=i), name=f"{a:g} deg")
            for i, a in enumerate((10.0, 20.0))]


def test_norrbin_cubic_from_two_amplitudes(norrbin_trials):
    result = identify_steering(norrbin_trials, Options(model="norrbin"))
    for name in ("K", "T", "n3"):
        assert result.parameters[name] == pytest.approx(NORRBIN[name], rel=0.05), name
        low, high = result.ci95[name]
        assert low <= NORRBIN[name] <= high, name
    assert result.verdict["status"] == "trustworthy"


def test_norrbin_needs_the_rate():
    rec = structure_zigzag("norrbin", NORRBIN)
    with pytest.raises(ValueError, match="yaw rate"):
        identify_steering([Trial(rec["t_s"], rec["delta_deg"], rec["psi_deg"])], Options(model="norrbin"))


def test_one_nondimensional_model_from_two_speeds():
    """A Norrbin ship defined non-dimensionally, sailed at 0.5 and 0.8 m/s: pooled by each trial's
    own U/L, the identified K', T', n3' are the ship's, and so are its K, T at either speed."""
    nd = {"K_prime": -0.45, "T_prime": 0.85, "n3_prime": 0.006, "delta0_deg": 0.0}
    trials = []
    for i, speed in enumerate((0.5, 0.8)):
        params = structures.from_nondimensional("norrbin", nd, speed, LENGTH_M)
        for amplitude in (10.0, 20.0):
            rec = structure_zigzag("norrbin", params, amplitude_deg=amplitude, seed=i, duration_s=800.0)
            trials.append(trial(rec, speed, f"{speed} m/s {amplitude} deg"))
    result = identify_steering(trials, Options(model="norrbin"))
    got = result.nondimensional
    assert got["speed_m_s"] == pytest.approx(0.65) and got["length_m"] == LENGTH_M
    for name in ("K_prime", "T_prime", "n3_prime"):
        assert got[name] == pytest.approx(nd[name], rel=0.06), name
    slow = result.params_at(0.5)
    assert slow["K"] == pytest.approx(nd["K_prime"] * 0.5 / LENGTH_M, rel=0.06)
    assert slow["T"] == pytest.approx(nd["T_prime"] * LENGTH_M / 0.5, rel=0.06)


def test_auto_prefers_the_structure_that_predicts(norrbin_trials):
    chosen = rank_models(norrbin_trials, Options())
    assert chosen.model == "norrbin"
    scores = {row["model"]: row["score_percent"] for row in chosen.selection}
    assert scores["norrbin"] > scores["nomoto1"] + 1.0
    assert "held-out" in chosen.details["selection_reason"]


def test_auto_keeps_the_simpler_structure_when_nothing_is_gained():
    linear = {"K": -0.03, "T": 15.0, "delta0_deg": 0.0}
    trials = [trial(structure_zigzag("nomoto1", linear, amplitude_deg=a, seed=i))
              for i, a in enumerate((10.0, 20.0))]
    assert rank_models(trials, Options()).model == "nomoto1"


def test_output_error_refinement_agrees_and_is_labelled(norrbin_trials):
    refined = identify_steering(norrbin_trials, Options(model="norrbin", refine=True))
    assert refined.method.startswith("output error")
    for name in ("K", "T", "n3"):
        assert refined.parameters[name] == pytest.approx(NORRBIN[name], rel=0.05), name
    assert validation_fit(refined, norrbin_trials[0]) > 95.0


def write_csv(path: Path, record: dict, speed: float | None = None) -> Path:
    columns = {"t": record["t_s"], "delta_deg": record["delta_deg"], "psi_deg": record["psi_deg"],
               "r_deg_s": record["r_deg_s"]}
    if speed is not None:
        columns["u_m_s"] = np.full_like(record["t_s"], speed)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        writer.writerows(zip(*(map(repr, map(float, c)) for c in columns.values())))
    return path


def test_cli_pools_sources_and_prints_the_interface(tmp_path, capsys):
    records = [structure_zigzag("norrbin", NORRBIN, amplitude_deg=a, seed=k)
               for k, a in enumerate((10.0, 20.0))]
    paths = [write_csv(tmp_path / f"z{k}.csv", rec, speed=0.8) for k, rec in enumerate(records)]
    assert main(["identify", *map(str, paths), "--model", "norrbin", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["model"] == "norrbin"
    assert set(out["parameters"]) == {"K", "T", "n3", "delta0_deg"}
    assert {"K", "T", "n3", "delta0_deg"} <= set(out["ci95"])
    assert {"K_prime", "T_prime", "speed_m_s", "length_m"} <= set(out["nondimensional"])
    assert out["nondimensional"]["K_prime"] == pytest.approx(out["parameters"]["K"] * LENGTH_M / 0.8)
    assert {"lag1_autocorrelation", "whiteness_p"} <= set(out["residuals"])
    assert out["validation"] == [] and out["verdict"]["status"] == "trustworthy"
    assert len(out["windows"]) == 2


def test_order_is_an_alias_of_model(tmp_path, capsys):
    path = write_csv(tmp_path / "z.csv", structure_zigzag("nomoto1", {"K": -0.03, "T": 15.0}))
    assert main(["identify", str(path), "--order", "1", "--json"]) == 0
    by_order = json.loads(capsys.readouterr().out)
    assert main(["identify", str(path), "--model", "nomoto1", "--json"]) == 0
    by_model = json.loads(capsys.readouterr().out)
    assert by_order["parameters"] == by_model["parameters"]
    assert main(["identify", str(path), "--order", "2", "--model", "nomoto1"]) == 2
    assert "alias" in capsys.readouterr().err


def test_validation_fits_decide_the_fit_rule(norrbin_trials):
    """identval's --validate entries replace the training fit in the verdict (rule 3)."""
    from hil.ident.pipeline import validated_verdict

    result = identify_steering(norrbin_trials, Options(model="norrbin"))
    assert result.verdict["status"] == "trustworthy"
    validated_verdict(result, norrbin_trials, [{"source": "other", "fit_percent": 62.0}])
    assert result.verdict["status"] == "model inadequate"
    assert "validation fit 62.0" in result.verdict["reason"]
