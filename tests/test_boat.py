"""The real-time gateway end to end: real pseudo-terminals, UDP on 127.0.0.1, the stand-in MAVLink
vehicle as the actuator board, no mocks.

One 30 s `hil run --sim` subprocess sails a 60 m leg in the background (the session's, shared with
tests/test_viewers.py, which watches its live view: tests/shared_sail.py; started when the module
starts, if test_viewers.py has not started it); the unplug test (in-process) and the SIGTERM test
(a second subprocess) run meanwhile, and the tests that read the 30 s run's logs wait for it. Every
wait has a deadline; nothing asserts how fast anything ran, only what the logs hold, so a loaded
machine makes the file slower, not red.
"""
from __future__ import annotations

import dataclasses
import json
import signal
import socket
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from drivers.calibration import ActuatorCalibration
from hil.config.devices import devices_toml, load_devices
from hil.config.mission import load_mission
from hil.log.mcaplog import read_messages
from hil.report.run_report import load_run, summarize
from hil.run.boat import BoatRun
from hil.run.lockstep import run_lockstep
from hil.run.standins import plan_from_devices
from shared_sail import SAIL_SECONDS
from support import (
    SHORT_LEG_MISSION,
    free_port,
    hil_popen,
    run_beside,
    standins_running,
    wait_run_time,
    wait_until,
)

INDEX_NAMES = ("v_E", "r_E", "psi_E", "e_yE", "delta_E")
HARDWARE_INDICES = ("rudder_travel_deg_min", "heading_overshoot_deg", "cross_track_settled_m")

MISSION = SHORT_LEG_MISSION


