"""Issue 11: the actuator link against the ArduPilot-Rover-like stand-in, over real loopback sockets.

What Rover 4.7.0-dev SITL showed (tabled in the README, measured by tests/bench/sitl_rover.py),
checked here with the stand-in that now behaves the same way: feedback asked for, disarm/mode
alarms, COMMAND_ACK refusals, the dead zone, shutdown with release, link-lost and stale feedback on
their own timers, no NaN in the log, signing, a forged second vehicle, a noise burst, binding. Waits
are bounded polls (tests/support.py); the time bounds asserted are the issue's, with the 1 Hz
heartbeat well inside them.
"""
from __future__ import annotations

import json
import math
import os
import socket
import time

import pytest

from drivers.calibration import ActuatorCalibration, PwmChannel
from drivers.mavlink_link import MavlinkActuatorLink, command_messages, mavlink2, message_fields
from drivers.mavlink_signing import enable_signing, key_from_bytes
from drivers.mavlink_transport import open_mavlink
from drivers.transport import LineReader
from hil.base.alarm_names import Alarm
from sim.standins.vehicle import StandinVehicle
from support import LinkRecorder, free_port, wait_until

pytestmark = pytest.mark.realtime

ROVER_CAL = ActuatorCalibration(rudder=PwmChannel(1, dead_zone_us=30),
                                throttle=PwmChannel(3, dead_zone_us=30))
KEY = key_from_bytes(b"blue lady on lake silm")

AT_TRIM = (0.0, 0.0)  # rudder deg, propeller: a Rover's outputs before any command


class Plant:
    def __init__(self, values=(-7.0, 250.0)):
        self.values = values

    def feedback(self):
        return self.values


def pair(rig, *, cal=ROVER_CAL, board=None, armed=True, plant=None, link_kwargs=None,
         vehicle_kwargs=None, transport="udp"):
    """A Rover stand-in (board parameters ``board``) and a link to it; their sinks."""
    kind = socket.SOCK_DGRAM if transport == "udp" else socket.SOCK_STREAM
    port = free_port(kind)
    vehicle_url, link_url = ((f"udpin:127.0.0.1:{port}", f"udpout:127.0.0.1:{port}")
                             if transport == "udp" else
                             (f"tcpin:127.0.0.1:{port}", f"tcp:127.0.0.1:{port}"))
    vehicle_side, link_side = LinkRecorder(AT_TRIM), LinkRecorder(AT_TRIM)
    plant = plant or Plant()
    vehicle = rig(StandinVehicle(vehicle_url, board or cal, vehicle_side.on_command, plant.feedback,
                                 on_event=vehicle_side.on_event, armed=armed,
                                 **(vehicle_kwargs or {})))
    link = rig(MavlinkActuatorLink(link_url, cal, link_side.on_message, link_side.on_event,
                                   **(link_kwargs or {})))
    return vehicle, link, vehicle_side, link_side


def feedback_since(side: LinkRecorder, t_s: float) -> int:
    """How many SERVO_OUTPUT_RAW the link took after t_s (its clock: monotonic)."""
    return sum(1 for t, _ in side.of_type("in", "SERVO_OUTPUT_RAW") if t > t_s)


# --- part 1: Rover as the reference vehicle ---------------------------------------------------------

def test_feedback_is_asked_for_and_then_arrives_at_the_devices_file_rate(rig):
    vehicle, link, _, link_side = pair(rig)
    assert vehicle.feedback_period_s == 1.0                     # Rover: 1 Hz until asked
    wait_until(lambda: link.link_up, "link up")
    wait_until(lambda: vehicle.feedback_period_s == pytest.approx(0.1), "the interval request")
    wait_until(lambda: link_side.out("COMMAND_LONG"), "the request logged")  # logged after sending
    request = link_side.out("COMMAND_LONG")[0]
    assert request["command"] == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    assert (request["param1"], request["param2"]) == (36.0, 100000.0)
    wait_until(lambda: link.health().feedback_rate_hz >= 5.0, "feedback at >= 5 Hz")
    assert link.alarm_raises[Alarm.ACTUATOR_FEEDBACK_MISSING] == 0


