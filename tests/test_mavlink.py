"""MAVLink actuator link ↔ stand-in vehicle over loopback sockets, a pty, and peers we did not write.

Every wait is bounded by a deadline (polling a condition), never a fixed sleep; lower bounds on time
(the watchdog cannot fire early) are exact, upper bounds are generous for a loaded 2-core machine.
"""
from __future__ import annotations

import json
import math
import os
import queue
import select
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections import Counter

import pytest

from drivers.calibration import ActuatorCalibration, PwmChannel, calibration_from_mapping
from drivers.mavlink_link import (
    RESEND_PERIOD_S,
    UINT16_MAX,
    MavlinkActuatorLink,
    mavlink2,
    open_mavlink,
    parse_url,
)
from sim.standins.vehicle import StandinVehicle
from support import LinkRecorder, free_port, wait_until

pytestmark = pytest.mark.realtime

DEADLINE_S = 30.0  # a bound for a loaded 2-core machine, not a timing assertion
HALF_PWM_STEP_DEG = 35.0 / 400 / 2      # rudder resolution of 1 µs over 1500..1100 µs, halved
HALF_PWM_STEP_UNITS = 700.0 / 400 / 2   # propeller resolution of 1 µs over 1500..1900 µs, halved
FLOAT32_ABS = 1e-4                      # normalized values travel as float32


# --- calibration ------------------------------------------------------------------------------------

def test_default_calibration_maps_ardupilot_rover_pwm_with_the_project_rudder_sign():
    cal = ActuatorCalibration()
    # + rudder turns the bow to port (hil/base/frames.py) = steer left = below trim on Rover's steering
    assert cal.rudder_deg_to_pwm(35.0) == 1100
    assert cal.rudder_deg_to_pwm(-35.0) == 1900
    assert cal.rudder_deg_to_pwm(0.0) == 1500
    assert cal.rudder_deg_to_pwm(17.5) == 1300
    assert cal.rudder_deg_to_pwm(80.0) == 1100          # saturated at the limit
    assert cal.propeller_to_pwm(0.0) == 1500            # trim is stop
    assert cal.propeller_to_pwm(350.0) == 1700
    assert cal.propeller_to_pwm(700.0) == 1900
    assert cal.propeller_to_pwm(900.0) == 1900
    assert cal.propeller_to_pwm(-100.0) == 1500         # no astern by default
    assert cal.rudder_deg_to_normalized(17.5) == pytest.approx(-0.5)
    assert cal.propeller_to_normalized(350.0) == pytest.approx(0.5)
    assert cal.pwm_to_rudder_deg(1900) == pytest.approx(-35.0)
    assert cal.pwm_to_propeller(1300) == 0.0


def test_calibration_round_trips_within_half_a_pwm_step():
    cal = ActuatorCalibration(propeller_min=-150.0)
    for i in range(-70, 71):
        rudder_deg = i * 0.5
        assert abs(cal.pwm_to_rudder_deg(cal.rudder_deg_to_pwm(rudder_deg)) - rudder_deg) \
            <= HALF_PWM_STEP_DEG + 1e-12
        assert cal.normalized_to_rudder_deg(cal.rudder_deg_to_normalized(rudder_deg)) \
            == pytest.approx(rudder_deg, abs=1e-12)
    for propeller in range(-150, 701, 7):
        step = HALF_PWM_STEP_UNITS if propeller >= 0 else 150.0 / 400 / 2
        assert abs(cal.pwm_to_propeller(cal.propeller_to_pwm(propeller)) - propeller) <= step + 1e-12
        assert cal.normalized_to_propeller(cal.propeller_to_normalized(propeller)) \
            == pytest.approx(propeller, abs=1e-9)
    assert cal.propeller_to_pwm(-150.0) == 1100
    assert cal.propeller_to_pwm(-75.0) == 1300


