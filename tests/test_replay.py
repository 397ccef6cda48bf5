"""Replay of recorded logs: gateway mode bit for bit, the other controller compared on the same data,
sim mode against the recorded truth, wire mode through real ptys, UDP and MAVLink, bad input."""
from __future__ import annotations

import bisect
import json
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from drivers.calibration import ActuatorCalibration
from drivers.mavlink_link import MavlinkActuatorLink
from drivers.transport import LineReader
from hil.base.samples import ActuatorState
from hil.config.mission import load_mission
from hil.core.step import Gateway
from hil.log.mcaplog import LogError, McapLog, read_messages, read_metadata
from hil.log.runmeta import run_metadata
from hil.replay.gateway import load_recorded, replay_gateway
from hil.replay.sim import (
    NomotoParameters,
    compare_tracks,
    fit_percent,
    load_signals,
    nomoto_from_json,
    replay_sim,
)
from hil.replay.wire import WirePlayer, load_wire_recording
from hil.run.intake import Intake
from hil.run.lockstep import run_lockstep
from sim.nomoto import NomotoFirstOrder
from support import free_port, hil, wait_until

DURATION_S = 120.0
# sim/sensors.py DgpsConfig default: 1-sigma of each horizontal axis of the DGPS fix (m)
DGPS_SIGMA_M = 0.5


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """The bundled mission sailed for 120 s with its own controller (LQG)."""
    path = tmp_path_factory.mktemp("replay") / "recorded.mcap"
    run_lockstep(load_mission(), path, duration_s=DURATION_S)
    return path


