"""The Blue Lady as ArduPilot SITL's JSON physics (sim/sitl/, issue 23 parts 1 and 5).

The codec, the lockstep, the UDP server, the process's end and its death with its parent are tested
without the firmware (a stand-in executable where a process is needed). With ``ARDUPILOT_SITL``
naming an ardurover binary, the real firmware sails our plant (tests/sitl_json_session.py, in a
network namespace of its own): EKF on our position, armed in MANUAL, a rudder step by RC override;
and a killed parent leaves no ardurover behind. Without the variable those two are skipped.

These real-binary tests run against the wall clock (SITL paces itself by ``--speedup``): they are
marked ``realtime`` (tests/conftest.py), so they never run beside another real-time test.
"""
from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from hil.base.frames import LocalFrame, rotation_body_to_ned
from sim.plant import BlueLadyPlant, PlantState
from sim.sitl.firmware import (
    ENVIRONMENT_VARIABLE,
    FirmwareNotFound,
    SitlConfig,
    SitlProcess,
    firmware_path,
    free_instance,
    instance_is_free,
)
from sim.sitl.outputs import (
    BLUE_LADY_PARM,
    ParameterError,
    ServoOutputs,
    parse_parameters,
    read_parameter_files,
)
from sim.sitl.physics import NEW_FRAME, RESEND, RESTART, LockstepPhysics
from sim.sitl.protocol import (
    ARDUPILOT_M_PER_DEG,
    GRAVITY_M_S2,
    SERVO_PACKET,
    PacketError,
    ServoPacket,
    ardupilot_position_m,
    instance_ports,
    parse_servo_packet,
    servo_packet,
    sitl_state,
    state_reply,
)
from sim.sitl.server import PhysicsServer, bind_free_instance
from support import wait_until

SESSION = Path(__file__).with_name("sitl_json_session.py")
SITL = os.environ.get(ENVIRONMENT_VARIABLE)
_firmware_present = pytest.mark.skipif(not (SITL and Path(SITL).is_file()),
                                       reason=f"no ArduPilot SITL binary (${ENVIRONMENT_VARIABLE} not set)")


def needs_firmware(test):
    """Skipped without the firmware; with it, a real-time test (it runs against SITL's pace)."""
    return pytest.mark.realtime(_firmware_present(test))


def blue_lady_outputs() -> ServoOutputs:
    return ServoOutputs.from_parameters(read_parameter_files([BLUE_LADY_PARM]))


def packet_of(steer_us: int, throttle_us: int, count: int = 0, rate_hz: int = 400) -> ServoPacket:
    return parse_servo_packet(servo_packet(rate_hz, count, [steer_us, 1500, throttle_us, 1500]))


# -- SITL's parser, as SIM_JSON.cpp reads a reply (strstr for the section and the key, then the
#    value right after `"key":`, vectors with sscanf("[%lf, %lf, %lf]")) --------------------------

NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
VECTOR = re.compile(rf"\[\s*({NUMBER})\s*,\s*({NUMBER})\s*,\s*({NUMBER})\s*\]")


def sitl_parse(line: str) -> dict[str, tuple[float, ...]]:
    """The values SITL reads from one reply line; KeyError/ValueError where SITL would fail."""
    values = {}
    for section, key in (("", "timestamp"), ("imu", "gyro"), ("imu", "accel_body"), ("", "position"),
                         ("", "attitude"), ("", "velocity")):
        start = line.index(section) + len(section) + 1 if section else 1
        at = line.index(key, start) + len(key) + 2
        if key == "timestamp":
            values[key] = (float(re.match(NUMBER, line[at:]).group(0)),)
            continue
        match = VECTOR.match(line, at)
        if match is None:
            raise ValueError(f"sscanf fails on {key}: {line[at:at + 30]!r}")
        values[key] = tuple(float(group) for group in match.groups())
    return values


# -- packet ------------------------------------------------------------------------------------