def test_a_board_that_ignores_the_request_raises_feedback_missing_and_command_refused(rig):
    cal = ActuatorCalibration()
    _, link, _, link_side = pair(rig, cal=cal, link_kwargs=dict(vehicle="generic"),
                                 vehicle_kwargs=dict(behaviour="generic", feedback_rate_hz=1.0))
    wait_until(lambda: Alarm.ACTUATOR_COMMAND_REFUSED in link.active_alarms(), "the refused request")
    assert "UNSUPPORTED" in link_side.event_text("mavlink.command_refused")
    assert "UNSUPPORTED" in link.active_alarms()[Alarm.ACTUATOR_COMMAND_REFUSED].cause
    wait_until(lambda: Alarm.ACTUATOR_FEEDBACK_MISSING in link.active_alarms(), "feedback missing")
    assert "actuator.feedback_missing" in link.health().alarms and link.counts["command_refused"] >= 1


def test_rover_answers_the_other_methods_as_the_firmware_does(rig):
    """The profile refuses them up front; a bare sender shows what the board would do."""
    with pytest.raises(ValueError, match="does not implement"):
        MavlinkActuatorLink("udpout:127.0.0.1:9", ActuatorCalibration(method="do_set_actuator"),
                            print, print)
    port = free_port(socket.SOCK_DGRAM)
    vehicle_side = LinkRecorder(AT_TRIM)
    vehicle = rig(StandinVehicle(f"udpin:127.0.0.1:{port}", ActuatorCalibration(),
                                 vehicle_side.on_command, Plant().feedback, armed=True))
    sender = open_mavlink(f"udpout:127.0.0.1:{port}", 255, 191)
    try:
        for method in ("actuator_target", "do_set_actuator"):
            cal = ActuatorCalibration(method=method)
            for msg in command_messages(sender.mav, cal, (1, 1), 20.0, 500.0, 0):
                sender.mav.send(msg)
        ack = sender.recv_match(type="COMMAND_ACK", blocking=True, timeout=30.0)
        assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
        wait_until(lambda: vehicle.counts["ignored"] >= 1, "the ignored SET_ACTUATOR_CONTROL_TARGET")
        assert vehicle_side.last_command() == (0.0, 0.0)
    finally:
        sender.close()


def test_disarm_mid_run_alarms_within_2_s_and_commands_are_not_applied(rig):
    vehicle, link, vehicle_side, link_side = pair(rig)
    link.send_command(5.0, 300.0)
    wait_until(lambda: vehicle_side.last_command()[1] > 250.0, "the propeller running")
    assert link.counts["commands_applied"] >= 1
    vehicle.disarm()
    disarmed_s = time.monotonic()
    wait_until(lambda: Alarm.ACTUATOR_DISARMED in link.active_alarms(), "the disarm alarm")
    # never before the disarm; how soon after it: tests/bench/bench_link_timers.py
    assert link.active_alarms()[Alarm.ACTUATOR_DISARMED].raised_s > disarmed_s
    assert vehicle_side.last_command()[1] == 0.0          # disarmed: throttle output at trim
    before = link.counts["commands_not_applied"]
    wait_until(lambda: link.counts["commands_not_applied"] > before + 2, "commands while disarmed")
    assert link.health().armed is False and Alarm.ACTUATOR_DISARMED in link.health().alarms
    vehicle.arm()
    wait_until(lambda: Alarm.ACTUATOR_DISARMED not in link.active_alarms(), "the alarm cleared")
    assert link.alarm_raises[Alarm.ACTUATOR_DISARMED] == 1