def test_reversal_flips_the_wire_value_and_still_round_trips():
    straight = ActuatorCalibration()
    flipped = ActuatorCalibration(rudder=PwmChannel(channel=1, reversed=True),
                                  throttle=PwmChannel(channel=3, reversed=True))
    assert flipped.rudder_deg_to_pwm(35.0) == 1900
    assert flipped.rudder_deg_to_pwm(-10.0) == straight.rudder_deg_to_pwm(10.0)
    assert flipped.rudder_deg_to_normalized(10.0) == -straight.rudder_deg_to_normalized(10.0)
    assert flipped.propeller_to_pwm(700.0) == 1100
    assert flipped.propeller_to_normalized(350.0) == pytest.approx(-0.5)
    for rudder_deg in (-35.0, -12.0, 0.0, 3.5, 35.0):
        assert flipped.pwm_to_rudder_deg(flipped.rudder_deg_to_pwm(rudder_deg)) \
            == pytest.approx(rudder_deg, abs=HALF_PWM_STEP_DEG)
    assert flipped.pwm_to_propeller(flipped.propeller_to_pwm(420.0)) \
        == pytest.approx(420.0, abs=HALF_PWM_STEP_UNITS)


def test_asymmetric_trim_keeps_midships_at_trim():
    cal = ActuatorCalibration(rudder=PwmChannel(channel=1, min_us=1000, trim_us=1450, max_us=2000))
    assert cal.rudder_deg_to_pwm(0.0) == 1450
    assert cal.rudder_deg_to_pwm(35.0) == 1000
    assert cal.rudder_deg_to_pwm(-35.0) == 2000
    assert cal.rudder_deg_to_pwm(-17.5) == 1725        # half of the 550 µs starboard span
    assert cal.pwm_to_rudder_deg(1225) == pytest.approx(17.5)


def test_calibration_rejects_bad_settings():
    with pytest.raises(ValueError, match="method"):
        ActuatorCalibration(method="pwm")
    with pytest.raises(ValueError, match="share"):
        ActuatorCalibration(throttle=PwmChannel(channel=1))
    with pytest.raises(ValueError, match="trim"):
        PwmChannel(channel=1, trim_us=2000)
    with pytest.raises(ValueError, match="> 8"):
        ActuatorCalibration(method="actuator_target", throttle=PwmChannel(channel=9))
    with pytest.raises(ValueError, match="not finite"):
        ActuatorCalibration().rudder_deg_to_pwm(math.nan)
    with pytest.raises(ValueError, match="unknown"):
        calibration_from_mapping({"rudder": {"chanel": 1}})
    table = {"method": "do_set_actuator", "propeller_max": 600.0,
             "rudder": {"channel": 2, "reversed": True}, "throttle": {"channel": 4, "trim_us": 1100}}
    cal = calibration_from_mapping(table)
    assert (cal.rudder.channel, cal.rudder.reversed, cal.throttle.trim_us) == (2, True, 1100)
    assert cal.propeller_to_pwm(300.0) == 1500          # one-direction ESC: 0..600 over 1100..1900


def test_url_forms():
    assert parse_url("udpin:0.0.0.0:14550") == ("udpin:0.0.0.0:14550", None)
    assert parse_url("tcp:127.0.0.1:5760") == ("tcp:127.0.0.1:5760", None)
    assert parse_url("/dev/ttyUSB0?baud=115200") == ("/dev/ttyUSB0", 115200)
    assert parse_url("/dev/ttyACM0,921600") == ("/dev/ttyACM0", 921600)
    assert parse_url("/dev/ttyUSB1") == ("/dev/ttyUSB1", 57600)
    for bad in ("udp://127.0.0.1:1", "udpout:14550", "/dev/ttyUSB0?baud=fast", ""):
        with pytest.raises(ValueError):
            parse_url(bad)


# --- link ↔ stand-in --------------------------------------------------------------------------------

class Plant:
    """The stand-in's actual actuator values, set by the test."""

    def __init__(self, rudder_deg: float = -7.0, propeller: float = 250.0) -> None:
        self.values = (rudder_deg, propeller)

    def feedback(self):
        return self.values


