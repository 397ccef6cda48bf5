"""`hil sim --autopilot ardupilot`: the whole chain with the real firmware in the loop (issue 23 part 2).

Without ``ARDUPILOT_SITL`` only the refusals run (one line, exit 2, no traceback). With it: the
bundled route sailed with LQG through ArduPilot Rover SITL in MANUAL to the last waypoint, its
indices against the same seed through the stand-in vehicle (plain `hil sim`), the rudder the plant
received against the command, `hil report` on its log, and no ardurover left after a normal end,
Ctrl-C (SIGINT) or SIGKILL of `hil`.
"""
from __future__ import annotations

import bisect
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from hil.log.mcaplog import read_messages
from sim.sitl.firmware import ENVIRONMENT_VARIABLE
from sim.sitl.outputs import BLUE_LADY_PARM, read_parameter_files
from support import wait_until

SITL = os.environ.get(ENVIRONMENT_VARIABLE)
needs_firmware = pytest.mark.skipif(not (SITL and Path(SITL).is_file()),
                                    reason=f"no ArduPilot SITL binary (${ENVIRONMENT_VARIABLE} not set)")
TABLE_7 = ("v_E", "r_E", "psi_E", "e_yE", "delta_E")
HIL = [sys.executable, "-m", "hil.cli"]


def hil(*args: str, env: dict[str, str] | None = None, timeout: float = 1800) -> subprocess.CompletedProcess:
    return subprocess.run([*HIL, *args], capture_output=True, text=True, timeout=timeout,
                          env=env if env is not None else dict(os.environ))


def without_firmware() -> dict[str, str]:
    return {name: value for name, value in os.environ.items() if name != ENVIRONMENT_VARIABLE}


def test_without_the_variable_autopilot_ardupilot_is_one_line_naming_it_and_exit_2(tmp_path):
    done = hil("sim", "--autopilot", "ardupilot", "--duration", "5", "--logs-dir", str(tmp_path),
               env=without_firmware())
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and ENVIRONMENT_VARIABLE in done.stderr
    assert "Traceback" not in done.stderr and done.stdout == ""
    assert not list(tmp_path.iterdir())          # refused before anything was written


def test_a_firmware_binary_that_is_not_there_is_refused_the_same_way(tmp_path):
    env = dict(without_firmware(), **{ENVIRONMENT_VARIABLE: str(tmp_path / "no-such-ardurover")})
    done = hil("sim", "--autopilot", "ardupilot", "--logs-dir", str(tmp_path), env=env)
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "is not an executable file" in done.stderr and "Traceback" not in done.stderr


def test_plain_sim_refuses_the_firmwares_own_navigation_with_one_line(tmp_path):
    done = hil("sim", "--controller", "ardupilot-auto", "--logs-dir", str(tmp_path),
               env=without_firmware())
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "--autopilot ardupilot" in done.stderr and "Traceback" not in done.stderr


def test_the_firmware_sets_the_pace_so_live_and_pace_are_refused(tmp_path):
    binary = tmp_path / "ardurover"
    binary.write_text("#!/bin/sh\nexit 1\n")
    binary.chmod(0o755)
    env = dict(without_firmware(), **{ENVIRONMENT_VARIABLE: str(binary)})
    done = hil("sim", "--autopilot", "ardupilot", "--pace", "2", "--logs-dir", str(tmp_path), env=env)
    assert done.returncode == 2 and "--pace" in done.stderr and done.stderr.count("\n") == 1


# --- with the firmware ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def bundled_route(tmp_path_factory) -> dict:
    """The bundled route with LQG through the firmware and, same seed, through the stand-in."""
    where = tmp_path_factory.mktemp("sitl-run")
    runs = {}
    for name, extra in (("firmware", ["--autopilot", "ardupilot"]), ("standin", [])):
        done = hil("sim", *extra, "--json", "--no-plots", "--log", str(where / f"{name}.mcap"))
        assert done.returncode == 0, done.stderr[-3000:]
        runs[name] = json.loads(done.stdout)
    return runs