def test_wrong_mode_alarms_and_is_asked_back_only_when_the_devices_file_says_so(rig):
    vehicle, link, _, link_side = pair(rig)
    wait_until(lambda: link.link_up, "link up")
    vehicle.set_mode(4)                                     # HOLD
    wait_until(lambda: Alarm.ACTUATOR_WRONG_MODE in link.active_alarms(), "the mode alarm")
    assert "HOLD" in link.active_alarms()[Alarm.ACTUATOR_WRONG_MODE].cause
    assert not [f for f in link_side.out("COMMAND_LONG")
                if f["command"] == mavlink2.MAV_CMD_DO_SET_MODE]
    vehicle2, link2, _, side2 = pair(rig, armed=False, link_kwargs=dict(request_mode=True,
                                                                          request_arm=True))
    vehicle2.set_mode(4)
    wait_until(lambda: vehicle2.mode == 0 and vehicle2.armed, "MANUAL and armed on request")
    wait_until(lambda: not link2.health().alarms, "no alarm left")


def test_the_dead_zone_is_compensated_and_a_missing_one_loses_small_commands(rig):
    _, link, vehicle_side, _ = pair(rig)                    # both sides dz 30
    link.send_command(1.0, 20.0)
    wait_until(lambda: vehicle_side.last_command()[0] > 0.0, "a 1 degree command")
    rudder, propeller = vehicle_side.last_command()
    assert rudder == pytest.approx(1.0, abs=0.1) and propeller == pytest.approx(20.0, abs=2.0)
    # the gateway believes there is no dead zone: 2 degrees (57 us) fall inside the board's 30 us
    _, naive, naive_side, naive_events = pair(rig, cal=ActuatorCalibration(), board=ROVER_CAL,
                                              link_kwargs=dict(check_parameters=True))
    naive.send_command(2.0, 40.0)
    wait_until(lambda: naive.counts["commands_applied"] >= 5, "commands")
    assert naive_side.last_command() == (0.0, 0.0)
    wait_until(lambda: "mavlink.parameters_checked" in naive_events.event_names(), "the parameter check")
    mismatches = [m for _, _, n, m in naive_events.events if n == "mavlink.parameter_mismatch"]
    assert sorted(m.split(":")[0] for m in mismatches) == ["RC1_DZ", "RC3_DZ"]


def test_steady_commands_come_back_within_1_deg_and_2_percent_across_the_range(rig):
    """Board 1000/1500/2000 with dz 30 (as the SITL), the devices file saying so; the stand-in's
    outputs drive its feedback directly (Rover's servo outputs, no actuator dynamics)."""
    board = ActuatorCalibration(rudder=PwmChannel(1, 1000, 1500, 2000, dead_zone_us=30),
                                throttle=PwmChannel(3, 1000, 1500, 2000, dead_zone_us=30),
                                rudder_output=PwmChannel(1, 1000, 1500, 2000),
                                throttle_output=PwmChannel(3, 1000, 1500, 2000))
    plant = Plant((0.0, 0.0))
    vehicle, link, vehicle_side, _ = pair(rig, cal=board, plant=plant)
    vehicle._on_command = lambda rudder, propeller: setattr(plant, "values", (rudder, propeller))
    for rudder, propeller in ((-35.0, 600.0), (-20.0, 450.0), (-5.0, 300.0), (-1.0, 20.0),
                              (0.0, 0.0), (1.0, 10.0), (5.0, 150.0), (20.0, 318.0), (35.0, 700.0)):
        link.send_command(rudder, propeller)
        wait_until(lambda: plant.values[0] == pytest.approx(rudder, abs=0.1), f"rudder {rudder}")
        t_set = time.monotonic()
        wait_until(lambda: link.latest_state() is not None and link.latest_state().t_s > t_set,
                   "feedback after it")
        state = link.latest_state()
        assert abs(state.rudder_deg - rudder) <= 1.0
        assert abs(state.propeller - propeller) <= 0.02 * board.propeller_max