METHOD_CASES = [
    ("rc_override", ActuatorCalibration(), "SERVO_OUTPUT_RAW", HALF_PWM_STEP_DEG, HALF_PWM_STEP_UNITS),
    # PX4 group 0: yaw is controls[2], throttle controls[3]; the rudder servo mounted reversed
    ("actuator_target", ActuatorCalibration(method="actuator_target",
                                            rudder=PwmChannel(channel=3, reversed=True),
                                            throttle=PwmChannel(channel=4)),
     "ACTUATOR_OUTPUT_STATUS", FLOAT32_ABS, FLOAT32_ABS),
    # actuator 8 travels in the second set of six (param7 = 1)
    ("do_set_actuator", ActuatorCalibration(method="do_set_actuator", rudder=PwmChannel(channel=2),
                                            throttle=PwmChannel(channel=8), propeller_min=-150.0),
     "SERVO_OUTPUT_RAW", FLOAT32_ABS, FLOAT32_ABS),
]


@pytest.mark.parametrize("method, cal, feedback_message, rudder_tol, propeller_tol", METHOD_CASES,
                         ids=[case[0] for case in METHOD_CASES])
def test_commands_feedback_and_heartbeats_over_udp(rig, method, cal, feedback_message, rudder_tol,
                                                   propeller_tol):
    port = free_port(socket.SOCK_DGRAM)
    vehicle_side, link_side, plant = LinkRecorder(), LinkRecorder(), Plant(rudder_deg=-7.0, propeller=250.0)
    # Rover implements only RC overrides; the other methods are a generic (PX4-like) board's
    kind = "ardupilot-rover" if method == "rc_override" else "generic"
    vehicle = rig(StandinVehicle(f"udpin:127.0.0.1:{port}", cal, vehicle_side.on_command,
                                 plant.feedback, on_event=vehicle_side.on_event,
                                 feedback_message=feedback_message, behaviour=kind, armed=True))
    link = rig(MavlinkActuatorLink(f"udpout:127.0.0.1:{port}", cal, link_side.on_message,
                                   link_side.on_event, vehicle=kind))
    wait_until(lambda: link.link_up, "the vehicle's heartbeat")
    assert link.target == (1, mavlink2.MAV_COMP_ID_AUTOPILOT1)

    t_before = time.monotonic()
    link.send_command(12.3, 456.0)
    # (do_set_actuator sends one COMMAND_LONG per set of six: the two values land one after the other)
    wait_until(lambda: vehicle_side.last_command() is not None
               and abs(vehicle_side.last_command()[0] - 12.3) <= rudder_tol
               and abs(vehicle_side.last_command()[1] - 456.0) <= propeller_tol, "the command")
    rudder_deg, propeller = vehicle_side.last_command()
    assert rudder_deg == pytest.approx(12.3, abs=rudder_tol)
    assert propeller == pytest.approx(456.0, abs=propeller_tol)

    wait_until(lambda: link.latest_state() is not None and link.latest_state().t_s >= t_before,
               "feedback")
    state = link.latest_state()
    assert state.rudder_deg == pytest.approx(-7.0, abs=HALF_PWM_STEP_DEG)  # feedback is PWM
    assert state.propeller == pytest.approx(250.0, abs=HALF_PWM_STEP_UNITS)
    assert t_before <= state.t_s <= time.monotonic()
    assert link_side.of_type("in", feedback_message)

    wait_until(lambda: vehicle.counts["heartbeats_in"] >= 1, "the link's heartbeat at the vehicle")
    assert link.counts["heartbeats_in"] >= 1 and link.counts["bad_data"] == 0
    assert "mavlink.link_up" in link_side.event_names()
    heartbeat = link_side.of_type("out", "HEARTBEAT")[0][1]
    assert heartbeat["type"] == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    assert link_side.of_type("in", "HEARTBEAT")[0][1]["type"] == mavlink2.MAV_TYPE_SURFACE_BOAT

    sent_type = {"rc_override": "RC_CHANNELS_OVERRIDE", "actuator_target": "SET_ACTUATOR_CONTROL_TARGET",
                 "do_set_actuator": "COMMAND_LONG"}[method]
    _, sent = link_side.of_type("out", sent_type)[-1]
    if method == "rc_override":
        assert sent["chan1_raw"] == cal.rudder_deg_to_pwm(12.3) == 1500 - round(12.3 / 35 * 400)
        assert sent["chan3_raw"] == cal.propeller_to_pwm(456.0) == 1500 + round(456 / 700 * 400)
        assert sent["chan2_raw"] == UINT16_MAX and sent["chan8_raw"] == UINT16_MAX  # ignore, 1-8
        assert sent["chan9_raw"] == 0 and sent["chan18_raw"] == 0                  # ignore, 9-18
    elif method == "actuator_target":
        # reversed rudder: +12.3° (to port) is +12.3/35 on the wire instead of -12.3/35
        assert sent["controls"][2] == pytest.approx(12.3 / 35.0, abs=FLOAT32_ABS)
        assert sent["controls"][3] == pytest.approx(456.0 / 700.0, abs=FLOAT32_ABS)
        assert sent["controls"][0] == 0.0 and sent["group_mlx"] == 0
    else:
        assert sent["command"] == mavlink2.MAV_CMD_DO_SET_ACTUATOR and sent["param7"] == 1.0
        assert sent["param2"] == pytest.approx(456.0 / 700.0, abs=FLOAT32_ABS)   # actuator 8
        assert sent["param1"] is None and sent["param3"] is None   # NaN ("ignore") logged as null
        first_set = [f for _, f in link_side.of_type("out", "COMMAND_LONG") if f["param7"] == 0.0][-1]
        assert first_set["param2"] == pytest.approx(-12.3 / 35.0, abs=FLOAT32_ABS)  # actuator 2
        def acks():
            return [f for _, f in link_side.of_type("in", "COMMAND_ACK")
                    if f["command"] == mavlink2.MAV_CMD_DO_SET_ACTUATOR]
        wait_until(acks, "COMMAND_ACK")
        assert acks()[0]["result"] == mavlink2.MAV_RESULT_ACCEPTED

    link.stop()
    wait_until(lambda: vehicle_side.last_command() == (0.0, 0.0), "midships and stop at link stop")
    assert "standin.watchdog" not in vehicle_side.event_names()