def test_servo_packet_is_40_bytes_magic_rate_count_and_16_pwm():
    datagram = servo_packet(400, 123456, [1100, 1200, 1300] + [1500] * 13)
    assert len(datagram) == SERVO_PACKET.size == 40
    assert datagram[:2] == (18458).to_bytes(2, "little")
    packet = parse_servo_packet(datagram)
    assert (packet.frame_rate_hz, packet.frame_count) == (400, 123456)
    assert packet.pwm_of(1) == 1100 and packet.pwm_of(3) == 1300 and packet.pwm_of(16) == 1500


@pytest.mark.parametrize("datagram, why", [
    (servo_packet(400, 1, [1500] * 16)[:39], "39 bytes"),
    (servo_packet(400, 1, [1500] * 16) + b"\0" * 32, "72 bytes"),
    ((1234).to_bytes(2, "little") + servo_packet(400, 1, [1500] * 16)[2:], "magic 1234"),
    (servo_packet(0, 1, [1500] * 16), "frame rate 0")])
def test_what_is_not_a_servo_packet_is_refused(datagram, why):
    with pytest.raises(PacketError):
        parse_servo_packet(datagram)


def test_instance_ports_shift_by_ten_per_instance_as_measured():
    assert instance_ports(0) == (5760, 9002)
    assert instance_ports(1) == (5770, 9012)          # ardurover -I 1: serial0 5770, JSON 9012
    with pytest.raises(ValueError):
        instance_ports(-1)


# -- servo outputs → rudder and propeller ------------------------------------------------------------

@pytest.mark.parametrize("steer_us, rudder_deg", [(1500, 0.0), (2000, -35.0), (1000, 35.0),
                                                  (1787, -20.09), (1250, 17.5), (2200, -35.0)])
def test_steering_output_through_servo1_calibration_is_the_rudder_with_the_project_sign(steer_us, rudder_deg):
    # SERVO1 1000/1500/2000: above trim Rover steers to starboard, the project's δ < 0 (bow to starboard)
    rudder, _ = blue_lady_outputs().commands(packet_of(steer_us, 1500))
    assert rudder == pytest.approx(rudder_deg, abs=0.005)


@pytest.mark.parametrize("throttle_us, propeller", [(1500, 0.0), (2000, 700.0), (1750, 350.0), (1000, 0.0)])
def test_throttle_output_through_servo3_calibration_is_the_propeller_command(throttle_us, propeller):
    _, command = blue_lady_outputs().commands(packet_of(1500, throttle_us))
    assert command == pytest.approx(propeller)


def test_outputs_follow_the_parameters_channel_trim_and_reversal():
    parameters = parse_parameters("SERVO1_FUNCTION 0\nSERVO2_FUNCTION 26\nSERVO2_MIN 1100\n"
                                  "SERVO2_TRIM 1400\nSERVO2_MAX 1900\nSERVO2_REVERSED 1\n"
                                  "SERVO3_FUNCTION 0\nSERVO4_FUNCTION,70  # throttle on 4\n")
    outputs = ServoOutputs.from_parameters(parameters)
    assert (outputs.steering_output, outputs.throttle_output) == (2, 4)
    packet = parse_servo_packet(servo_packet(400, 0, [2000, 1900, 2000, 1500]))
    rudder, propeller = outputs.commands(packet)
    assert rudder == pytest.approx(35.0)      # reversed: the top of the range turns the bow to port
    assert propeller == 0.0                   # output 4 at trim; output 3 (2000) is not the throttle
    trim = parse_servo_packet(servo_packet(400, 0, [1500, 1400, 1500, 1500]))
    assert outputs.commands(trim) == (0.0, 0.0)


def test_no_pulse_reads_as_trim_not_as_the_end_of_the_range():
    assert blue_lady_outputs().commands(packet_of(0, 0)) == (0.0, 0.0)


def test_parameters_without_a_steering_output_or_with_a_bad_line_are_refused():
    with pytest.raises(ParameterError, match="26"):
        ServoOutputs.from_parameters({"SERVO1_FUNCTION": 0})
    with pytest.raises(ParameterError, match="x.parm:2"):
        parse_parameters("FRAME_CLASS 2\nWP_RADIUS five\n", "x.parm")