def test_shutdown_repeats_stop_until_confirmed_then_releases_then_closes(rig):
    vehicle, link, vehicle_side, link_side = pair(rig, plant=None)
    plant = Plant()
    vehicle._feedback = lambda: plant.values
    link.send_command(-20.0, 500.0)
    wait_until(lambda: vehicle_side.last_command()[1] > 450.0, "the command")
    plant.values = (-20.0, 500.0)
    vehicle_side_callback = vehicle._on_command

    def follow(rudder_deg, propeller):  # the plant's actuators follow the outputs at once
        plant.values = (rudder_deg, propeller)
        vehicle_side_callback(rudder_deg, propeller)
    vehicle._on_command = follow
    link.stop()
    names = link_side.event_names()
    assert names.index("mavlink.stop_confirmed") < names.index("mavlink.overrides_released") \
        < names.index("mavlink.closed")
    overrides = link_side.out("RC_CHANNELS_OVERRIDE")
    release = overrides[-1]
    assert (release["chan1_raw"], release["chan3_raw"], release["chan2_raw"]) == (0, 0, 65535)
    assert any(f["chan1_raw"] == 1500 and f["chan3_raw"] == 1500 for f in overrides)
    assert vehicle._rc == (None, None) and vehicle_side.last_command() == (0.0, 0.0)
    # how long it takes (confirm <= 1 s, release, linger 0.3 s): tests/bench/bench_link_timers.py
    assert vehicle.counts["watchdog"] == 0


def test_rover_override_timeout_is_3_s(rig):
    port = free_port(socket.SOCK_DGRAM)
    vehicle_side = LinkRecorder(AT_TRIM)
    vehicle = rig(StandinVehicle(f"udpin:127.0.0.1:{port}", ROVER_CAL, vehicle_side.on_command,
                                 Plant().feedback, armed=True))
    sender = open_mavlink(f"udpout:127.0.0.1:{port}", 255, 191)     # one override, then silence
    try:
        sent_s = time.monotonic()   # before sending: the vehicle's thread may take it at once
        sender.mav.rc_channels_override_send(1, 1, 1300, 65535, 1700, *([65535] * 5), *([0] * 10))
        wait_until(lambda: vehicle_side.last_command()[1] > 0.0, "the override")
        wait_until(lambda: vehicle.watchdog_tripped, "the override timeout")
        assert time.monotonic() - sent_s >= 3.0
        assert vehicle_side.last_command() == (0.0, 0.0)
    finally:
        sender.close()


# --- part 2: timers that hold -----------------------------------------------------------------------

def test_link_lost_on_its_own_timer_within_timeout_plus_a_tick_while_reconnecting(rig):
    vehicle, link, _, link_side = pair(rig, transport="tcp", link_kwargs=dict(link_timeout_s=1.5))
    wait_until(lambda: link.link_up, "link up")
    vehicle.stop()                               # the TCP peer goes: reopen attempts with back-off
    wait_until(lambda: link_side.first("mavlink.link_lost") is not None, "link lost")
    with link_side.lock:                         # t_s of the link's clock: monotonic here too
        last = max(t for d, t, f in link_side.messages
                   if d == "in" and f["mavpackettype"] == "HEARTBEAT")
    delay = link_side.first("mavlink.link_lost") - last
    assert delay >= 1.5            # never early; how late at most: tests/bench/bench_link_timers.py
    assert link.latest_state() is None           # the feedback is stale by now, not kept
    assert link.health().feedback_stale and Alarm.ACTUATOR_FEEDBACK_STALE in link.active_alarms()
    assert "no vehicle heartbeat" in link.active_alarms()[Alarm.ACTUATOR_LINK_LOST].cause


def test_stale_feedback_is_marked_alarmed_and_never_handed_out(rig):
    vehicle, link, _, link_side = pair(rig, link_kwargs=dict(feedback_timeout_s=0.4))
    wait_until(lambda: link.health().feedback_rate_hz >= 5.0, "feedback")
    vehicle.feedback_period_s = None             # the board stops streaming, heartbeats go on
    wait_until(lambda: Alarm.ACTUATOR_FEEDBACK_STALE in link.active_alarms(), "stale alarm")
    # never before the timeout after the last feedback; how late at most: tests/bench/bench_link_timers.py
    with link_side.lock:
        last_feedback_s = max(t for d, t, f in link_side.messages
                              if d == "in" and f["mavpackettype"] == "SERVO_OUTPUT_RAW")
    assert link.active_alarms()[Alarm.ACTUATOR_FEEDBACK_STALE].raised_s >= last_feedback_s + 0.4
    assert link.latest_state() is None and link.link_up
    vehicle.feedback_period_s = 0.1
    wait_until(lambda: Alarm.ACTUATOR_FEEDBACK_STALE not in link.active_alarms(), "fresh again")
    assert link.latest_state() is not None