def test_last_command_is_resent_at_least_at_2_hz_without_new_calls(rig):
    port = free_port(socket.SOCK_DGRAM)
    cal, vehicle_side, link_side = ActuatorCalibration(), LinkRecorder(), LinkRecorder()
    vehicle = rig(StandinVehicle(f"udpin:127.0.0.1:{port}", cal, vehicle_side.on_command,
                                 Plant().feedback, on_event=vehicle_side.on_event, armed=True))
    link = rig(MavlinkActuatorLink(f"udpout:127.0.0.1:{port}", cal, link_side.on_message,
                                   link_side.on_event))
    link.send_command(5.0, 300.0)
    wait_until(lambda: vehicle.counts["commands"] >= 8, "eight commands from one send_command")
    stamps = [t for t, _ in link_side.of_type("out", "RC_CHANNELS_OVERRIDE")]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert sum(gaps) / len(gaps) <= 0.5                       # ≥ 2 Hz on average
    assert min(gaps) >= RESEND_PERIOD_S - 0.02                # resends, not a busy loop
    assert not vehicle.watchdog_tripped
    assert len(set(vehicle_side.commands)) == 1                # the same command, resent
    assert vehicle_side.commands[0] == (pytest.approx(5.0, abs=HALF_PWM_STEP_DEG),
                                        pytest.approx(300.0, abs=HALF_PWM_STEP_UNITS))


