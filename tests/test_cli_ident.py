"""`hil identify`, `hil trial`, `hil tune` as a user runs them, and the loop identify -> tune -> sail
in the simulator. Bad input is checked in real subprocesses: one line on stderr, exit status 2."""
from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hil.cli.main import main
from hil.config.mission import load_mission
from sim.nomoto import NomotoFirstOrder, NomotoSecondOrder, ramp_step_response, simulate, zigzag
from support import ROOT, hil

# The linearized Blue Lady (brief: Table 2 at u0 = 0.5 m/s has |K| = 0.02349 1/s, T = 43.97 s;
# second order T1 = 51.02, T2 = 5.24, T3 = 12.30 s; K < 0 with our rudder sign).
BLUE_LADY_1 = NomotoFirstOrder(-0.02349, 43.97)
BLUE_LADY_2 = NomotoSecondOrder(-0.02349, 5.24, 51.02, 12.30)
# The issue-21 interface (parameters, intervals, speed scaling, residuals, validation, verdict) and
# the flat keys `hil tune --from-json` and older scripts read.
JSON_KEYS = {"model", "parameters", "ci95", "nondimensional", "residuals", "validation", "verdict",
             "output", "K", "T", "alpha", "condition", "fit_percent", "window"}


def run_json(capsys, *args: str) -> dict:
    assert main(list(args)) == 0
    return json.loads(capsys.readouterr().out)


def write_csv(path: Path, t, delta, r=None, psi=None) -> Path:
    columns = {"t": t, "delta_deg": delta, "r_deg_s": r, "psi_deg": psi}
    columns = {k: v for k, v in columns.items() if v is not None}
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in zip(*columns.values()):
            writer.writerow([repr(float(x)) for x in row])
    return path


@pytest.fixture(scope="module")
def zigzag_csv(tmp_path_factory) -> Path:
    """A noise-free 10/10 zig-zag of the second-order linearized Blue Lady, 10 Hz, 800 s."""
    rec = zigzag(BLUE_LADY_2, amplitude_deg=10.0, rudder_rate_deg_s=11.4, duration_s=800.0)
    return write_csv(tmp_path_factory.mktemp("csv") / "zz.csv", rec.t_s, rec.delta_deg,
                     rec.r_deg_s, rec.psi_deg)


def test_identify_json_second_order_from_psi(capsys, zigzag_csv):
    out = run_json(capsys, "identify", str(zigzag_csv), "--order", "2", "--json")
    assert JSON_KEYS | {"T1", "T2", "T3"} <= set(out)
    assert out["model"] == "nomoto2" and out["output"] == "psi"
    truth = {"K": -0.02349, "T1": 5.24, "T2": 51.02, "T3": 12.30, "T": 5.24 + 51.02 - 12.30}
    for name, value in truth.items():
        assert out[name] == pytest.approx(value, rel=1e-3), name
    assert {"K", "T", "T1", "T2", "T3", "delta0_deg"} <= set(out["ci95"])
    assert len(out["alpha"]) == 4  # a0, a1, a2, b1 (eq. 7 order)
    assert out["window"] == pytest.approx([0.0, 800.0])
    # a free run from the first heading and (smoothed) rate over 800 s, as MATLAB's compare
    assert out["fit_percent"] > 99.0
    assert out["verdict"]["status"] == "trustworthy"


def test_identify_first_order_from_r_with_bias_and_windows(capsys, tmp_path):
    t = np.arange(0.0, 600.0, 0.1)
    rec = zigzag(BLUE_LADY_1, amplitude_deg=10.0, rudder_rate_deg_s=11.4, duration_s=599.9)
    # a rudder that holds a straight course at +1.5 deg (e.g. a propeller's side force)
    biased = write_csv(tmp_path / "b.csv", t, rec.delta_deg + 1.5, rec.r_deg_s, rec.psi_deg)
    out = run_json(capsys, "identify", str(biased), "--output", "r", "--bias", "--json",
                   "--window", "0", "290", "--window", "300", "599")
    assert JSON_KEYS | {"bias_deg", "J_f"} <= set(out)
    assert out["K"] == pytest.approx(-0.02349, rel=1e-3) and out["T"] == pytest.approx(43.97, rel=1e-3)
    assert out["bias_deg"] == pytest.approx(1.5, abs=1e-3)
    assert out["window"] == pytest.approx([0.0, 599.0], abs=0.05)
    assert set(out["alpha"]) and len(out["alpha"]) == 3  # a0, a1, δ0