def topic_arrays(path: Path, topic: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rows = [(t, m) for _, t, m in read_messages(path, [topic])]
    assert rows, f"no {topic} in {path}"
    times = np.array([t for t, _ in rows], dtype=float) * 1e-9
    return times, {key: np.array([m[key] for _, m in rows]) for key, value in rows[0][1].items()
                   if isinstance(value, (int, float))}


def propeller_commands(truth: Path) -> int:
    """How many commands with the propeller turning the stand-in's truth log holds so far (the
    log is still being written: its whole chunks are read through a recovered copy)."""
    from hil.log.recover import recover_log

    try:
        copy = recover_log(truth, truth.with_name("probe-recovered.mcap")).output
        return sum(m["propeller_cmd"] > 0.0 for _, _, m in read_messages(copy, ["/standin/command"]))
    except Exception:  # noqa: BLE001 - no whole chunk yet: nothing known to be sailing
        return 0


def events(path: Path) -> list[tuple[int, str, str]]:
    return [(t, m["name"], m["message"]) for _, t, m in read_messages(path, ["/events"])]


@pytest.fixture(autouse=True)
def _sail_started(request):
    """The session's 30 s `hil run --sim` (tests/shared_sail.py) started by this file's first
    realtime test, so that it sails while the unplug and SIGTERM tests run."""
    if request.node.get_closest_marker("realtime") is not None:
        request.getfixturevalue("short_leg_sail")


@pytest.fixture
def sail(short_leg_sail):
    """The session's 30 s sail; summary() waits for its end."""
    return short_leg_sail


# --- meanwhile: unplugging and SIGTERM ------------------------------------------------------------

def write_devices(workdir: Path, port: int) -> Path:
    path = workdir / "devices.toml"
    path.write_text(devices_toml(f"{workdir / 'dgps'}?baud=38400", f"{workdir / 'gyro'}?baud=38400",
                                 f"udpout:127.0.0.1:{port}", realtime_priority=0))
    return path


@pytest.mark.realtime
def test_unplugging_a_pty_mid_run_never_stops_the_loop(tmp_path):
    """The DGPS pty closed for 1 s and reopened behind the same symlink, at the gateway level: the
    reader reconnects, the loop ticks through the outage, and both the driver's events and the
    gateway's failsafe events are logged in order."""
    mission = load_mission(_write(tmp_path / "m.toml", MISSION))
    devices = load_devices(write_devices(tmp_path, free_port(socket.SOCK_DGRAM)))
    with standins_running(mission, plan_from_devices(devices)) as standins:
        boat = BoatRun(mission, devices, tmp_path / "unplug.mcap", mode="test")
        unplugged_at: list[float] = []

        def unplug_and_replug() -> None:
            wait_until(lambda: boat.status().leg is not None, "the gateway estimating")
            standins.unplug("dgps")
            unplugged_at.append(boat.run_clock())
            wait_until(lambda: "dgps" in boat.alarms, "the gateway seeing the DGPS lost")
            wait_run_time(boat, 1.0, "a second of ticks through the outage")
            standins.replug("dgps")

        result = run_beside(boat, unplug_and_replug, 8.0, join_s=25.0)
    assert unplugged_at, "the pty was never unplugged"
    names = [name for _, name, _ in events(result.log_path)]
    sequence = [n for n in names if n in ("dgps.lost", "failsafe.transport_lost", "dgps.reopened",
                                          "failsafe.transport_reopened")]
    assert sequence == ["dgps.lost", "failsafe.transport_lost", "dgps.reopened",
                        "failsafe.transport_reopened"], names
    times = {name: t for t, name, _ in events(result.log_path)}
    loop_t, loop = topic_arrays(result.log_path, "/loop")
    # the loop never stopped: ticks all through the outage, never a gap of 10 periods
    assert np.max(np.diff(loop_t)) < 1.0
    lost_s, reopened_s = times["dgps.lost"] * 1e-9, times["dgps.reopened"] * 1e-9
    assert np.sum((loop_t > lost_s) & (loop_t < reopened_s)) >= 5
    nmea_t, _ = topic_arrays(result.log_path, "/dgps/nmea")
    assert np.sum(nmea_t > reopened_s) >= 3, "no DGPS sentences after the reopen"
    assert result.ticks == loop["tick"].size and result.stopped_by == "duration"


@pytest.mark.realtime
def test_sigterm_mid_run_commands_midships_and_stop_and_closes_the_log(tmp_path):
    mission_path = _write(tmp_path / "short.toml", MISSION)
    log, truth = tmp_path / "term.mcap", tmp_path / "term-truth.mcap"
    process = hil_popen("run", str(mission_path), "--sim", "--duration", "60", "--json",
                        "--no-plots", "--log", str(log), cwd=tmp_path)
    try:
        wait_until(lambda: truth.exists() and log.exists(), "both logs opened", 60.0)
        # let it sail: guidance starts after the first fix and heading; the stand-in's truth log
        # (written as it goes, recoverable) shows the propeller commands it took
        wait_until(lambda: propeller_commands(truth) >= 20, "the stand-in boat sailing for 2 s",
                   60.0, poll_s=0.5)
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=60.0)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 128 + signal.SIGTERM, err
    summary = json.loads(out)
    assert summary["stopped_by"] == "SIGTERM"
    assert summary["sim_seconds"] < 60.0
    with open(log, "rb") as stream:  # finished properly: summary section and footer present
        assert make_reader(stream).get_summary().statistics.message_count > 100
    overrides = [m for _, _, m in read_messages(log, ["/mavlink/out"])
                 if m["mavpackettype"] == "RC_CHANNELS_OVERRIDE"]
    cal = ActuatorCalibration()
    steering, throttle = f"chan{cal.rudder.channel}_raw", f"chan{cal.throttle.channel}_raw"
    assert any(m[throttle] > cal.throttle.trim_us for m in overrides), "it never sailed"
    # the last commands sent: rudder and throttle at trim (midships, propeller stop) until the
    # feedback confirmed them, then the two overrides released (0: back to the RC radio)
    releases = [m for m in overrides if (m[steering], m[throttle]) == (0, 0)]
    assert releases and overrides[-len(releases):] == releases
    last = overrides[-len(releases) - 1]
    assert (last[steering], last[throttle]) == (cal.rudder.trim_us, cal.throttle.trim_us)
    assert "mavlink.overrides_released" in [name for _, name, _ in events(log)]
    stop_events = [text for _, name, text in events(log) if name == "gateway.stop"]
    assert len(stop_events) == 1 and "SIGTERM" in stop_events[0]
    # and the stand-in boat took them: its last command is midships, stop
    commands = [m for _, _, m in read_messages(truth, ["/standin/command"])]
    assert (commands[-1]["rudder_cmd_deg"], commands[-1]["propeller_cmd"]) == (0.0, 0.0)