def test_the_link_speaks_mavlink_2_on_the_wire():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fake_vehicle:
        fake_vehicle.bind(("127.0.0.1", 0))
        fake_vehicle.settimeout(DEADLINE_S)
        port = fake_vehicle.getsockname()[1]
        link = MavlinkActuatorLink(f"udpout:127.0.0.1:{port}", ActuatorCalibration(),
                                   lambda *a: None, lambda *a: None).start()
        try:
            link.send_command(1.0, 100.0)
            frames = [fake_vehicle.recv(512) for _ in range(2)]
        finally:
            link.stop()
    parser = mavlink2.MAVLink(None)
    for frame in frames:
        assert frame[0] == mavlink2.PROTOCOL_MARKER_V2            # 0xFD, MAVLink 2's magic
        msg = parser.parse_char(frame)
        assert msg.get_srcSystem() == 255
        assert msg.get_srcComponent() == mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER
        assert msg.get_type() in ("HEARTBEAT", "RC_CHANNELS_OVERRIDE")


def test_a_ctrl_c_between_the_links_two_thread_starts_still_stops_it_cleanly(monkeypatch):
    """Seen with `hil sim --autopilot ardupilot` and SIGINT: KeyboardInterrupt after the I/O thread
    started and before the timer thread did; the session's close then stopped the link."""
    starts = []
    real_start = threading.Thread.start

    def start_then_interrupt(thread):
        if starts:
            raise KeyboardInterrupt
        starts.append(thread)
        real_start(thread)

    link = MavlinkActuatorLink(f"udpout:127.0.0.1:{free_port(socket.SOCK_DGRAM)}", ActuatorCalibration(),
                               lambda *a: None, lambda *a: None)
    monkeypatch.setattr(threading.Thread, "start", start_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        link.start()
    monkeypatch.undo()
    link.stop(timeout_s=DEADLINE_S)  # no "cannot join thread before it is started"
    assert not starts[0].is_alive()


def test_standin_watchdog_stops_the_boat_after_half_a_second_of_silence(rig):
    port = free_port(socket.SOCK_DGRAM)
    cal, vehicle_side = ActuatorCalibration(), LinkRecorder()
    vehicle = rig(StandinVehicle(f"udpin:127.0.0.1:{port}", cal, vehicle_side.on_command,
                                 Plant().feedback, on_event=vehicle_side.on_event, armed=True,
                                 watchdog_s=0.5))
    gcs = open_mavlink(f"udpout:127.0.0.1:{port}", 255, 190)   # a bare pymavlink sender
    try:
        gcs.mav.rc_channels_override_send(1, 1, 1300, UINT16_MAX, 1700, *([UINT16_MAX] * 5),
                                          *([0] * 10))
        sent_s = time.monotonic()
        wait_until(lambda: vehicle_side.last_command() is not None, "the one command")
        assert vehicle_side.last_command() == (pytest.approx(17.5), pytest.approx(350.0))
        wait_until(lambda: "standin.watchdog" in vehicle_side.event_names(), "the watchdog")
        assert time.monotonic() - sent_s >= 0.5                   # never early
        assert vehicle.watchdog_tripped and vehicle_side.last_command() == (0.0, 0.0)
        statustext = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=DEADLINE_S)
        assert statustext is not None and "watchdog" in statustext.text
        assert statustext.severity == mavlink2.MAV_SEVERITY_WARNING
        wait_until(lambda: vehicle.counts["feedback_out"] >= 1, "feedback")
        gcs.mav.rc_channels_override_send(1, 1, 1500, UINT16_MAX, 1600, *([UINT16_MAX] * 5),
                                          *([0] * 10))
        wait_until(lambda: "standin.command_resumed" in vehicle_side.event_names(), "resume")
        assert not vehicle.watchdog_tripped
        assert vehicle_side.last_command() == (0.0, pytest.approx(175.0))
        assert vehicle_side.event_names().count("standin.watchdog") == 1
        # a command for another system is not ours
        gcs.mav.rc_channels_override_send(7, 1, 1100, UINT16_MAX, 1900, *([UINT16_MAX] * 5),
                                          *([0] * 10))
        wait_until(lambda: vehicle.counts["ignored"] == 1, "the foreign command ignored")
        assert vehicle_side.last_command() == (0.0, pytest.approx(175.0))
    finally:
        gcs.close()


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_link_lost_when_the_vehicle_stops_and_regained_when_it_restarts(rig, transport):
    cal, link_side = ActuatorCalibration(), LinkRecorder()
    if transport == "udp":
        port = free_port(socket.SOCK_DGRAM)
        vehicle_url, link_url = f"udpin:127.0.0.1:{port}", f"udpout:127.0.0.1:{port}"
    else:
        port = free_port(socket.SOCK_STREAM)
        vehicle_url, link_url = f"tcpin:127.0.0.1:{port}", f"tcp:127.0.0.1:{port}"
    vehicle = rig(StandinVehicle(vehicle_url, cal, lambda *a: None, Plant().feedback))
    link = rig(MavlinkActuatorLink(link_url, cal, link_side.on_message, link_side.on_event,
                                   link_timeout_s=1.5))
    link.send_command(3.0, 200.0)
    wait_until(lambda: link.link_up, "link up")

    vehicle.stop()
    stopped_s = time.monotonic()
    wait_until(lambda: "mavlink.link_lost" in link_side.event_names(), "link lost")
    assert time.monotonic() - stopped_s >= 1.5 - 1.0   # last heartbeat ≤ 1 s before the stop
    assert not link.link_up
    out_when_lost = link.counts["out"]

    vehicle.start()
    wait_until(lambda: "mavlink.link_regained" in link_side.event_names(), "link regained")
    assert link.link_up
    assert link.counts["out"] > out_when_lost          # it kept talking (or reconnecting) meanwhile
    wait_until(lambda: vehicle.counts["commands"] >= 1, "commands after the restart")
    names = link_side.event_names()
    assert names.index("mavlink.link_up") < names.index("mavlink.link_lost") \
        < names.index("mavlink.link_regained")
    if transport == "tcp":
        assert "mavlink.io_error" in names and "mavlink.open_failed" in names
        assert "mavlink.opened" in names