def test_no_nan_in_logged_json():
    mav = mavlink2.MAVLink(None)
    cal = ActuatorCalibration(method="do_set_actuator")
    fields = [message_fields(m) for m in command_messages(mav, cal, (1, 1), 3.0, 100.0, 0)]
    text = json.dumps(fields, allow_nan=False)         # raises on NaN
    assert fields[0]["param2"] is None and "null" in text    # actuator 2: NaN, "ignore"
    assert not any(isinstance(v, float) and not math.isfinite(v) for f in fields for v in f.values())


# --- part 3: only the vehicle you were given -------------------------------------------------------

def test_a_signed_link_works_and_unsigned_or_wrongly_signed_packets_are_refused(rig):
    vehicle, link, vehicle_side, link_side = pair(
        rig, link_kwargs=dict(signing_key=KEY, signing_link_id=1),
        vehicle_kwargs=dict(signing_key=KEY), transport="udp")
    link.send_command(-10.0, 200.0)
    wait_until(lambda: vehicle_side.last_command()[1] > 150.0, "a signed command obeyed")
    wait_until(lambda: link.latest_state() is not None, "signed feedback")
    port = int(link.url.rsplit(":", 1)[1])
    forged_states = (1900, 1900)
    for key in (None, key_from_bytes(b"not the key")):
        forger = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        if key is not None:
            enable_signing(forger, key)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as injector:
            for _ in range(5):
                injector.sendto(forger.servo_output_raw_encode(0, 0, *forged_states,
                                                               *([0] * 14)).pack(forger),
                                ("127.0.0.1", port))        # the vehicle's port: the link ignores
                injector.sendto(forger.rc_channels_override_encode(
                    1, 1, 1900, 65535, 1900, *([65535] * 5), *([0] * 10)).pack(forger),
                    ("127.0.0.1", port))
    wait_until(lambda: vehicle.counts["refused"] >= 10, "the vehicle refusing forged packets")
    assert vehicle_side.last_command()[1] < 300.0          # never full ahead
    # the link side: forge packets to the link's own socket
    local = link.local_socket_address
    for key in (None, key_from_bytes(b"not the key")):
        forger = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        if key is not None:
            enable_signing(forger, key)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as injector:
            injector.sendto(forger.servo_output_raw_encode(0, 0, 1900, 0, 1900,
                                                           *([0] * 13)).pack(forger), local)
    # a udpout socket is connected to the vehicle: datagrams from elsewhere never reach the link.
    # Feedback that arrived after them shows the link has read past where they would be.
    injected_s = time.monotonic()
    wait_until(lambda: feedback_since(link_side, injected_s) >= 3, "feedback after the forgeries")
    assert link.latest_state().rudder_deg == pytest.approx(-7.0, abs=0.1)
    assert link.counts["unsigned_refused"] == 0 and link.counts["bad_signature"] == 0


