"""Every output path and every number checked (issue 22 part 6): each case of the issue's lists is
one line on stderr and exit status 2 (no traceback, nothing written, no work done), or the exit
status the command documents. Run through hil.cli.main.main, the `hil` command's own entry."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hil.cli.main import main
from hil.core.records import Record, event
from hil.log.mcaplog import McapLog

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "data" / "nmea-corpus"
SWEEP = ROOT / "docs" / "sweeps" / "lqg-pdpi-wind4.toml"


def run_hil(capsys, *args: str) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of `hil ARGS` run in this process."""
    try:
        status = main([str(a) for a in args])
    except SystemExit as exc:  # --version, --help: argparse's own exit
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, err


def one_line_error(status: int, err: str) -> str:
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hil: error: ") and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def small_log(tmp_path_factory) -> Path:
    """A short log of the gateway's writer: /control, /gyro/heading, /actuators/state, /events."""
    path = tmp_path_factory.mktemp("logs") / "small.mcap"
    with McapLog(path, {"mission": {"name": "small"}}, epoch_ns=1_700_000_000_000_000_000) as log:
        for tick in range(600):
            t_s = tick / 10.0
            rudder = 10.0 if (tick // 100) % 2 else -10.0
            log.write_records([
                Record("/control", t_s, {"rudder_cmd_deg": rudder, "propeller_cmd": 0.5}),
                Record("/actuators/state", t_s, {"rudder_deg": rudder, "propeller": 0.5}),
                Record("/gyro/heading", t_s, {"psi_deg": 0.1 * tick, "r_deg_s": 1.0}),
            ])
        log.write_record(event(1.0, "info", "gateway.waiting", "waiting"))
    return path


@pytest.fixture(scope="module")
def cut_log(small_log, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cut") / "cut.mcap"
    data = small_log.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


# -- output paths: refused before any work ----------------------------------------------------
@pytest.mark.parametrize("args, fragment", [
    (("identify", "LOG", "--plot", "/proc/x.png"), "--plot /proc/x.png: cannot be written"),
    (("identify", "LOG", "--plot", "DIR"), "it is a directory"),
    (("identify", "--batch", "LOG", "--csv", "/proc/x.csv"), "--csv /proc/x.csv: cannot be written"),
    (("batch", SWEEP, "--out", "/proc/x"), "--out /proc/x: cannot be written"),
    (("batch", SWEEP, "--logs-dir", "/proc/x"), "--logs-dir /proc/x: cannot be written"),
    (("sim", "--log", "/nonexistent/x.mcap"), "no directory /nonexistent; create it first"),
    (("sim", "--logs-dir", "/proc/x"), "--logs-dir /proc/x: cannot be written"),
    (("run", "--sim", "--log", "/nonexistent/x.mcap"), "no directory /nonexistent; create it first"),
    (("run", "--sim", "--log", "/proc/x.mcap"), "--log /proc/x.mcap: cannot be written"),
    (("trial", "zigzag", "--log", "/nonexistent/x.mcap"), "no directory /nonexistent"),
    (("replay", "LOG", "--out", "/proc/x.mcap"), "--out /proc/x.mcap: cannot be written"),
    (("log", "recover", "CUT", "--output", "/proc/x.mcap"), "--output /proc/x.mcap"),
])
def test_an_unwritable_output_is_one_line_and_status_2(capsys, tmp_path, small_log, cut_log, args,
                                                       fragment):
    args = [small_log if a == "LOG" else cut_log if a == "CUT" else tmp_path if a == "DIR" else a
            for a in args]
    status, out, err = run_hil(capsys, *args)
    assert fragment in one_line_error(status, err)
    assert out == ""
    assert not Path("/nonexistent").exists()
    assert list(tmp_path.iterdir()) == []  # nothing written, no directory made


@pytest.mark.parametrize("command, png", [(("sim", "--duration", "1"), "run-route.png"),
                                          (("trial", "zigzag"), "run-trial.png")])
def test_plot_paths_beside_a_new_log_are_checked_before_the_run(capsys, tmp_path, command, png):
    (tmp_path / png).mkdir()
    status, out, err = run_hil(capsys, *command, "--log", tmp_path / "run.mcap")
    assert f"plot {tmp_path / png}: cannot be written" in one_line_error(status, err) and out == ""
    assert not (tmp_path / "run.mcap").exists()


def test_reports_plot_paths_are_checked_before_the_report(capsys, tmp_path, small_log):
    log = tmp_path / "run.mcap"
    log.write_bytes(small_log.read_bytes())
    (tmp_path / "run-route.png").mkdir()
    status, out, err = run_hil(capsys, "report", log)
    assert "plot " in one_line_error(status, err) and "run-route.png" in err and out == ""


# -- numbers that make no physical sense ----------------------------------------------------
@pytest.mark.parametrize("args, fragment", [
    (("tune", "--K", "0.05", "--T", "1e308"), "argument --T: must be <= 1000"),
    (("tune", "--K", "1e308", "--T", "20"), "argument --K: must be <= 10"),
    (("tune", "--K", "0.05", "--T", "20", "--bandwidth", "1e300"), "argument --bandwidth"),
    (("tune", "--K", "0.05", "--T", "nan"), "must be a finite number"),
    (("trial", "zigzag", "--speed", "5"), "argument --speed: approach_speed_m_s must be <= 2.0"),
    (("trial", "zigzag", "--speed", "0"), "argument --speed: approach_speed_m_s must be > 0.0"),
    (("trial", "zigzag", "--amplitude", "90"), "argument --amplitude: amplitude_deg must be <= 35.0"),
    (("trial", "zigzag", "--reversals", "-1"), "argument --reversals: reversals must be >= 0"),
])
def test_an_option_out_of_its_range_is_one_line_and_status_2(capsys, args, fragment):
    status, out, err = run_hil(capsys, *args)
    assert fragment in one_line_error(status, err) and out == ""


def test_tune_refuses_a_json_model_out_of_range(capsys, tmp_path):
    model = tmp_path / "model.json"
    model.write_text(json.dumps({"K": 0.05, "T": 1e308}))
    status, _, err = run_hil(capsys, "tune", "--from-json", model)
    assert "T must be <= 1000" in one_line_error(status, err)


def _mission(tmp_path: Path, speeds: str, waypoints: list[tuple[float, float, float]]) -> Path:
    text = ('[mission]\nname = "check"\norigin_lat_deg = 53.596\norigin_lon_deg = 19.563\n'
            f"[route]\nleg_speeds_m_s = {speeds}\n")
    for north, east, radius in waypoints:
        text += (f"[[route.waypoint]]\nnorth_m = {north}\neast_m = {east}\n"
                 f"acceptance_radius_m = {radius}\n")
    path = tmp_path / "check.toml"
    path.write_text(text)
    return path


def test_a_leg_at_speed_0_is_refused_by_the_reader(capsys, tmp_path):
    mission = _mission(tmp_path, "[0.8, 0.0]", [(0, 0, 30), (400, 0, 30), (400, 400, 30)])
    for command in (("mission", "check"), ("sim", "--duration", "1")):
        status, _, err = run_hil(capsys, *command, mission)
        assert "route.leg_speeds_m_s[1]: must be > 0.0" in one_line_error(status, err)


def test_mission_check_names_short_legs_and_turns_outside_the_circles(capsys, tmp_path):
    # leg 1 turns 90 deg at waypoint 1 (the hull's ~75 m turning circle needs 75 m; its circle
    # is 10 m) and leg 2 is 20 m long, inside waypoint 3's 30 m circle
    mission = _mission(tmp_path, "[0.8, 0.8, 0.8]",
                       [(0, 0, 30), (400, 0, 10), (400, 200, 30), (400, 220, 30)])
    status, out, err = run_hil(capsys, "mission", "check", mission)
    assert status == 1 and err == ""
    lines = out.strip().splitlines()
    assert lines[0].startswith("warning: waypoint 1: a turn of 90 deg at 0.8 m/s starts 7")
    assert "outside its 10 m circle" in lines[0]
    assert lines[1].startswith("error: leg 2: 20.0 m long, no longer than waypoint 3's acceptance "
                               "radius 30 m")
    assert lines[2].endswith("1 error, 1 warning")
    status, out, _ = run_hil(capsys, "mission", "check", mission, "--json")
    report = json.loads(out)
    assert status == 1 and report["errors"] == 1 and len(report["problems"]) == 2


@pytest.mark.parametrize("name", ["silm-3leg", "silm-lake", "silm-trial"])
def test_the_bundled_missions_check_clean(capsys, name):
    status, out, err = run_hil(capsys, "mission", "check", name)
    assert status == 0 and out.strip().endswith(": ok") and err == ""


# -- --version, nmea check, truncated logs ----------------------------------------------------
def test_version_names_the_package_version(capsys):
    from hil import __version__

    status, out, err = run_hil(capsys, "--version")
    assert status == 0 and err == ""
    assert out.startswith(f"hil {__version__}") and len(out.strip().splitlines()) == 1


def test_version_as_a_user_runs_it():
    done = subprocess.run([sys.executable, "-m", "hil.cli", "--version"], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0 and done.stdout.startswith("hil ") and done.stderr == ""


def test_nmea_check_exits_1_when_nothing_can_be_steered_on(capsys, tmp_path):
    junk = tmp_path / "junk.nmea"
    junk.write_bytes(b"hello\r\nworld\r\n")
    status, out, _ = run_hil(capsys, "nmea", "check", junk)
    assert status == 1 and "nothing here the gateway can steer on" in out
    status, out, _ = run_hil(capsys, "nmea", "check", CORPUS / "saab-r4.nmea")
    assert status == 0 and "usable as DGPS and heading sensor" in out


@pytest.mark.parametrize("command", [("log", "info"), ("log", "events"), ("report",), ("identify",)])
def test_a_truncated_log_gets_one_message_naming_recover(capsys, cut_log, command):
    status, out, err = run_hil(capsys, *command, cut_log)
    line = one_line_error(status, err)
    assert f"{cut_log}: truncated MCAP log" in line and f"`hil log recover {cut_log}`" in line
    assert out == ""


def test_hil_sim_warns_of_what_mission_check_finds_before_it_sails(capsys, tmp_path):
    mission = _mission(tmp_path, "[0.8, 0.8, 0.8]",
                       [(0, 0, 30), (400, 0, 10), (400, 200, 30), (400, 220, 30)])
    status, _, err = run_hil(capsys, "sim", mission, "--duration", "1", "--no-plots",
                             "--log", tmp_path / "run.mcap")
    assert status == 0
    warnings = [line for line in err.splitlines() if line.startswith("hil: warning: mission check:")]
    assert len(warnings) == 2 and "the boat overshoots leg 1" in warnings[0]
    assert "(error of `hil mission check`)" in warnings[1]


def test_the_default_logs_directory_is_the_one_parent_made(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    status, _, err = run_hil(capsys, "sim", "--duration", "1", "--no-plots", "--log", "logs/tour.mcap")
    assert status == 0 and (tmp_path / "logs" / "tour.mcap").is_file(), err
    status, _, err = run_hil(capsys, "sim", "--duration", "1", "--log", "other/tour.mcap")
    assert "no directory other; create it first" in one_line_error(status, err)
    assert not (tmp_path / "other").exists()


def test_mission_check_warns_of_a_speed_the_propeller_cannot_hold(capsys, tmp_path):
    mission = _mission(tmp_path, "[1.9]", [(0, 0, 30), (400, 0, 30)])
    status, out, _ = run_hil(capsys, "mission", "check", mission)
    assert status == 0  # a warning: the leg is sailed, slower
    assert out.startswith("warning: leg 0: 1.9 m/s needs propeller ") and "beyond full ahead 600" in out