def test_bad_bytes_are_counted_not_raised(rig):
    port = free_port(socket.SOCK_DGRAM)
    cal, link_side = ActuatorCalibration(), LinkRecorder()
    link = rig(MavlinkActuatorLink(f"udpin:127.0.0.1:{port}", cal, link_side.on_message,
                                   link_side.on_event))
    rig(StandinVehicle(f"udpout:127.0.0.1:{port}", cal, lambda *a: None, Plant().feedback))
    wait_until(lambda: link.link_up and link.latest_state() is not None, "link up with feedback")

    packer = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    good = packer.heartbeat_encode(mavlink2.MAV_TYPE_SURFACE_BOAT, 3, 0, 0, 4).pack(packer)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    truncated_then_garbage = good[:7] + b"\x00" * 30
    # msgid 0x0ABCDE is in no dialect: decoded as UNKNOWN (its CRC cannot be checked)
    unknown = bytes([0xFD, 2, 0, 0, 0, 1, 1, 0xDE, 0xBC, 0x0A, 0x11, 0x22, 0x33, 0x44])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as injector:
        for datagram in (b"\x00\x01\x02 not mavlink \xff" * 10, bytes(bad_crc),
                         truncated_then_garbage, os.urandom(300).replace(b"\xfd", b"").replace(
                             b"\xfe", b""), unknown):
            injector.sendto(datagram, ("127.0.0.1", port))
    wait_until(lambda: link.counts["bad_data"] >= 4 and link.counts["unknown"] >= 1,
               "the bad packets counted")
    injected_s = time.monotonic()
    wait_until(lambda: link.latest_state().t_s > injected_s, "feedback after the bad bytes")
    assert link.link_up and link._thread.is_alive()
    assert link.counts["io_errors"] == 0 and link.counts["callback_errors"] == 0
    assert "mavlink.bad_data" in link_side.event_names()
    assert link_side.of_type("in", "UNKNOWN_703710")[0][1]["data"].startswith("fd02")
    json.dumps([fields for _, _, fields in link_side.messages])   # the log can serialize them all