def test_the_rc_inputs_of_the_parameter_file_are_the_gateways_command_calibration():
    calibration = blue_lady_outputs().calibration
    assert (calibration.rudder.channel, calibration.rudder.dead_zone_us) == (1, 30)
    assert (calibration.throttle.channel, calibration.throttle.min_us,
            calibration.throttle.max_us) == (3, 1000, 2000)
    parameters = read_parameter_files([BLUE_LADY_PARM])
    assert parameters["WP_PIVOT_ANGLE"] == 0 and parameters["FRAME_CLASS"] == 2


# -- the reply ---------------------------------------------------------------------------------

def test_the_reply_is_one_compact_line_between_newlines_that_sitls_parser_reads_back():
    state = sitl_state(12.345678901, 3.5, -7.25, math.radians(-135.0), 0.5, -0.01, -0.002, 1e-05, -3e-4)
    reply = state_reply(state)
    assert reply.startswith(b"\n{") and reply.endswith(b"}\n") and reply.count(b"\n") == 2
    assert b": " not in reply and b", " not in reply
    values = sitl_parse(reply.decode().strip())
    assert values["timestamp"] == (12.345678901,)
    assert values["position"] == (3.5, -7.25, 0.0)
    assert values["attitude"] == pytest.approx((0.0, 0.0, math.radians(-135.0)))
    assert values["gyro"] == (0.0, 0.0, -0.002)
    assert values["accel_body"] == pytest.approx(state.accel_body_m_s2)
    assert values["velocity"] == pytest.approx(state.velocity_ned_m_s)


def test_the_parser_stand_in_refuses_what_sitl_refuses():
    # guards the test above: a space after the colon leaves sscanf's "[" unmatched
    with pytest.raises(ValueError):
        sitl_parse('{"timestamp":1.0,"imu":{"gyro": [0,0,0],"accel_body":[0,0,-9.8]},'
                   '"position":[0,0,0],"attitude":[0,0,0],"velocity":[0,0,0]}')