def test_identify_with_the_papers_functions(capsys, tmp_path):
    """Wysocki Table 1, row 1: t(t−20)e^{−t} and t sin(t−20) on [0, 20] s, Mariner K = 0.1830 1/s,
    T = 105.64 s, input 1.4 t then 7 deg from 5 s (exact response)."""
    t = np.linspace(0.0, 20.0, 2001)
    r, psi = ramp_step_response(NomotoFirstOrder(0.1830, 105.64), t)
    delta = np.where(t < 5.0, 1.4 * t, 7.0)
    path = write_csv(tmp_path / "mariner.csv", t, delta, r, psi)
    out = run_json(capsys, "identify", str(path), "--output", "r", "--json",
                   "--functions", "t*(t-20)*exp(-t)", "t*sin(t-20)")
    assert out["K"] == pytest.approx(0.1830, rel=1e-5) and out["T"] == pytest.approx(105.64, rel=1e-5)


def test_identify_plot_and_text(capsys, zigzag_csv, tmp_path):
    png = tmp_path / "fit.png"
    out = run_json(capsys, "identify", str(zigzag_csv), "--json", "--plot", str(png))
    assert out["plot"] == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["identify", str(zigzag_csv), "--order", "2"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("nomoto2 from psi") and "T3" in text and "fit" in text


def test_identify_auto_window_finds_the_manoeuvre(capsys, tmp_path):
    t = np.arange(0.0, 1200.0, 0.1)
    delta = np.where((t >= 300.0) & (t < 500.0), -10.0, 0.0)  # a 200 s rudder step in quiet water
    rec = simulate(BLUE_LADY_1, t, delta)
    path = write_csv(tmp_path / "step.csv", t, delta, rec.r_deg_s, rec.psi_deg)
    out = run_json(capsys, "identify", str(path), "--window", "auto", "--json")
    t0, tk = out["window"]
    assert t0 < 300.0 and 500.0 < tk < 1200.0
    assert out["K"] == pytest.approx(-0.02349, rel=1e-3)


def test_tune_reproduces_the_briefs_worked_gains(capsys, tmp_path):
    # brief: eq. 41-43 with Table 3's Nomoto K = 0.02193 1/s, T = 41.26 s, omega_b = 0.0247, zeta = 0.83
    # give K_P ≈ 1.66, K_D ≈ 47.2 (not Table 5's 1.95, 92.5)
    out = run_json(capsys, "tune", "--K", "-0.02193", "--T", "41.26", "--json")
    assert out["pdpi"]["kp"] == pytest.approx(1.66, abs=0.005)
    assert out["pdpi"]["kd"] == pytest.approx(47.2, abs=0.05)
    assert (out["pdpi"]["k4"], out["pdpi"]["k5"]) == (2.1215, 0.01)
    assert run_json(capsys, "tune", "--K", "0.02193", "--T", "41.26", "--json")["pdpi"] == out["pdpi"]
    faster = run_json(capsys, "tune", "--K", "-0.02193", "--T", "41.26", "--bandwidth", "0.05", "--json")
    assert faster["pdpi"]["kp"] > out["pdpi"]["kp"]
    ident = tmp_path / "ident.json"
    ident.write_text(json.dumps({"model": "nomoto1", "K": -0.02193, "T": 41.26}))
    assert main(["tune", "--from-json", str(ident)]) == 0
    snippet = capsys.readouterr().out
    assert "[pdpi]" in snippet and "kp = 1.66" in snippet


BAD_CSV_ROWS = {
    "nan": "t,delta_deg,psi_deg\n" + "".join(f"{k * 0.1},1.0,{'nan' if k == 50 else k * 0.01}\n"
                                              for k in range(100)),
    "gap": "t,delta_deg,psi_deg\n" + "".join(f"{k * 0.1 + (30.0 if k >= 50 else 0.0)},1.0,{k * 0.01}\n"
                                              for k in range(100)),
    "columns": "t,rudder,psi_deg\n0,1,2\n",
    "r-only": "t,delta_deg,r_deg_s\n" + "".join(f"{k * 0.1},{10.0 if k % 600 < 300 else -10.0},0.1\n"
                                                  for k in range(3000)),
}


@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory) -> Path:
    from hil.core.records import Record
    from hil.log.mcaplog import McapLog
    folder = tmp_path_factory.mktemp("bad")
    for name, text in BAD_CSV_ROWS.items():
        (folder / f"{name}.csv").write_text(text)
    with McapLog(folder / "no-heading.mcap") as log:  # a log with the rudder but no heading
        for k in range(100):
            log.write_record(Record("/control", k * 0.1, {"controller": "lqg", "rudder_cmd_deg": 1.0,
                                                          "propeller_cmd": 230.8}))
    (folder / "not.json").write_text("{K: 1")
    return folder