def test_link_over_a_serial_pty():
    """Serial transport: the link on a pseudo-terminal, the test playing the autopilot on its master."""
    master_fd, slave_fd = os.openpty()
    slave_path = os.ttyname(slave_fd)
    link_side = LinkRecorder()
    link = MavlinkActuatorLink(f"{slave_path}?baud=57600", ActuatorCalibration(),
                               link_side.on_message, link_side.on_event).start()
    try:
        link.send_command(-20.0, 600.0)
        board = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        # commands go only to a pinned vehicle: the board answers the link's first heartbeat
        # (once the link has the port open and raw, so nothing is echoed) with its own
        hello = board.heartbeat_encode(mavlink2.MAV_TYPE_SURFACE_BOAT, 3, 129, 0, 4).pack(board)
        seen: Counter[str] = Counter()
        override = None
        deadline = time.monotonic() + DEADLINE_S
        os.set_blocking(master_fd, False)
        while not (seen["HEARTBEAT"] and override) and time.monotonic() < deadline:
            try:
                chunk = os.read(master_fd, 1024)
            except BlockingIOError:
                select.select([master_fd], [], [], 0.1)   # until the link writes (or 0.1 s)
                continue
            for msg in board.parse_buffer(chunk) or []:
                seen[msg.get_type()] += 1
                if msg.get_type() == "HEARTBEAT":
                    os.write(master_fd, hello)
                if msg.get_type() == "RC_CHANNELS_OVERRIDE":
                    override = msg
        assert seen["HEARTBEAT"] >= 1 and override is not None
        assert override.chan1_raw == 1500 + round(20 / 35 * 400)   # starboard rudder: above trim
        assert override.chan3_raw == 1500 + round(600 / 700 * 400)
        replies = (board.heartbeat_encode(mavlink2.MAV_TYPE_SURFACE_BOAT, 3, 0, 0, 4).pack(board)
                   + board.servo_output_raw_encode(0, 0, 1700, 0, 1600, *([0] * 13)).pack(board))
        os.write(master_fd, replies)
        wait_until(lambda: link.latest_state() is not None, "feedback over the pty")
        assert link.link_up
        assert link.latest_state().rudder_deg == pytest.approx(-17.5)
        assert link.latest_state().propeller == pytest.approx(175.0)

        os.close(master_fd)                    # unplugged: the device node goes away
        os.close(slave_fd)
        master_fd = slave_fd = None
        wait_until(lambda: "mavlink.open_failed" in link_side.event_names(), "the failed reopen")
        assert "mavlink.io_error" in link_side.event_names() and link._thread.is_alive()
    finally:
        link.stop()
        for fd in (master_fd, slave_fd):
            if fd is not None:
                os.close(fd)


def test_a_non_finite_command_becomes_midships_and_stop(rig):
    port = free_port(socket.SOCK_DGRAM)
    cal, vehicle_side, link_side = ActuatorCalibration(), LinkRecorder(), LinkRecorder()
    rig(StandinVehicle(f"udpin:127.0.0.1:{port}", cal, vehicle_side.on_command, Plant().feedback))
    link = rig(MavlinkActuatorLink(f"udpout:127.0.0.1:{port}", cal, link_side.on_message,
                                   link_side.on_event))
    link.send_command(math.nan, 300.0)
    wait_until(lambda: vehicle_side.last_command() is not None, "the command")
    assert vehicle_side.last_command() == (0.0, 0.0)
    assert link.counts["invalid_commands"] == 1 and "mavlink.invalid_command" in link_side.event_names()


# --- peers we did not write -------------------------------------------------------------------------

def _lines_of(process: subprocess.Popen) -> queue.Queue:
    lines: queue.Queue = queue.Queue()

    def pump():
        for line in process.stdout:
            lines.put(line)
        lines.put(None)
    threading.Thread(target=pump, daemon=True).start()
    return lines