@needs_firmware
def test_lqg_through_the_firmware_in_manual_sails_the_bundled_route_to_its_last_waypoint(bundled_route):
    run = bundled_route["firmware"]
    assert run["finished"] and run["legs_completed"] == run["legs_total"] == 3
    assert run["speedup"] > 1.0


@needs_firmware
def test_lqgs_indices_through_the_firmware_are_within_10_percent_of_the_stand_ins(bundled_route):
    firmware, standin = bundled_route["firmware"], bundled_route["standin"]
    for name in TABLE_7:
        for which in ("indices", "indices_truth"):
            assert firmware[which][name] == pytest.approx(standin[which][name], rel=0.10), (which, name)


def rudders(log: str) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """(t, rudder command) of /control and (t, rudder the plant received) of /actuators/state."""
    control, state = [], []
    for topic, t_ns, message in read_messages(log, ["/control", "/actuators/state"]):
        if topic == "/control":
            control.append((t_ns * 1e-9, message["rudder_cmd_deg"]))
        else:
            state.append((t_ns * 1e-9, message["rudder_deg"]))
    return control, state


@needs_firmware
def test_the_rudder_the_plant_received_follows_the_command_within_the_rc_dead_zone(bundled_route):
    parameters = read_parameter_files([BLUE_LADY_PARM])
    dead_zone_deg = parameters["RC1_DZ"] / (parameters["RC1_MAX"] - parameters["RC1_TRIM"]) * 35.0
    control, state = rudders(bundled_route["firmware"]["log"])
    times = [t for t, _ in control]
    errors = []
    for t_s, rudder_deg in state:
        newest = bisect.bisect_left(times, t_s) - 1       # commands sent before the feedback came
        if newest < 0:
            continue
        recent = [control[k][1] for k in range(max(0, newest - 2), newest + 1)]  # 0.3 s of latency
        errors.append(min(abs(rudder_deg - command) for command in recent))
    assert len(errors) > 0.9 * bundled_route["firmware"]["sim_seconds"] * 10   # 10 Hz of feedback
    assert max(errors) <= dead_zone_deg
    assert sorted(errors)[len(errors) // 2] < 0.1 * dead_zone_deg   # the link compensates the zone


@needs_firmware
def test_hil_report_reads_the_firmware_runs_log(bundled_route):
    done = hil("report", bundled_route["firmware"]["log"], "--json", "--no-plots")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["indices"] == pytest.approx(bundled_route["firmware"]["indices"])
    assert report["legs_completed"] == 3


def ardurover_children(parent_pid: int) -> list[int]:
    """Live ardurover processes whose parent is parent_pid."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            name, rest = (entry / "stat").read_text().rsplit(")", 1)
        except OSError:
            continue
        fields = rest.split()
        if name.endswith("(ardurover") and fields[0] != "Z" and int(fields[1]) == parent_pid:
            found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def default_sigint() -> None:
    """In the child: SIGINT's default action, so Python turns it into KeyboardInterrupt as in a
    terminal (a shell starts background jobs with SIGINT ignored, and the child would inherit that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_hil_sim(tmp_path: Path) -> tuple[subprocess.Popen, int]:
    """`hil sim --autopilot ardupilot` in a session of its own, and its ardurover's pid."""
    process = subprocess.Popen([*HIL, "sim", "--autopilot", "ardupilot", "--json", "--no-plots",
                                "--log", str(tmp_path / "run.mcap")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True, preexec_fn=default_sigint)
    children: list[int] = []
    wait_until(lambda: children.extend(ardurover_children(process.pid)) or children, "ardurover started",
               timeout_s=120.0)
    return process, children[0]


@needs_firmware
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGINT])
def test_no_ardurover_outlives_a_killed_or_interrupted_hil(tmp_path, how):
    process, firmware_pid = start_hil_sim(tmp_path)
    os.kill(process.pid, how)
    _out, err = process.communicate(timeout=120)
    wait_until(lambda: not alive(firmware_pid), "ardurover gone", timeout_s=60.0)
    if how == signal.SIGINT:
        assert process.returncode == 130, err[-2000:]


@needs_firmware
def test_no_ardurover_outlives_a_normal_end(tmp_path):
    process = subprocess.Popen([*HIL, "sim", "--autopilot", "ardupilot", "--duration", "5", "--json",
                                "--no-plots", "--log", str(tmp_path / "run.mcap")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    children: list[int] = []
    wait_until(lambda: children.extend(ardurover_children(process.pid)) or children
               or process.poll() is not None, "ardurover started", timeout_s=120.0)
    out, err = process.communicate(timeout=600)
    assert process.returncode == 0, err[-2000:]
    assert children and not any(alive(pid) for pid in children)
    assert json.loads(out)["sim_seconds"] == pytest.approx(5.0)


# --- hil run --sim --autopilot ardupilot: real time ----------------------------------------------

def test_real_time_with_the_firmware_needs_sim_and_the_variable(tmp_path):
    done = hil("run", "--sim", "--autopilot", "ardupilot", "--logs-dir", str(tmp_path),
               env=without_firmware())
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert ENVIRONMENT_VARIABLE in done.stderr and "Traceback" not in done.stderr
    devices = tmp_path / "devices.toml"
    devices.write_text("")
    done = hil("run", "silm-3leg", "--devices", str(devices), "--autopilot", "ardupilot",
               env=without_firmware())
    assert done.returncode == 2 and "needs --sim" in done.stderr and done.stderr.count("\n") == 1


def grandchildren_ardurover(parent_pid: int) -> list[int]:
    """ardurover processes started by a child of parent_pid (hil run's stand-in subprocess)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
            if ppid == parent_pid:
                found += ardurover_children(int(entry.name))
    return found


@needs_firmware
@pytest.mark.realtime  # the wall clock: with the other real-time tests, not beside them
def test_hil_run_sim_with_the_firmware_sails_in_real_time_and_leaves_no_ardurover(tmp_path):
    process = subprocess.Popen([*HIL, "run", "--sim", "--autopilot", "ardupilot", "--duration", "20",
                                "--json", "--no-plots", "--no-status", "--log", str(tmp_path / "rt.mcap")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    firmware: list[int] = []
    wait_until(lambda: firmware.extend(grandchildren_ardurover(process.pid)) or firmware
               or process.poll() is not None, "the stand-ins' ardurover", timeout_s=120.0)
    out, err = process.communicate(timeout=900)
    assert process.returncode == 0, err[-2000:]
    summary = json.loads(out)
    assert summary["stopped_by"] == "duration" and summary["loop"]["ticks"] >= 150
    assert summary["standins"]["sitl_instance"] >= 1 and summary["standins"]["frames"] > 1000
    assert summary["indices_truth"] is not None and summary["alarms"] == []
    assert firmware and not any(alive(pid) for pid in firmware)


@needs_firmware
@pytest.mark.realtime  # the wall clock: with the other real-time tests, not beside them
def test_a_killed_real_time_gateway_leaves_no_ardurover(tmp_path):
    process = subprocess.Popen([*HIL, "run", "--sim", "--autopilot", "ardupilot", "--json",
                                "--no-plots", "--no-status", "--log", str(tmp_path / "rt.mcap")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    firmware: list[int] = []
    wait_until(lambda: firmware.extend(grandchildren_ardurover(process.pid)) or firmware,
               "the stand-ins' ardurover", timeout_s=120.0)
    process.kill()
    process.communicate(timeout=60)
    wait_until(lambda: not any(alive(pid) for pid in firmware), "ardurover gone", timeout_s=120.0)


@needs_firmware
def test_a_fault_file_acts_through_the_firmware_as_in_plain_lockstep(tmp_path):
    faults = tmp_path / "gyro.toml"
    faults.write_text('[[fault]]\nkind = "gyro_dropout"\nstart_s = 20.0\nduration_s = 5.0\n')
    names = {}
    for which, extra in (("firmware", ["--autopilot", "ardupilot"]), ("standin", [])):
        done = hil("sim", *extra, "--duration", "40", "--faults", str(faults), "--json", "--no-plots",
                   "--log", str(tmp_path / f"{which}.mcap"))
        assert done.returncode == 0, done.stderr[-2000:]
        names[which] = [alarm["name"] for alarm in json.loads(done.stdout)["alarms"]
                        if alarm["name"].startswith("alarm.heading")]
    # the same heading alarms, raised and cleared (the firmware's feedback can add
    # actuator.not_following after the rudder steps that follow: docs/ardupilot.md)
    assert names["firmware"] == names["standin"]
    assert {"alarm.heading.missing", "alarm.heading.missing.cleared"} <= set(names["firmware"])


# --- controller = "ardupilot-auto": the firmware's own navigation ----------------------------------

@pytest.fixture(scope="module")
def auto_run(tmp_path_factory) -> dict:
    """The bundled route under ArduPilot's AUTO (whole route), its summary and log."""
    log = tmp_path_factory.mktemp("sitl-auto") / "auto.mcap"
    done = hil("sim", "--autopilot", "ardupilot", "--controller", "ardupilot-auto", "--json",
               "--no-plots", "--log", str(log))
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


@needs_firmware
def test_under_ardupilot_auto_the_firmware_steers_and_the_log_holds_its_commands(auto_run):
    names = [message["name"] for _topic, _t, message in read_messages(auto_run["log"], ["/events"])]
    assert "sitl.mission_uploaded" in names and "sitl.auto" in names
    control, state = rudders(auto_run["log"])
    assert {message["controller"] for _topic, _t, message in read_messages(auto_run["log"], ["/control"])} \
        == {"ardupilot-auto"}
    assert max(abs(rudder) for _t, rudder in control) > 1.0      # the firmware's rudder, not zero
    assert len(state) > 0.5 * auto_run["sim_seconds"] * 10     # SERVO_OUTPUT_RAW asked at 10 Hz
    assert not [alarm for alarm in auto_run["alarms"] if alarm["name"].startswith("alarm.actuator")]


SETTLE_S = 20.0
"""Route time after which the firmware's EKF has followed the plant's release (s)."""


def firmware_against_truth(log: str) -> list[tuple[float, float, float, float]]:
    """Per /firmware/estimate record: its distance from /sim/truth (m) at the nearest tick, the
    difference of ψ (deg, wrapped) and of u (m/s), and its time (s of the route)."""
    truth = [(t, message) for _topic, t, message in read_messages(log, ["/sim/truth"])]
    times = [t for t, _message in truth]
    differences = []
    for _topic, t, firmware in read_messages(log, ["/firmware/estimate"]):
        i = min(bisect.bisect_left(times, t), len(times) - 1)
        i = min((i - 1, i), key=lambda j: abs(times[j] - t)) if i > 0 else i
        actual = truth[i][1]
        differences.append((math.hypot(firmware["x_m"] - actual["x_m"], firmware["y_m"] - actual["y_m"]),
                            abs((firmware["psi_deg"] - actual["psi_deg"] + 180.0) % 360.0 - 180.0),
                            abs(firmware["u_m_s"] - actual["u_m_s"]), (t - times[0]) / 1e9))
    return differences


@needs_firmware
def test_the_auto_log_holds_the_firmwares_own_estimate_within_metres_and_degrees_of_the_truth(auto_run):
    differences = firmware_against_truth(auto_run["log"])
    # Rover streams GLOBAL_POSITION_INT and ATTITUDE to serial0 at about 1 Hz (its SR0_ defaults)
    assert len(differences) > 0.5 * auto_run["sim_seconds"]
    assert max(d[0] for d in differences) < 3.0, max(differences)
    assert max(d[1] for d in differences) < 5.0, max(differences, key=lambda d: d[1])
    # the plant is released at its initial speed (0.8 m/s) from rest: the EKF's velocity takes
    # some 10 s to follow (measured: 0.6 m/s at 2 s, 1.19 at 4 s, within 0.03 at 11 s)
    settled = [d for d in differences if d[3] > SETTLE_S]
    assert max(d[2] for d in settled) < 0.3, max(settled, key=lambda d: d[2])


@needs_firmware
def test_ardupilot_auto_sails_the_bundled_route_to_its_last_waypoint_and_hil_report_reads_it(auto_run):
    assert auto_run["finished"] and auto_run["legs_completed"] == auto_run["legs_total"] == 3
    done = hil("report", auto_run["log"], "--json", "--no-plots")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert set(TABLE_7) <= set(report["indices"]) and report["indices"]["rudder_travel_deg_min"] > 0