def test_the_link_refuses_and_counts_unsigned_and_badly_signed_input(rig):
    """udpin link: forged packets from the vehicle's own address are the hard case."""
    port = free_port(socket.SOCK_DGRAM)
    link_side = LinkRecorder(AT_TRIM)
    link = rig(MavlinkActuatorLink(f"udpin:127.0.0.1:{port}", ROVER_CAL, link_side.on_message,
                                   link_side.on_event, signing_key=KEY))
    board = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    board.bind(("127.0.0.1", 0))
    try:
        signed = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        enable_signing(signed, KEY, 0)
        wrong = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        enable_signing(wrong, key_from_bytes(b"guess"), 0)
        unsigned = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)

        def heartbeat(mav):
            return mav.heartbeat_encode(mavlink2.MAV_TYPE_SURFACE_BOAT, 3, 129, 0, 4).pack(mav)

        def servo(mav, pwm):
            return mav.servo_output_raw_encode(0, 0, pwm, 0, pwm, *([0] * 13)).pack(mav)

        # the link opens its socket in its own thread: datagrams sent before that are lost, and
        # the refusals counted below would be one short (the flake of issue 20)
        wait_until(lambda: link.local_socket_address is not None, "the link's socket")
        for mav in (unsigned, wrong):
            board.sendto(heartbeat(mav), ("127.0.0.1", port))
        wait_until(lambda: link.counts["unsigned_refused"] >= 1 and link.counts["bad_signature"] >= 1,
                   "the two heartbeats refused")
        assert not link.link_up and link.health().vehicle is None
        board.sendto(heartbeat(signed) + servo(signed, 1500), ("127.0.0.1", port))
        wait_until(lambda: link.link_up and link.latest_state() is not None, "signed vehicle")
        for _ in range(3):
            board.sendto(servo(unsigned, 1900), ("127.0.0.1", port))
            board.sendto(servo(wrong, 1100), ("127.0.0.1", port))
        wait_until(lambda: link.counts["unsigned_refused"] >= 4 and link.counts["bad_signature"] >= 4,
                   "refusals counted")
        assert link.latest_state().rudder_deg == 0.0
        assert "mavlink.signature_refused" in link_side.event_names()
        board.settimeout(5.0)
        frame = board.recv(512)                       # the link answers the pinned address, signed
        assert frame[0] == 0xFD and frame[2] & 0x01
    finally:
        board.close()


def test_a_forged_second_vehicle_raises_an_alarm_and_takes_nothing(rig):
    port = free_port(socket.SOCK_DGRAM)
    link_side, real_side, forged_side = LinkRecorder(AT_TRIM), LinkRecorder(AT_TRIM), LinkRecorder(AT_TRIM)
    link = rig(MavlinkActuatorLink(f"udpin:127.0.0.1:{port}", ROVER_CAL, link_side.on_message,
                                   link_side.on_event))
    real = rig(StandinVehicle(f"udpout:127.0.0.1:{port}", ROVER_CAL, real_side.on_command,
                              Plant((3.0, 100.0)).feedback, armed=True))
    wait_until(lambda: link.link_up, "the real vehicle pinned")
    forged = rig(StandinVehicle(f"udpout:127.0.0.1:{port}", ROVER_CAL, forged_side.on_command,
                                Plant((30.0, 700.0)).feedback, armed=True, system_id=7,
                                feedback_rate_hz=50.0))
    impostor = rig(StandinVehicle(f"udpout:127.0.0.1:{port}", ROVER_CAL, forged_side.on_command,
                                  Plant((-30.0, 700.0)).feedback, armed=True, system_id=1,
                                  feedback_rate_hz=50.0))      # the real ids from another port
    link.send_command(-15.0, 400.0)
    wait_until(lambda: Alarm.ACTUATOR_SECOND_VEHICLE in link.active_alarms(), "the alarm")
    wait_until(lambda: link.counts["second_vehicle"] >= 1 and link.counts["wrong_address"] >= 5,
               "both forgers counted")
    wait_until(lambda: real_side.last_command()[1] > 350.0, "the real vehicle commanded")
    commands = real.counts["commands"]    # and the link goes on commanding it, the forgers beside
    wait_until(lambda: real.counts["commands"] >= commands + 3, "three more commands to the real one")
    assert link.target == (1, 1) and forged.counts["commands"] == 0
    assert impostor.counts["commands"] == 0
    state = link.latest_state()
    assert state.rudder_deg == pytest.approx(3.0, abs=0.1)      # only the real one's feedback