def test_bad_devices_file_gets_one_line_and_status_2(tmp_path):
    mission_path = _write(tmp_path / "short.toml", MISSION)
    bad = _write(tmp_path / "bad.toml", '[dgps]\nendpoint = "/dev/ttyUSB0?baud=fast"\n')
    done = subprocess.run([sys.executable, "-m", "hil.cli", "run", str(mission_path), "--devices",
                           str(bad)], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"hil: error: {bad}: dgps.endpoint: bad endpoint '/dev/ttyUSB0?baud=fast': baud must be a "
        "positive whole number, not 'fast'"]
    for args, fragment in ((("run", str(mission_path)), "--devices FILE"),
                           (("run", "--devices", str(bad)), "MISSION is required"),
                           (("run", "--sim", "--devices", str(bad)), "not allowed with")):
        done = subprocess.run([sys.executable, "-m", "hil.cli", *args], cwd=tmp_path,
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2 and fragment in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1


@pytest.mark.realtime
def test_lockstep_and_real_time_indices_agree_within_the_noise(sail, tmp_path):
    """Tolerance from the noise itself: the same mission in lockstep with 8 sensor-noise seeds
    gives each index a seed-to-seed standard deviation; the real-time run (seed 7, over the wire)
    must lie within 3 of those of the lockstep run with the same seed. (From short runs: the
    real-time/lockstep differences were 0.01-1.1 sigma, the largest in delta_E and psi_E, from the
    stand-in's 20 ms sentence timing and the gateway's ticks not being on the sensors' grid.)"""
    mission = load_mission(sail.mission_path)
    def lockstep(seed: int) -> dict[str, float]:
        changed = dataclasses.replace(mission, sim=dataclasses.replace(mission.sim, seed=seed))
        log = run_lockstep(changed, tmp_path / f"seed{seed}.mcap", duration_s=SAIL_SECONDS).log_path
        return summarize(load_run(log))["indices"]
    same_seed = lockstep(mission.sim.seed)
    spread = np.array([[lockstep(seed)[name] for name in INDEX_NAMES] for seed in range(1, 9)])
    sigma = spread.std(axis=0, ddof=1)
    real_time = sail.summary()["indices"]   # computed meanwhile in the background
    for name, s in zip(INDEX_NAMES, sigma):
        assert abs(real_time[name] - same_seed[name]) <= 3.0 * s, (name, real_time[name],
                                                                   same_seed[name], s)


# --- the 30 s sail ----------------------------------------------------------------------------------

@pytest.mark.realtime
def test_sim_run_logs_raw_nmea_mavlink_both_ways_and_every_tick(sail):
    summary = sail.summary()
    assert summary["stopped_by"] == "duration" and summary["mission"] == "short-leg"
    assert summary["sim_seconds"] == pytest.approx(SAIL_SECONDS, abs=0.2)
    assert summary["rejected_sentences"] == {}
    assert set(summary["indices"]) == set(INDEX_NAMES + HARDWARE_INDICES) == set(summary["indices_truth"])
    counts: Counter[str] = Counter()
    kinds: dict[str, Counter[str]] = {"/dgps/nmea": Counter(), "/gyro/nmea": Counter(),
                                      "/mavlink/in": Counter(), "/mavlink/out": Counter()}
    for topic, _, message in read_messages(sail.log):
        counts[topic] += 1
        if topic.endswith("/nmea"):
            kinds[topic][message["sentence"][3:6]] += 1
        elif topic in ("/mavlink/in", "/mavlink/out"):  # all types; /mavlink/in/<TYPE> has each
            kinds[topic][message["mavpackettype"]] += 1
    assert {"GGA", "RMC", "GST"} <= set(kinds["/dgps/nmea"])
    assert {"THS", "HDT", "ROT"} <= set(kinds["/gyro/nmea"])
    ticks = counts["/control"]
    assert counts["/loop"] == ticks == summary["loop"]["ticks"]
    # a command every tick once the vehicle is pinned (none goes out before), heartbeats both ways,
    # feedback back (the stop is now confirmed in a tick or two, so its repeats no longer make up
    # for the ticks before the pin)
    pinned_ns = next(t for t, name, _ in events(sail.log) if name == "mavlink.vehicle_pinned")
    ticks_pinned = sum(1 for _, t, _ in read_messages(sail.log, ["/control"]) if t > pinned_ns)
    assert kinds["/mavlink/out"]["RC_CHANNELS_OVERRIDE"] >= ticks_pinned
    assert kinds["/mavlink/out"]["HEARTBEAT"] >= 10 and kinds["/mavlink/in"]["HEARTBEAT"] >= 10
    assert kinds["/mavlink/in"]["SERVO_OUTPUT_RAW"] >= 0.5 * ticks
    assert counts["/actuators/state"] >= 0.5 * ticks
    assert counts["/estimate"] > 0.8 * ticks and counts["/guidance"] == counts["/estimate"]
    names = [name for _, name, _ in events(sail.log)]
    assert "mavlink.link_up" in names and "gateway.scheduling" in names
    assert "alarm.actuator.link_lost" not in names and "failsafe.transport_lost" not in names


def fix_delays(path: Path, latency_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per GGA in a gateway log: its arrival (s, the log time) and how much later than sampled plus
    the simulated receiver's own latency_s it arrived (s), from the fix's own UTC time: the
    stand-ins' and the gateway's scheduling and the serial line, zero on an ideal machine."""
    arrivals, delays = [], []
    for _, t_ns, message in read_messages(path, ["/dgps/nmea"]):
        fields = message["sentence"].split(",")
        if fields[0][3:6] != "GGA" or not fields[1]:
            continue
        arrival_s = t_ns * 1e-9
        of_day_s = int(fields[1][0:2]) * 3600 + int(fields[1][2:4]) * 60 + float(fields[1][4:])
        sampled_s = arrival_s - (arrival_s - of_day_s) % 86_400.0   # the day of the arrival
        if arrival_s - sampled_s > 43_200.0:
            sampled_s += 86_400.0   # sampled just before midnight UTC, arrived after it
        arrivals.append(arrival_s)
        delays.append(arrival_s - sampled_s - latency_s)
    assert arrivals, f"no GGA in {path}"
    return np.array(arrivals), np.array(delays)


FEEDBACK_WINDOW_S = 0.3
"""How long before its sending a fed-back rudder may have been read (s)."""
RUDDER_PWM_STEP_DEG = 0.0875
"""One PWM step of the stand-in's rudder calibration, in degrees."""


@pytest.mark.realtime
def test_estimate_follows_the_standin_truth(sail):
    """After 10 s of settling, the gateway's estimate of the stand-in's true state, both logs on one
    time axis: position within the DGPS's own 1-sigma (0.5 m per axis; the filter must beat a raw
    fix), heading within the gyro's 0.1 deg, surge speed within 0.15 m/s.

    The estimate at tick t_k is compared with the truth at t_k less the scheduling delay of the
    fixes it rests on (fix_delays: measured per fix from its own UTC time, so a loaded machine that
    delivers the sentences late shifts the comparison instead of failing it); the simulated
    sensors' own latency stays in the error, as on the lake."""
    sail.summary()
    t_est, estimate = topic_arrays(sail.log, "/estimate")
    t_truth, truth = topic_arrays(sail.truth, "/sim/truth")
    assert t_truth[0] < t_est[0] and t_truth[-1] > t_est[-1] - 0.1
    t_fix, delay = fix_delays(sail.log, load_mission(sail.mission_path).sim.dgps.latency_s)
    assert np.all(delay > -0.01), delay.min()   # never before it was sampled (0.01 s UTC field)
    t_matching = t_est - np.interp(t_est, t_fix, delay)
    settled = t_est > t_est[0] + 10.0
    def rms(name):
        error = estimate[name][settled] - np.interp(t_matching[settled], t_truth, truth[name])
        return float(np.sqrt(np.mean(error ** 2)))
    assert rms("x_m") < 0.5 and rms("y_m") < 0.5
    assert rms("psi_deg") < 0.1
    assert rms("u_m_s") < 0.15
    # the fed-back rudder is the stand-in's actual rudder (PWM steps of 0.0875 deg, 0.1 s of motion),
    # taken at when the vehicle sent it: the arrival less how much longer than the quickest
    # feedback it took (the vehicle's own time_usec against the arrival), not at the arrival
    t_state, state = topic_arrays(sail.log, "/actuators/state")
    t_actual, actual = topic_arrays(sail.truth, "/actuators/state")
    t_servo, servo = topic_arrays(sail.log, "/mavlink/in/SERVO_OUTPUT_RAW")
    in_transit = t_servo - servo["time_usec"] * 1e-6
    t_sent = t_state - np.interp(t_state, t_servo, in_transit - in_transit.min())
    # each fed-back rudder is one the stand-in's rudder took within FEEDBACK_WINDOW_S before it was
    # sent (a loaded machine delays the vehicle between reading its rudder and stamping time_usec,
    # and the rudder moves 11.4 deg/s): within two PWM steps of the nearest actual value there
    errors = [np.min(np.abs(value - actual["rudder_deg"][(t_actual >= t - FEEDBACK_WINDOW_S)
                                                         & (t_actual <= t + 0.02)]), initial=np.inf)
              for t, value in zip(t_sent, state["rudder_deg"])]
    assert np.max(errors) < 2 * RUDDER_PWM_STEP_DEG + 0.01, max(errors)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.realtime
def test_replay_of_the_real_time_log_reproduces_its_commands_bit_for_bit(sail, tmp_path):
    """The tick rule (lines stamped in (t_{k-1}, t_k] go to tick k) is replay's rule, so the boat's
    log replays through a fresh gateway to the very same commands."""
    from hil.replay.gateway import load_recorded, replay_gateway

    sail.summary()
    result = replay_gateway(load_recorded(sail.log), tmp_path / "replayed.mcap")
    assert result.ticks == sail.summary()["loop"]["ticks"]
    assert result.identical, (result.max_rudder_difference_deg, result.max_propeller_difference)


@pytest.mark.realtime
def test_a_normal_run_against_the_stand_ins_raises_no_alarm(sail):
    """Issue 22: an operator learns to ignore alarms that every normal run raises. The stand-ins'
    30 s sail (no fault) raises none, its vehicle never says disarmed, and its stop is confirmed."""
    sail.summary()
    events = [m for _, _, m in read_messages(sail.log, ["/events"])]
    names = [e["name"] for e in events]
    assert not [n for n in names if n.startswith("alarm.")], names
    assert "mavlink.stop_unconfirmed" not in names and "mavlink.stop_confirmed" in names
    assert not [e for e in events if e["level"] in ("warning", "error")], events