# -- gateway mode --------------------------------------------------------------------------------
def test_gateway_replay_with_recorded_configuration_is_bit_identical(recorded, tmp_path):
    done = hil("replay", str(recorded), "--mode", "gateway", "--json", "--out",
               str(tmp_path / "again.mcap"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["identical"] is True
    assert report["max_rudder_difference_deg"] == 0.0
    assert report["log"] == str(tmp_path / "again.mcap")
    assert report["ticks"] == round(DURATION_S * 10) + 1
    assert report["comparison"]["recorded"] == report["comparison"]["replayed"]
    # the new log holds the replayed outputs: every /estimate equal to the recorded one, bit for bit
    estimates = [m for _, _, m in read_messages(recorded, ["/estimate"])]
    replayed = [m for _, _, m in read_messages(tmp_path / "again.mcap", ["/estimate"])]
    assert len(estimates) > 1000 and replayed == estimates


def test_other_controller_is_compared_on_the_same_data(recorded, tmp_path):
    done = hil("replay", str(recorded), "--controller", "pdpi", "--json", "--out",
               str(tmp_path / "pdpi.mcap"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["controller"] == {"recorded": "lqg", "replayed": "pdpi"}
    assert report["identical"] is False and report["max_rudder_difference_deg"] > 0.5
    recorded_i, replayed_i = report["comparison"]["recorded"], report["comparison"]["replayed"]
    # same sensor data: the filter's state indices agree, the commanded rudder does not
    for key in ("v_E", "r_E", "psi_E", "e_yE"):
        assert replayed_i[key] == pytest.approx(recorded_i[key], rel=1e-12)
    assert replayed_i["delta_E"] != pytest.approx(recorded_i["delta_E"], rel=0.05)
    controls = {m["controller"] for _, _, m in read_messages(tmp_path / "pdpi.mcap", ["/control"])}
    assert controls == {"pdpi"}
    text = hil("replay", str(recorded), "--controller", "pdpi", "--out", str(tmp_path / "t.mcap"),
               cwd=tmp_path)
    assert "replayed pdpi" in text.stdout and "delta_E" in text.stdout


def test_changed_gain_changes_commands_and_is_reported(recorded, tmp_path):
    recorded_run = load_recorded(recorded)
    mission = load_mission()
    import dataclasses
    changed = dataclasses.replace(mission, rudder_limit_deg=1.0)
    result = replay_gateway(recorded_run, tmp_path / "limited.mcap", mission=changed)
    assert not result.identical
    assert max(abs(r) for r, _ in result.replayed_commands) <= 1.0


# -- sim mode ------------------------------------------------------------------------------------
def test_open_loop_sim_replay_reproduces_the_recorded_track(recorded, tmp_path):
    done = hil("replay", str(recorded), "--mode", "sim", "--json", "--out",
               str(tmp_path / "sim.mcap"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["loop"] == "open" and report["initial_state_from"] == "/sim/truth"
    truth = report["comparison"]["truth"]
    # the recorded commands through the same plant from the recorded true state: the true track
    # again, far inside the sensor noise
    assert truth["track"]["max_deviation_m"] < 0.1 * DGPS_SIGMA_M
    assert truth["heading"]["max_deviation_deg"] < 0.01
    assert truth["track"]["fit_percent"] > 99.9
    # and the gateway's estimate is within the DGPS noise of it
    estimate = report["comparison"]["estimate"]
    assert estimate["track"]["rms_deviation_m"] < DGPS_SIGMA_M
    assert estimate["track"]["max_deviation_m"] < 4 * DGPS_SIGMA_M
    assert Path(report["plots"][0]).stat().st_size > 10_000


def test_closed_loop_and_nomoto_plant(recorded, tmp_path):
    signals = load_signals(recorded)
    closed = replay_sim(signals, tmp_path / "closed.mcap", loop="closed", plots=False)
    # same mission, seed and initial state: the lockstep run again
    assert closed.comparison["truth"]["track"]["max_deviation_m"] < 1e-6
    other = replay_sim(signals, tmp_path / "pdpi.mcap", loop="closed", plots=False,
                       mission=signals.mission.with_controller("pdpi"))
    assert other.comparison["truth"]["track"]["max_deviation_m"] > 1e-3
    # a Nomoto yaw model K, T of the simulator's linearization; a wrong-signed K turns the wrong way
    nomoto = replay_sim(signals, tmp_path / "nomoto.mcap", plant="nomoto", plots=False)
    assert nomoto.plant == "nomoto1" and nomoto.nomoto["K_per_s"] < 0
    good = nomoto.comparison["truth"]
    model = NomotoFirstOrder(-nomoto.nomoto["K_per_s"], nomoto.nomoto["T_s"])
    wrong = replay_sim(signals, tmp_path / "wrong.mcap", plant="nomoto", plots=False,
                       nomoto=NomotoParameters(model)).comparison["truth"]
    assert good["track"]["max_deviation_m"] < 1.0
    assert wrong["heading"]["max_deviation_deg"] > 3 * good["heading"]["max_deviation_deg"]
    assert good["yaw_rate"]["fit_percent"] > wrong["yaw_rate"]["fit_percent"] + 20


def test_nomoto_parameters_from_identify_json(tmp_path):
    path = tmp_path / "id.json"
    path.write_text(json.dumps({"model": "nomoto2", "K": -0.022, "T": 41.3, "T1": 48.47,
                                "T2": 5.20, "T3": 12.41, "bias_deg": 0.3, "fit_percent": 97.0}))
    params = nomoto_from_json(path)
    assert params.model.T1_s == 48.47 and params.bias_deg == 0.3
    path.write_text(json.dumps({"model": "nomoto1", "K": -0.02}))
    with pytest.raises(Exception, match="T: must be a finite number"):
        nomoto_from_json(path)


def test_fit_percent_and_comparison_measures():
    t = np.linspace(0.0, 10.0, 101)
    y = np.sin(t)
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    state = {"t_s": t, "x_m": t, "y_m": 0 * t, "psi_deg": 179.0 + t, "r_deg_s": 1.0 + 0 * t}
    shifted = dict(state, y_m=state["y_m"] + 0.3, psi_deg=(state["psi_deg"] + 180.5) % 360 - 180)
    c = compare_tracks(shifted, state)
    assert c["track"]["max_deviation_m"] == pytest.approx(0.3)
    assert c["heading"]["max_deviation_deg"] == pytest.approx(0.5)  # across the ±180° wrap
    assert c["yaw_rate"]["max_deviation_deg_s"] == 0.0


# -- wire mode -----------------------------------------------------------------------------------
def free_udp_port() -> int:
    return free_port(socket.SOCK_DGRAM)


def play_over_the_wire(recording, speed: float) -> tuple:
    """Play the recording into a pty (DGPS) and UDP (gyro) read by the gateway's LineReaders, the
    MAVLink stand-in's feedback sampled from the actuator link meanwhile: (the player's result,
    the (monotonic t_s, source, line) that arrived, the (run time s, rudder_deg) feedback)."""
    arrived: list[tuple[float, str, bytes]] = []
    lock = threading.Lock()
    opened = set()

    def on_line(source):
        def take(t_s: float, line: bytes) -> None:
            with lock:
                arrived.append((t_s, source, line))
        return take

    def on_event(level, name, message):
        if name.endswith(".opened"):
            opened.add(name.split(".")[0])

    gyro_reader = LineReader("udp://127.0.0.1:0", "gyro", on_line("gyro"), on_event).start()
    wait_until(lambda: gyro_reader.local_address is not None, "the UDP reader")
    mav_port = free_udp_port()
    feedback: list[tuple[float, float]] = []
    player = WirePlayer(recording, {"dgps": "pty",
                                    "gyro": f"udpout://127.0.0.1:{gyro_reader.local_address[1]}"},
                        speed=speed, actuators_url=f"udpin:127.0.0.1:{mav_port}")
    link = MavlinkActuatorLink(f"udpout:127.0.0.1:{mav_port}", ActuatorCalibration(),
                               lambda *a: None, lambda *a: None)
    dgps_reader = LineReader(player.endpoints["dgps"], "dgps", on_line("dgps"), on_event)
    try:
        dgps_reader.start()
        link.start()
        link.send_command(0.0, 0.0)
        wait_until(lambda: opened == {"dgps", "gyro"}, "both readers")
        stop = threading.Event()

        def sample_feedback():
            while not stop.wait(0.01):
                state = link.latest_state()
                if state is not None and player.start_monotonic_s is not None:
                    feedback.append((player.run_time(), state.rudder_deg))

        sampler = threading.Thread(target=sample_feedback, daemon=True)
        sampler.start()
        result = player.play(start_delay_s=0.3)
        # the last sentences through the pty and UDP into the readers (their content is checked
        # by the test), and feedback sampled meanwhile
        wait_until(lambda: len(arrived) >= len(recording.sentences), "every sentence to arrive")
        stop.set()
        sampler.join()
    finally:
        dgps_reader.stop()
        gyro_reader.stop()
        link.stop()
        player.close()
    return result, arrived, feedback


def recorded_actuators(run) -> list:
    """(log time ns, message) of each recorded /actuators/state."""
    return [(t, m) for t, _, topic, m in run.inputs if topic == "/actuators/state"]


def estimates_at_recorded_ticks(run, rows, actuators, until_s: float) -> dict:
    """The gateway's (x_m, y_m, psi_deg) estimate at each recorded tick up to until_s (recording
    clock), stepped on rows: the (t_s on the recording's clock, source, line) that arrived."""
    epoch = run.epoch_ns
    gateway, intake, estimates, i, j = Gateway(run.mission), Intake(), {}, 0, 0
    for tick_ns in run.tick_ns:
        t_tick = (tick_ns - epoch) / 1e9
        if t_tick > until_s:
            break
        samples = []
        while i < len(rows) and rows[i][0] <= t_tick:
            sample, _ = intake.receive(rows[i][1], rows[i][0], rows[i][2])
            samples += [sample] if sample is not None else []
            i += 1
        while j < len(actuators) and actuators[j][0] <= tick_ns:
            m = actuators[j][1]
            samples.append(ActuatorState((actuators[j][0] - epoch) / 1e9, m["rudder_deg"],
                                         m["propeller"]))
            j += 1
        for record in gateway.step(t_tick, samples).records:
            if record.topic == "/estimate":
                m = record.message
                estimates[tick_ns] = (m["x_m"], m["y_m"], m["psi_deg"])
    return estimates


def feedback_rudder_errors(feedback, actuators, epoch_ns: int) -> list[float]:
    """Per feedback sample after the first tenth: its distance (deg) to the nearest of the recorded
    rudder angles over the four actuator states up to its time."""
    t_act = [(t - epoch_ns) / 1e9 for t, _ in actuators]
    rudder = [m["rudder_deg"] for _, m in actuators]
    errors = []
    for t_run, value in feedback[len(feedback) // 10:]:
        k = bisect.bisect_right(t_act, t_run) - 1
        window = rudder[max(k - 3, 0):k + 1]
        errors.append(min(abs(value - r) for r in window))
    return errors


@pytest.mark.realtime
def test_wire_replay_reproduces_the_recorded_estimates(recorded):
    """The recorded sentences over a pty (DGPS) and UDP (gyro), 5x faster, into the gateway's own
    LineReader + Intake + Gateway stepped at the recorded ticks (the receive path of `hil run`,
    faster than real time); actuator feedback from the MAVLink stand-in into the actuator link.

    Nothing here asserts how late the wire was: a loaded machine may stall the player for tens of
    ms, which the speed-up stretches on the recording's clock. So the step runs twice on what
    arrived: stamped with the recorded times (what the wire delivered, in order: the recorded
    estimates exactly), and stamped with the arrival times (the wire's timing: inside the DGPS
    noise, however late a loaded machine made it)."""
    speed, recorded_s = 5.0, 30.0
    recording = load_wire_recording(recorded, duration_s=recorded_s)
    result, arrived, feedback = play_over_the_wire(recording, speed)
    assert result.dropped_bytes == 0
    # never ahead of the recording's pace (how close to it a loaded machine keeps is not a test's)
    assert result.wall_seconds >= recorded_s / speed - 0.5, result.max_late_s
    # every recorded sentence arrived, byte for byte, in order per source
    for source in ("dgps", "gyro"):
        sent = [line[:-2] for _, s, line in recording.sentences if s == source]
        got = [line for _, s, line in arrived if s == source]
        assert got == sent
    # arrival stamps back on the recording's clock; then the gateway's step at the recorded ticks
    start, t_first = result.start_monotonic_s, recording.t_first_s
    rows = sorted((t_first + (t - start) * speed, source, line) for t, source, line in arrived)
    run = load_recorded(recorded)
    actuators = recorded_actuators(run)
    estimates = estimates_at_recorded_ticks(run, rows, actuators, t_first + recorded_s)
    recorded_estimates = [(t, m) for _, t, m in read_messages(recorded, ["/estimate"])
                          if t in estimates]
    assert len(recorded_estimates) > 0.8 * recorded_s * run.mission.rate_hz
    # what arrived, each line at its recorded time (got == sent above: the same order per source)
    recorded_times = {source: [t for t, s, _ in recording.sentences if s == source]
                      for source in ("dgps", "gyro")}
    by_source = {source: iter(recorded_times[source]) for source in recorded_times}
    on_time = sorted((next(by_source[source]), source, line)
                     for _, source, line in sorted(arrived, key=lambda row: row[0]))
    exact = estimates_at_recorded_ticks(run, on_time, actuators, t_first + recorded_s)
    assert all(exact[t] == pytest.approx((m["x_m"], m["y_m"], m["psi_deg"]), abs=1e-9)
               for t, m in recorded_estimates)
    position = np.array([np.hypot(m["x_m"] - estimates[t][0], m["y_m"] - estimates[t][1])
                         for t, m in recorded_estimates])
    heading = np.array([abs((m["psi_deg"] - estimates[t][2] + 180) % 360 - 180)
                        for t, m in recorded_estimates])
    # The DGPS's 0.1 s latency puts its sentences exactly on the tick grid: over the wire any
    # lateness (ms of wall time, x5 on the recording's clock) moves a fix to the next tick, so
    # that estimate lacks its fix for one tick; how many did is the machine's load, not the code's
    # (on an idle machine the median difference is millimetres). All stay inside the DGPS noise.
    assert np.sqrt(np.mean(position ** 2)) < 0.25 * DGPS_SIGMA_M
    assert position.max() < DGPS_SIGMA_M and heading.max() < 0.2
    # the stand-in served the recorded rudder: within a PWM step (0.09 deg) and the rudder's motion
    # over the feedback's delay
    assert len(feedback) > 50
    errors = feedback_rudder_errors(feedback, actuators, run.epoch_ns)
    assert np.median(errors) < 0.1 and max(errors) < 0.5
    assert result.commands_received > 0


# -- bad input -----------------------------------------------------------------------------------
def foreign_mcap(path: Path) -> Path:
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros2", library="someone else")
        schema = writer.register_schema("sensor_msgs/msg/Imu", "ros2msg", b"float64 x")
        channel = writer.register_channel("/imu", "cdr", schema)
        for k in range(10):
            writer.add_message(channel, log_time=k * 10**8, data=b"\x00" * 8, publish_time=k * 10**8)
        writer.finish()
    return path


def log_without_sentences(path: Path) -> Path:
    mission = load_mission()
    with McapLog(path, run_metadata(mission, "sim", 0)) as log:
        for k in range(20):
            log.write("/control", k * 10**8, {"controller": "lqg", "rudder_cmd_deg": 0.0,
                                               "propeller_cmd": 0.0})
    return path


@pytest.mark.parametrize("mode", ["gateway", "sim", "wire"])
def test_bad_input_is_one_line_and_status_2(recorded, tmp_path, mode):
    data = recorded.read_bytes()
    half = tmp_path / "half.mcap"
    half.write_bytes(data[: len(data) // 2])
    cases = {half: "truncated MCAP log", foreign_mcap(tmp_path / "foreign.mcap"): "no mission metadata",
             tmp_path / "missing.mcap": "no such file",
             log_without_sentences(tmp_path / "bare.mcap"):
                 {"gateway": "no /dgps/nmea or /gyro/nmea", "sim": "no /estimate or /sim/truth",
                  "wire": "no /dgps/nmea or /gyro/nmea"}[mode]}
    for path, fragment in cases.items():
        if mode == "wire" and fragment == "no mission metadata":
            fragment = "no /dgps/nmea or /gyro/nmea"  # wire mode needs no mission, only sentences
        done = hil("replay", str(path), "--mode", mode, "--start-delay", "0", cwd=tmp_path)
        assert done.returncode == 2, (path, done.stdout)
        assert fragment in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def test_bad_options_are_refused(recorded, tmp_path, capsys):
    from hil.cli.main import main
    for args, fragment in ((("--mode", "wire", "--speed", "0"), "--speed"),
                           (("--mode", "gateway", "--plant", "nomoto"), "apply to --mode sim"),
                           (("--mode", "sim", "--nomoto", "x.json"), "needs --plant nomoto"),
                           (("--mode", "sim", "--plant", "nomoto", "--nomoto", "x.json"),
                            "x.json: no such file"),
                           (("--mode", "sim", "--loop", "closed", "--plant", "nomoto"),
                            "blue-lady plant only"),
                           (("--mode", "wire", "--dgps", "/nonexistent/tty"), "cannot open")):
        assert main(["replay", str(recorded), "--out", str(tmp_path / "x.mcap"), *args]) == 2
        stderr = capsys.readouterr().err
        assert fragment in stderr and len(stderr.strip().splitlines()) == 1, (args, stderr)


def test_load_functions_raise_log_error_for_foreign_files(tmp_path):
    path = foreign_mcap(tmp_path / "foreign.mcap")
    for load in (load_recorded, load_signals):
        with pytest.raises(LogError, match="not a log of this gateway"):
            load(path)


@pytest.mark.realtime
def test_wire_replay_into_the_real_time_run_reproduces_the_recorded_estimates(recorded, tmp_path):
    """10 recorded seconds at the recorded timing into `hil run`'s BoatRun: DGPS over a pty, gyro
    over UDP, actuator feedback from the MAVLink stand-in; its estimates against the recorded ones."""
    boat = pytest.importorskip("hil.run.boat")
    from hil.config.devices import load_devices

    gyro_port, mav_port = free_udp_port(), free_udp_port()
    recording = load_wire_recording(recorded, duration_s=10.0)
    player = WirePlayer(recording, {"dgps": "pty", "gyro": f"udpout://127.0.0.1:{gyro_port}"},
                        actuators_url=f"udpin:127.0.0.1:{mav_port}")
    devices_path = tmp_path / "devices.toml"
    devices_path.write_text(f'[dgps]\nendpoint = "{player.endpoints["dgps"]}"\n'
                            f'[gyro]\nendpoint = "udp://127.0.0.1:{gyro_port}"\n'
                            f'[actuators]\nendpoint = "udpout:127.0.0.1:{mav_port}"\n'
                            '[loop]\nrealtime_priority = 0\n')
    run = boat.BoatRun(load_recorded(recorded).mission, load_devices(devices_path),
                       tmp_path / "boat.mcap")
    boat_t0 = time.monotonic() - run.run_clock()
    played = {}
    playing = threading.Thread(target=lambda: played.update(result=player.play(start_delay_s=0.5)))
    try:
        playing.start()
        outcome = run.run(duration_s=11.0)
        playing.join()
    finally:
        player.close()
    result = played["result"]
    assert result.dropped_bytes == 0 and outcome.ticks > 100
    assert sum(outcome.rejected.values()) == 0 and result.commands_received > 0
    # the boat's run clock mapped onto the recording's: t_rec = t_first + (t0_boat + t − start)
    shift = recording.t_first_s + boat_t0 - result.start_monotonic_s
    epoch = int(read_metadata(recorded)["run"]["epoch_ns"])
    recorded_estimates = {f: np.array(v) for f, v in zip(
        ("t", "x", "y", "psi"), zip(*[((t - epoch) / 1e9, m["x_m"], m["y_m"], m["psi_deg"])
                                      for _, t, m in read_messages(recorded, ["/estimate"])]))}
    boat_rows = list(read_messages(tmp_path / "boat.mcap", ["/estimate"]))
    boat_epoch = int(read_metadata(tmp_path / "boat.mcap")["run"]["epoch_ns"])
    t_rec = np.array([(t - boat_epoch) / 1e9 + shift for _, t, _ in boat_rows])
    keep = (t_rec > recording.t_first_s + 2.0) & (t_rec < recording.t_first_s + 10.0)
    assert keep.sum() > 50
    x = np.interp(t_rec[keep], recorded_estimates["t"], recorded_estimates["x"])
    y = np.interp(t_rec[keep], recorded_estimates["t"], recorded_estimates["y"])
    psi = np.interp(t_rec[keep], recorded_estimates["t"], recorded_estimates["psi"])
    rows = [m for (_, _, m), k in zip(boat_rows, keep) if k]
    position = np.hypot([m["x_m"] for m in rows] - x, [m["y_m"] for m in rows] - y)
    heading = np.abs((np.array([m["psi_deg"] for m in rows]) - psi + 180) % 360 - 180)
    # as in the test above: millimetres, except at a fix that fell on the other side of a tick
    assert np.median(position) < 0.02
    assert np.sqrt(np.mean(position ** 2)) < 0.25 * DGPS_SIGMA_M
    assert position.max() < DGPS_SIGMA_M and heading.max() < 0.1