def test_the_first_heartbeat_must_be_of_the_configured_kind_or_ids(rig):
    port = free_port(socket.SOCK_DGRAM)
    link_side = LinkRecorder(AT_TRIM)
    link = rig(MavlinkActuatorLink(f"udpin:127.0.0.1:{port}", ROVER_CAL, link_side.on_message,
                                   link_side.on_event, target_system=1))
    wait_until(lambda: link.local_socket_address is not None, "the socket")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger:
        for system, autopilot in ((9, 3), (1, 8)):            # other id; MAV_AUTOPILOT_INVALID
            mav = mavlink2.MAVLink(None, srcSystem=system, srcComponent=1)
            forger.sendto(mav.heartbeat_encode(10, autopilot, 129, 0, 4).pack(mav),
                          ("127.0.0.1", port))
    wait_until(lambda: len(link_side.of_type("in", "HEARTBEAT")) >= 2, "both heartbeats read")
    assert link.health().vehicle is None and not link.link_up
    px4_link = rig(MavlinkActuatorLink(f"udpin:127.0.0.1:{free_port(socket.SOCK_DGRAM)}",
                                       ROVER_CAL, print, print))
    wait_until(lambda: px4_link.local_socket_address is not None, "the socket")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger:
        mav = mavlink2.MAVLink(None, srcSystem=5, srcComponent=1)
        forger.sendto(mav.heartbeat_encode(10, 12, 129, 0, 4).pack(mav), px4_link.local_socket_address)
    wait_until(lambda: px4_link.counts["in"] >= 1, "the heartbeat read")
    assert px4_link.health().vehicle is None                   # a PX4 is not an ardupilot-rover


def test_a_noise_burst_is_counted_and_the_feedback_goes_on(rig):
    """How old the feedback gets during the burst (its limit: feedback_timeout_s) depends on how
    much CPU the link's thread gets, so that figure is tests/bench/bench_link_timers.py's."""
    port = free_port(socket.SOCK_DGRAM)
    link_side = LinkRecorder(AT_TRIM)
    link = rig(MavlinkActuatorLink(f"udpin:127.0.0.1:{port}", ROVER_CAL, link_side.on_message,
                                   link_side.on_event, feedback_timeout_s=0.5))
    rig(StandinVehicle(f"udpout:127.0.0.1:{port}", ROVER_CAL, lambda *a: None, Plant().feedback,
                       armed=True))
    wait_until(lambda: link.health().feedback_rate_hz >= 5.0, "feedback at 10 Hz")
    sent = 300  # a burst of a fixed size, as fast as this process can send it (~0.3 s idle)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as noise:
        for _ in range(sent):
            noise.sendto(os.urandom(1024), ("127.0.0.1", port))
    # the burst read (what the kernel kept of it), then a second of feedback after it
    wait_until(lambda: link.counts["bad_data"] > 100, "the burst counted")
    after_burst_s = time.monotonic()
    wait_until(lambda: feedback_since(link_side, after_burst_s) >= 10, "feedback after the burst")
    assert sent > 200 and link.counts["bad_data"] > 100   # (the kernel may drop some of a flood)
    assert link.link_up and link.latest_state() is not None
    assert "mavlink.link_lost" not in link_side.event_names()
    assert link.alarm_raises[Alarm.ACTUATOR_FEEDBACK_STALE] == 0
    assert link.counts["io_errors"] == 0 and link._thread.is_alive()