# The bad inputs, each in a real process: a log without the needed topics, NaN, a gap, a
# window the data cannot support, functions that break eq. (2); and one of each other command.
BAD_INPUT_CASES = [
    (["identify", "{bad}/no-heading.mcap"], "no /gyro/heading"),
    (["identify", "{bad}/nan.csv"], "NaN"),
    (["identify", "{bad}/gap.csv"], "gap"),
    (["identify", "{zz}", "--window", "0", "5000"], "outside the record"),
    (["identify", "{zz}", "--window", "0", "20", "--functions", "t*(t-20)"], "eq. (2)"),
    (["tune", "--K", "0", "--T", "40"], "K != 0"),
    (["trial", "zigzag", "--amplitude", "50"], "amplitude_deg"),
]
# More of them in this process (hil.cli.main as the console script calls it).
BAD_INPUT_IN_PROCESS = [
    (["identify", "{bad}/columns.csv"], "delta_deg"),
    (["identify", "{zz}", "--window", "0", "1"], "too short"),
    (["identify", "{zz}", "--window", "100", "130"], "no excitation"),
    (["identify", "{zz}", "--window", "5"], "--window"),
    (["identify", "{zz}", "--window", "auto", "--window", "0", "10"], "auto"),
    (["identify", "{zz}", "--window", "0", "20", "--functions", "__import__('os')"], "not allowed"),
    (["identify", "{zz}", "--order", "3"], "invalid choice"),
    (["tune", "--from-json", "{bad}/not.json"], "not JSON"),
    (["tune", "--K", "0.02"], "--T"),
    (["tune", "--K", "0.02", "--T", "nan"], "finite"),
    (["trial", "zigzag", "--reversals", "-1"], "reversals"),
    (["identify", "{zz}", "--horizon", "30"], "--horizon needs --validate"),
    (["identify", "{zz}", "--validate", "{bad}/missing.csv"], "cannot read"),
    (["identify", "{zz}", "--validate", "{bad}/r-only.csv"], "no heading psi_deg"),
    (["identify", "{zz}", "--validate", "{zz}", "--horizon", "790"], "too short"),
    (["identify", "{zz}", "--validate", "{zz}", "--horizon", "-1"], "--horizon"),
    (["identify", "{zz}", "--batch", "--validate", "{zz}"], "not for --batch"),
]