def test_a_non_finite_state_is_refused_rather_than_sent():
    with pytest.raises(ValueError):
        state_reply(sitl_state(1.0, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


# -- frames ------------------------------------------------------------------------------------

def test_at_rest_the_accelerometer_reads_minus_g_and_heading_is_ned_yaw():
    state = sitl_state(0.0, 1.0, 2.0, math.radians(90.0), 0.0, 0.0, 0.0, 0.0, 0.0)
    assert state.accel_body_m_s2 == (0.0, 0.0, -GRAVITY_M_S2)
    assert state.attitude_rad[2] == pytest.approx(math.pi / 2)       # bow east: yaw +90°
    assert state.position_ned_m == (1.0, 2.0, 0.0)


def test_heading_east_surging_is_velocity_east_and_a_starboard_turn_is_positive_gyro_z():
    state = sitl_state(0.0, 0.0, 0.0, math.radians(90.0), 1.0, 0.0, 0.01, 0.0, 0.0)
    assert state.velocity_ned_m_s == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)
    assert state.gyro_rad_s == (0.0, 0.0, 0.01)
    assert state.accel_body_m_s2[1] == pytest.approx(0.01)          # centripetal, towards starboard


def test_accel_body_is_the_derivative_of_the_ned_velocity_seen_in_the_body():
    # a turning, accelerating plant: a_body = R(ψ)ᵀ dv_ned/dt (finite difference of the replies)
    plant = BlueLadyPlant(initial=PlantState(u_m_s=0.3, psi_rad=0.4, propeller=400.0, rudder_deg=-30.0))
    physics = LockstepPhysics(lambda: plant, blue_lady_outputs())
    plant.set_command(-30.0, 400.0)
    plant.advance(20.0)
    h = 1e-3
    before = physics.sitl_state()
    plant.advance(h)
    after = physics.sitl_state()
    mid = physics.sitl_state()
    a_ned = [(after.velocity_ned_m_s[i] - before.velocity_ned_m_s[i]) / h for i in range(2)]
    a_body = rotation_body_to_ned(mid.attitude_rad[2])[:2, :2].T @ a_ned
    assert abs(mid.gyro_rad_s[2]) > 1e-3 and abs(a_body[1]) > 1e-4
    assert mid.accel_body_m_s2[0] == pytest.approx(a_body[0], rel=0.02, abs=1e-5)
    assert mid.accel_body_m_s2[1] == pytest.approx(a_body[1], rel=0.02, abs=1e-5)


def test_sitl_told_the_warped_position_reports_localframes_latitude_and_longitude():
    frame = LocalFrame(53.5960, 19.5630)
    for north_m, east_m in ((0.0, 0.0), (1000.0, 1000.0), (-2500.0, 300.0), (40.0, -3000.0)):
        told_north, told_east = ardupilot_position_m(frame, north_m, east_m)
        # ArduPilot's Location::offset: spherical metres per degree, longitude at the mid-latitude
        lat = 53.5960 + told_north / ARDUPILOT_M_PER_DEG
        lon = 19.5630 + told_east / (ARDUPILOT_M_PER_DEG * math.cos(math.radians(0.5 * (lat + 53.5960))))
        assert (lat, lon) == pytest.approx(frame.to_geodetic(north_m, east_m), abs=1e-10)   # ~1 cm
    assert ardupilot_position_m(frame, 0.0, 1000.0)[1] - 1000.0 == pytest.approx(-2.18, abs=0.01)


def test_the_physics_tells_sitl_the_mapped_position_and_keeps_the_truth():
    physics = LockstepPhysics(lambda: BlueLadyPlant(initial=PlantState(north_m=10.0, east_m=20.0)),
                              blue_lady_outputs(), position_for_sitl=lambda n, e: (2 * n, 3 * e))
    physics.answer(packet_of(1500, 1500))
    assert physics.latest.state.position_ned_m[:2] == pytest.approx((20.0, 60.0), abs=1e-3)
    assert (physics.latest.truth.north_m,
            physics.latest.truth.east_m) == pytest.approx((10.0, 20.0), abs=1e-3)


# -- lockstep ----------------------------------------------------------------------------------

def test_a_new_frame_steps_the_plant_by_one_over_the_frame_rate_with_the_servo_commands():
    physics = LockstepPhysics(BlueLadyPlant, blue_lady_outputs())
    physics.answer(packet_of(2000, 2000, count=0, rate_hz=400))
    physics.answer(packet_of(2000, 2000, count=1, rate_hz=200))
    assert physics.timestamp_s == pytest.approx(1 / 400 + 1 / 200)
    assert physics.latest.rudder_cmd_deg == pytest.approx(-35.0)
    assert physics.latest.propeller_cmd == pytest.approx(700.0)
    assert physics.latest.truth.rudder_deg == pytest.approx(-11.4 * physics.timestamp_s)   # rate limit
    assert physics.frames == 2


def test_a_resend_gets_the_same_reply_and_the_plant_does_not_move():
    physics = LockstepPhysics(BlueLadyPlant, blue_lady_outputs())
    first = physics.answer(packet_of(1500, 1800, count=7))
    t_s = physics.timestamp_s
    assert physics.classify(packet_of(1500, 1800, count=7)) == RESEND
    assert physics.answer(packet_of(2000, 2000, count=7)) == first
    assert (physics.timestamp_s, physics.resends, physics.frames) == (t_s, 1, 1)


def test_a_count_that_jumps_back_restarts_the_plant_and_its_clock():
    made = []

    def make_plant():
        made.append(BlueLadyPlant(initial=PlantState(u_m_s=0.5, propeller=230.8)))
        return made[-1]
    physics = LockstepPhysics(make_plant, blue_lady_outputs())
    for count in range(100):
        physics.answer(packet_of(1500, 1665, count=count))
    assert physics.timestamp_s == pytest.approx(0.25)
    assert physics.classify(packet_of(1500, 1500, count=0)) == RESTART
    reply = physics.answer(packet_of(1500, 1500, count=0))
    assert (len(made), physics.restarts) == (2, 1)
    assert sitl_parse(reply.decode().strip())["timestamp"] == (pytest.approx(1 / 400),)
    assert physics.classify(packet_of(1500, 1500, count=1)) == NEW_FRAME


def test_frames_skipped_ahead_are_counted_and_stepped_once():
    physics = LockstepPhysics(BlueLadyPlant, blue_lady_outputs())
    physics.answer(packet_of(1500, 1500, count=3))
    physics.answer(packet_of(1500, 1500, count=6))
    assert physics.skipped_frames == 2 and physics.timestamp_s == pytest.approx(2 / 400)


# -- the server, on a real UDP socket ----------------------------------------------------------

def test_the_server_answers_each_frame_once_and_drops_a_resend_queued_before_its_reply():
    physics = LockstepPhysics(BlueLadyPlant, blue_lady_outputs())
    server = PhysicsServer(physics, port=0)
    firmware = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    firmware.bind(("127.0.0.1", 0))
    firmware.settimeout(30.0)
    try:
        firmware.sendto(servo_packet(400, 0, [1500] * 4), server.address)
        firmware.sendto(servo_packet(400, 0, [1500] * 4), server.address)   # a resend, already queued
        firmware.sendto(b"not a packet", server.address)
        server.start()
        first = firmware.recv(4096)
        wait_until(lambda: server.stale_resends == 1 and server.bad_packets == 1, "the queued resend dropped")
        firmware.sendto(servo_packet(400, 0, [1500] * 4), server.address)   # our reply was "lost"
        assert firmware.recv(4096) == first
        firmware.sendto(servo_packet(400, 1, [1500] * 4), server.address)
        second = sitl_parse(firmware.recv(4096).decode().strip())
        assert second["timestamp"] == (pytest.approx(2 / 400),)             # no stale reply between
        assert (server.replies, physics.frames, physics.resends) == (3, 2, 1)
    finally:
        firmware.close()
        server.stop()


def test_on_the_host_network_each_server_reserves_its_own_instance():
    physics = LockstepPhysics(BlueLadyPlant, blue_lady_outputs())
    first, first_instance = bind_free_instance(physics, first=120, last=190)
    try:
        second, second_instance = bind_free_instance(physics, first=first_instance, last=190)
        second.stop()
        assert second_instance > first_instance
        assert first.address == ("127.0.0.1", instance_ports(first_instance)[1])
    finally:
        first.stop()


# -- where the firmware comes from, and its process --------------------------------------------

def test_without_the_variable_the_error_names_it(tmp_path):
    with pytest.raises(FirmwareNotFound, match=ENVIRONMENT_VARIABLE):
        firmware_path({})
    text_file = tmp_path / "ardurover"
    text_file.write_text("not a program")
    with pytest.raises(FirmwareNotFound, match="not an executable"):
        firmware_path({ENVIRONMENT_VARIABLE: str(text_file)})
    text_file.chmod(0o755)
    assert firmware_path({ENVIRONMENT_VARIABLE: str(text_file)}) == text_file


def test_an_instance_with_a_port_taken_is_not_free_and_is_skipped():
    instance = free_instance(first=120, last=190)
    _, json_port = instance_ports(instance)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", json_port))
        assert not instance_is_free(instance)
        assert free_instance(first=instance, last=190) > instance


def test_the_command_line_asks_for_the_json_model_home_instance_speedup_and_defaults(tmp_path):
    config = SitlConfig(Path("/bin/ardurover"), defaults=(BLUE_LADY_PARM,), home=(53.596, 19.563, 0.0, 90.0),
                        instance=3, speedup=12.5, rate_hz=200)
    command = config.command(tmp_path / "o.parm")
    assert command[:3] == ["/bin/ardurover", "--model", "JSON:127.0.0.1"]
    assert command[command.index("--home") + 1] == "53.596,19.563,0,90"
    assert command[command.index("-I") + 1] == "3" and command[command.index("--speedup") + 1] == "12.5"
    assert command[command.index("--defaults") + 1] == f"{BLUE_LADY_PARM.resolve()},{tmp_path / 'o.parm'}"
    assert config.all_parameters() == {"SIM_RATE_HZ": 200}


def stubborn_binary(tmp_path: Path) -> Path:
    """A stand-in for ardurover that ignores SIGTERM, as ardurover does once its physics is gone."""
    binary = tmp_path / "stubborn"
    binary.write_text("#!/bin/sh\ntrap '' TERM\nexec sleep 600\n")
    binary.chmod(0o755)
    return binary


def processes_in(directory: Path) -> list[int]:
    """Live (not zombie) processes whose working directory is ``directory``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if os.readlink(entry / "cwd") == str(directory) and \
                    (entry / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                found.append(int(entry.name))
        except OSError:
            continue
    return found


def test_stop_escalates_to_sigkill_when_sigterm_is_ignored(tmp_path):
    sitl = SitlProcess(SitlConfig(stubborn_binary(tmp_path), rate_hz=100), tmp_path / "run", term_wait_s=0.5)
    sitl.start()
    # once it runs sleep, the shell has set its trap: SIGTERM is ignored from then on
    wait_until(lambda: b"sleep" in Path(f"/proc/{sitl.pid}/cmdline").read_bytes(),
               "the stand-in ignoring SIGTERM")
    assert (tmp_path / "run" / "run-overrides.parm").read_text() == "SIM_RATE_HZ 100\n"
    assert sitl.stop() == -signal.SIGKILL
    assert not sitl.running()


ORPHAN_PARENT = """
import sys, time
from pathlib import Path
from sim.sitl.firmware import SitlConfig, SitlProcess
sitl = SitlProcess(SitlConfig(Path(sys.argv[1])), Path(sys.argv[2])).start()
print(sitl.pid, flush=True)
time.sleep(600)
"""


def kill_parent_and_wait_for_no_child(parent: subprocess.Popen, scratch: Path, bound_s: float) -> None:
    child = int(parent.stdout.readline())
    wait_until(lambda: child in processes_in(scratch), "the child running", bound_s)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    wait_until(lambda: not processes_in(scratch), "no process of the run left", bound_s)


def test_a_parent_killed_with_sigkill_leaves_no_child(tmp_path):
    scratch = tmp_path / "run"
    parent = subprocess.Popen([sys.executable, "-c", ORPHAN_PARENT, str(stubborn_binary(tmp_path)),
                               str(scratch)], stdout=subprocess.PIPE, text=True)
    kill_parent_and_wait_for_no_child(parent, scratch, 60.0)


CTRL_C_PARENT = """
import signal
import sys
from pathlib import Path
# Ctrl-C as a terminal's foreground job gets it: a job started in the background (CI's, a shell
# script's &) inherits SIGINT ignored, and Python then installs no KeyboardInterrupt for it
signal.signal(signal.SIGINT, signal.default_int_handler)
from sim.sitl.firmware import SitlConfig, SitlProcess
sitl = SitlProcess(SitlConfig(Path(sys.argv[1])), Path(sys.argv[2]), term_wait_s=0.5).start()
try:
    print(sitl.pid, flush=True)
    sys.stdin.read()
finally:
    sitl.stop()
"""


def test_ctrl_c_reaches_the_parent_only_and_its_stop_ends_the_child(tmp_path):
    scratch = tmp_path / "run"
    parent = subprocess.Popen([sys.executable, "-c", CTRL_C_PARENT, str(stubborn_binary(tmp_path)),
                               str(scratch)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    child = int(parent.stdout.readline())
    wait_until(lambda: b"sleep" in Path(f"/proc/{child}/cmdline").read_bytes(), "the child ignoring SIGTERM")
    assert os.getsid(child) == child != os.getsid(parent.pid)     # a session of its own: not in the group
    os.killpg(parent.pid, signal.SIGINT)            # what a terminal does to its foreground group
    assert parent.wait(60) != 0                     # KeyboardInterrupt, after its finally
    assert not processes_in(scratch)


NAMESPACE_PROBE = """
import socket
from sim.sitl.firmware import enter_private_network
if not enter_private_network():
    print("not permitted")
else:
    server = socket.create_server(("127.0.0.1", 5760))
    client = socket.create_connection(("127.0.0.1", 5760), timeout=5)
    print(sorted(name for _, name in socket.if_nameindex()))
"""


def test_a_private_network_has_only_loopback_up():
    done = subprocess.run([sys.executable, "-c", NAMESPACE_PROBE], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    if done.stdout.strip() == "not permitted":
        pytest.skip("this system permits no network namespace (the host-network fallback is used)")
    assert done.stdout.strip() == "['lo']"


# -- the real firmware ---------------------------------------------------------------------------

@needs_firmware
def test_a_killed_session_leaves_no_ardurover(tmp_path):
    scratch = tmp_path / "orphan"
    parent = subprocess.Popen([sys.executable, str(SESSION), "orphan", str(scratch)], stdout=subprocess.PIPE,
                              text=True, env=dict(os.environ, PYTHONPATH=str(SESSION.parents[1])))
    kill_parent_and_wait_for_no_child(parent, scratch, 120.0)
    assert "ardurover" not in " ".join(Path(f"/proc/{pid}/cmdline").read_text()
                                       for pid in processes_in(scratch))


@pytest.fixture(scope="module")
def rudder_step(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("sitl-json") / "step.json"
    done = subprocess.run([sys.executable, str(SESSION), "step", str(out), "--speedup", "10",
                           "--rate", "400"],
                          env=dict(os.environ, PYTHONPATH=str(SESSION.parents[1])), capture_output=True,
                          text=True, timeout=2400)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text())


@needs_firmware
def test_the_firmware_in_manual_moves_the_plants_rudder_within_the_rc_dead_zone(rudder_step):
    step_at = rudder_step["step_at_s"]
    before = [r for r in rudder_step["records"] if step_at - 15.0 < r["t"] < step_at - 0.5]
    after = [r for r in rudder_step["records"] if r["t"] > step_at + 3.0]
    assert before and after
    # RC 1900 µs on RC1 1000/1500/2000 means c = 0.8 (δ = −28°) to the gateway; Rover's 30 µs dead
    # zone rescales it to c = 370/470, within 30/500 of travel (2.1°), and that reaches the plant
    intended_deg = -0.8 * 35.0
    assert all(r["rudder_cmd"] == 0.0 and r["rudder"] == 0.0 for r in before)
    assert all(abs(r["rudder_cmd"] - intended_deg) <= 35.0 * 30 / 500 + 0.1 for r in after)
    assert all(r["rudder"] == pytest.approx(r["rudder_cmd"]) for r in after)   # past the rate limit
    assert all(r["propeller_cmd"] > 150.0 for r in before + after)          # armed, throttle ahead


@needs_firmware
def test_the_boat_turns_to_starboard_for_starboard_steering(rudder_step):
    step_at = rudder_step["step_at_s"]
    records = rudder_step["records"]
    at_step = min(records, key=lambda r: abs(r["t"] - step_at))
    last = records[-1]
    assert last["t"] - step_at >= 39.0
    assert abs(at_step["psi"]) < 0.05                       # straight ahead before the step
    assert last["psi"] - at_step["psi"] > 0.5               # ψ grows clockwise: a turn to starboard


@needs_firmware
def test_global_position_int_agrees_with_the_plants_truth(rudder_step):
    frame = LocalFrame(53.5960, 19.5630)
    positions = [p for p in rudder_step["positions"] if p["t"] > rudder_step["ekf_using_gps_s"] + 5.0]
    assert len(positions) >= 20
    errors = []
    for p in positions:
        north, east = frame.to_local(p["lat"], p["lon"])
        errors.append(math.hypot(north - p["north"], east - p["east"]))
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    assert rms < 0.3 and max(errors) < 1.0, (rms, max(errors))