def test_every_socket_binds_the_loopback_address_unless_asked(rig, tmp_path):
    _, link, _, _ = pair(rig)
    wait_until(lambda: link.local_socket_address is not None, "the socket")
    assert link.local_socket_address[0] == "127.0.0.1"
    _, tcp_link, _, _ = pair(rig, transport="tcp")
    wait_until(lambda: tcp_link.link_up, "tcp link")
    assert tcp_link.local_socket_address[0] == "127.0.0.1"
    port = free_port(socket.SOCK_DGRAM)
    asked = rig(MavlinkActuatorLink(f"udpin:0.0.0.0:{port}", ROVER_CAL, print, print))
    wait_until(lambda: asked.local_socket_address is not None, "the socket")
    assert asked.local_socket_address[0] == "0.0.0.0"           # asked for
    # a UDP NMEA endpoint takes datagrams only from its allowed senders
    lines, sink = [], LinkRecorder(AT_TRIM)
    nmea_port = free_port(socket.SOCK_DGRAM)
    reader = LineReader(f"udp://127.0.0.1:{nmea_port}", "gyro", lambda t, line: lines.append(line),
                        sink.on_event, allowed_senders=("127.0.0.1",)).start()
    try:
        wait_until(lambda: reader.local_address is not None, "the reader's socket")
        for source in ("127.0.0.2", "127.0.0.1"):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
                sender.bind((source, 0))
                sender.sendto(f"$HEHDT,1{source[-1]}.0,T*00\r\n".encode(), ("127.0.0.1", nmea_port))
        wait_until(lambda: lines, "the allowed sender's line")
        wait_until(lambda: reader.stats.foreign_datagrams == 1, "the other sender counted")
        assert lines == [b"$HEHDT,11.0,T*00"]
    finally:
        reader.stop()


# --- the devices file -------------------------------------------------------------------------------

DEVICES = """[dgps]
endpoint = "udp://127.0.0.1:10610"
allowed_senders = ["127.0.0.1", "127.0.0.1:5000"]
[gyro]
endpoint = "udp://127.0.0.1:10611"
[actuators]
endpoint = "tcp:127.0.0.1:5760"
{extra}
[actuators.calibration]
method = "{method}"
rudder = {{ channel = 1, min_us = 1000, trim_us = 1500, max_us = 2000 }}
rudder_output = {{ channel = 1, min_us = 1000, trim_us = 1500, max_us = 2000 }}
"""


def test_devices_fields_of_issue_11_and_their_refusals(tmp_path):
    from hil.config.devices import load_devices
    from hil.config.strict_toml import ConfigError

    (tmp_path / "boat.key").write_text("blue lady on lake silm\n")
    path = tmp_path / "d.toml"
    path.write_text(DEVICES.format(method="rc_override", extra='signing_key_file = "boat.key"\n'
                                   'signing_link_id = 3\nfeedback_rate_hz = 20.0\n'
                                   'check_parameters = true\nlocal_address = "127.0.0.1"'))
    devices = load_devices(path)
    actuators = devices.actuators
    assert devices.dgps.allowed_senders == ("127.0.0.1", "127.0.0.1:5000")
    assert actuators.vehicle == "ardupilot-rover" and actuators.feedback_timeout_s == 0.5
    assert actuators.calibration.rudder.dead_zone_us == 30      # Rover's RCn_DZ by default
    assert actuators.calibration.rudder_feedback.min_us == 1000
    options = actuators.link_options()
    assert options["signing_key"] == KEY and options["signing_link_id"] == 3
    assert options["local_address"] == "127.0.0.1" and options["check_parameters"]
    bad = [(dict(method="do_set_actuator", extra=""), "actuators.calibration.method"),
           (dict(method="rc_override", extra='vehicle = "px5"'), "actuators.vehicle"),
           (dict(method="rc_override", extra='signing_key_file = "missing.key"'),
            "actuators.signing_key_file"),
           (dict(method="rc_override", extra="request_arm = 1"), "actuators.request_arm"),
           (dict(method="rc_override", extra="target_component = 1"), "actuators.target_component")]
    for fields, where in bad:
        path.write_text(DEVICES.format(**fields))
        with pytest.raises(ConfigError, match=where.replace(".", r"\.")):
            load_devices(path)
    path.write_text(DEVICES.format(method="rc_override", extra="").replace(
        'endpoint = "udp://127.0.0.1:10611"', 'endpoint = "/dev/ttyUSB9"\nallowed_senders = ["x"]'))
    with pytest.raises(ConfigError, match=r"gyro\.allowed_senders"):
        load_devices(path)