@pytest.mark.parametrize("args, says", BAD_INPUT_IN_PROCESS)
def test_bad_input_in_process(capsys, bad_inputs, zigzag_csv, args, says):
    assert main([a.format(bad=bad_inputs, zz=zigzag_csv) for a in args]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert captured.out == "" and len(lines) == 1 and lines[0].startswith("hil: error:")
    assert says in lines[0]


@pytest.fixture(scope="module")
def bad_input_runs(bad_inputs, zigzag_csv) -> dict[int, subprocess.CompletedProcess]:
    """Every bad-input command as its own `python -m hil.cli.main` process, two at a time (each spends
    most of its second importing numpy/scipy/sympy; the suite runs on two cores)."""
    from concurrent.futures import ThreadPoolExecutor

    argvs = [[a.format(bad=bad_inputs, zz=zigzag_csv) for a in args] for args, _ in BAD_INPUT_CASES]
    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(enumerate(pool.map(lambda argv: hil(*argv), argvs)))


@pytest.mark.parametrize("case", range(len(BAD_INPUT_CASES)),
                         ids=[" ".join(a[:2]) + f" -> {says}" for a, says in BAD_INPUT_CASES])
def test_bad_input_is_one_line_and_status_2(bad_input_runs, case):
    result, says = bad_input_runs[case], BAD_INPUT_CASES[case][1]
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hil: error:") and "Traceback" not in result.stderr
    assert says in lines[0]


# -- identify -> tune -> sail, in the simulator ------------------------------------------------
SHORT_ROUTE = """
[mission]
name = "tuned"
origin_lat_deg = 53.5960
origin_lon_deg = 19.5630
controller = "pdpi"
max_duration_s = 1200.0

[route]
leg_speeds_m_s = [0.8, 0.8]

[[route.waypoint]]
north_m = 0.0
east_m = 0.0
acceptance_radius_m = 30.0

[[route.waypoint]]
north_m = 300.0
east_m = 0.0
acceptance_radius_m = 30.0

[[route.waypoint]]
north_m = 470.0
east_m = 100.0
acceptance_radius_m = 30.0

[sim.initial]
north_m = -20.0
u_m_s = 0.8
"""


def test_identify_tune_sail_end_to_end(capsys, tmp_path):
    # a zig-zag sailed by `hil trial` (a real process), logged to MCAP
    log = tmp_path / "zz.mcap"
    trial = hil("trial", "zigzag", "--duration", "400", "--json", "--log", str(log))
    assert trial.returncode == 0, trial.stderr
    report = json.loads(trial.stdout)
    assert report["finished"] and report["zigzag"]["first_overshoot_deg"] > 0.0
    # identified from the gyrocompass record of that log
    ident = run_json(capsys, "identify", str(log), "--json")
    assert ident["K"] < 0.0 and 10.0 < ident["T"] < 60.0 and ident["fit_percent"] > 90.0
    (tmp_path / "ident.json").write_text(json.dumps(ident))
    tuned = run_json(capsys, "tune", "--from-json", str(tmp_path / "ident.json"), "--json")
    mission_path = tmp_path / "tuned.toml"
    mission_path.write_text(SHORT_ROUTE + "\n" + tuned["snippet"] + "\n")
    mission = load_mission(mission_path)
    assert mission.pdpi.kp == pytest.approx(tuned["pdpi"]["kp"], rel=1e-5)
    assert mission.pdpi.kd == pytest.approx(tuned["pdpi"]["kd"], rel=1e-5)
    assert mission.pdpi.kd != 92.5  # not Table 5's: the tuned gains are sailed
    summary = run_json(capsys, "sim", str(mission_path), "--json", "--no-plots",
                       "--log", str(tmp_path / "sail.mcap"))
    assert summary["controller"] == "pdpi"
    assert summary["finished"] and summary["legs_completed"] == summary["legs_total"] == 2
    assert summary["indices"]["e_yE"] < 10.0


# -- issue 21: validation on other records, and trials that fail ----------------------------------
def test_identify_validate_reports_the_fit_the_json_alone_recomputes(capsys, tmp_path):
    from hil.ident import read_record
    from hil.ident.validation import recompute_fit

    train = zigzag(BLUE_LADY_1, amplitude_deg=10.0, rudder_rate_deg_s=11.4, duration_s=600.0)
    other = zigzag(BLUE_LADY_1, amplitude_deg=20.0, rudder_rate_deg_s=11.4, duration_s=600.0)
    train_csv = write_csv(tmp_path / "train.csv", train.t_s, train.delta_deg, train.r_deg_s, train.psi_deg)
    val_csv = write_csv(tmp_path / "val.csv", other.t_s, other.delta_deg, other.r_deg_s, other.psi_deg)
    out = run_json(capsys, "identify", str(train_csv), "--validate", str(val_csv), "--horizon", "30",
                   "--json", "--plot", str(tmp_path / "fit.png"))
    (entry,) = out["validation"]
    assert set(entry) >= {"source", "fit_percent", "window", "horizon_s", "free_run_fit_percent"}
    assert entry["source"] == str(val_csv) and entry["horizon_s"] == 30.0
    assert entry["window"] == [0.0, pytest.approx(other.t_s[-1])]
    # a linear boat identified at 10 deg predicts its 20 deg zig-zag (noise-free)
    assert entry["free_run_fit_percent"] > 99.0 and entry["fit_percent"] > 90.0
    record = read_record(val_csv)
    assert recompute_fit(out, record) == pytest.approx(entry["free_run_fit_percent"], abs=1e-9)
    assert recompute_fit(out, record, horizon_s=30.0) == pytest.approx(entry["fit_percent"], abs=1e-9)
    assert Path(out["validation_plot"]).stat().st_size > 10_000
    # without --horizon fit_percent is the free run and horizon_s null
    free = run_json(capsys, "identify", str(train_csv), "--validate", str(val_csv), "--json")
    assert free["validation"][0]["horizon_s"] is None
    assert free["validation"][0]["fit_percent"] == free["validation"][0]["free_run_fit_percent"]
    assert main(["identify", str(train_csv), "--validate", str(val_csv)]) == 0
    assert "free run" in capsys.readouterr().out


def test_a_lake_zigzag_that_never_reverses_fails(tmp_path):
    lake = ROOT / "hil" / "config" / "missions" / "silm-lake.toml"
    done = hil("trial", "zigzag", str(lake), "--amplitude", "20", "--speed", "0.5", "--duration", "300",
               "--json", "--log", str(tmp_path / "lake.mcap"))
    assert done.returncode == 4, done.stderr
    assert "may not reverse" in done.stderr  # warned before sailing
    report = json.loads(done.stdout)
    assert report["passed"] is False and report["reversal_check"]["failed_switch"] == 0
    assert "never reversed" in report["reversal_check"]["reason"]
    assert report["weather_warning"] and report["steady_rudder_deg"] > 15.0