def _read_until(lines: queue.Queue, predicate, what: str) -> list[str]:
    deadline = time.monotonic() + 20.0
    seen: list[str] = []
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise AssertionError(f"timed out waiting for {what}; output: {seen[-20:]}")
        try:
            line = lines.get(timeout=remaining)
        except queue.Empty:
            continue
        if line is None:
            raise AssertionError(f"process ended before {what}; output: {seen[-20:]}")
        seen.append(line)
        if predicate(line):
            return seen


def _peer(args: list[str], cwd) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(args, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _end(process: subprocess.Popen) -> None:
    process.terminate()
    try:
        process.wait(5.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(5.0)


MAVPROXY = shutil.which("mavproxy.py", path=os.path.dirname(sys.executable)) or shutil.which(
    "mavproxy.py")


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed (pip install MAVProxy)")
def test_mavproxy_sees_the_standin_vehicle_and_the_vehicle_sees_mavproxy(rig, tmp_path):
    port = free_port(socket.SOCK_DGRAM)
    mavproxy = _peer([sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{port}", "--daemon",
                      "--non-interactive", "--no-state", "--default-modules="], tmp_path)
    try:
        vehicle = rig(StandinVehicle(f"udpout:127.0.0.1:{port}", ActuatorCalibration(),
                                     lambda *a: None, Plant().feedback))
        output = _read_until(_lines_of(mavproxy), lambda line: "online system 1" in line,
                             "MAVProxy to see the vehicle")
        assert any("Detected vehicle 1:1" in line for line in output)
        wait_until(lambda: vehicle.counts["heartbeats_in"] >= 1, "MAVProxy's heartbeat")
    finally:
        _end(mavproxy)


def test_pymavlink_mavlogdump_decodes_the_vehicle_and_the_link(rig):
    """pymavlink's own mavlogdump tool, in its own process, listening on UDP."""
    vehicle_port, link_port = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    dumps = []
    for port, types in ((vehicle_port, "HEARTBEAT"), (link_port, "HEARTBEAT,RC_CHANNELS_OVERRIDE")):
        dumps.append(_peer([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--format=json",
                            "--show-source",
                            f"--types={types}", "-f", f"udpin:127.0.0.1:{port}"], None))
    try:
        rig(StandinVehicle(f"udpout:127.0.0.1:{vehicle_port}", ActuatorCalibration(),
                           lambda *a: None, Plant().feedback))
        # no vehicle answers mavlogdump: with target_system configured the link addresses its
        # commands to it before a heartbeat (without, it sends none until a vehicle is pinned)
        link = rig(MavlinkActuatorLink(f"udpout:127.0.0.1:{link_port}", ActuatorCalibration(),
                                       lambda *a: None, lambda *a: None, target_system=1))
        link.send_command(35.0, 700.0)

        vehicle_line = _read_until(_lines_of(dumps[0]), lambda line: line.startswith("{"),
                                   "the vehicle's heartbeat in mavlogdump")[-1]
        heartbeat = json.loads(vehicle_line)
        assert heartbeat["meta"]["srcSystem"] == 1
        assert heartbeat["data"]["type"] == mavlink2.MAV_TYPE_SURFACE_BOAT
        assert heartbeat["data"]["autopilot"] == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA

        link_lines = _lines_of(dumps[1])
        decoded = {}
        while len(decoded) < 2:
            line = _read_until(link_lines, lambda line: line.startswith("{"), "the link's messages")[-1]
            record = json.loads(line)
            decoded[record["meta"]["type"]] = record
        assert decoded["HEARTBEAT"]["meta"]["srcSystem"] == 255
        assert decoded["HEARTBEAT"]["data"]["type"] == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
        assert decoded["RC_CHANNELS_OVERRIDE"]["data"]["chan1_raw"] == 1100
        assert decoded["RC_CHANNELS_OVERRIDE"]["data"]["chan3_raw"] == 1900
    finally:
        for dump in dumps:
            _end(dump)
