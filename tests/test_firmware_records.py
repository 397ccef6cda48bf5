"""The firmware's telemetry as the project's records (drivers/mavlink_telemetry.py,
hil/run/firmware_records.py; issue 23 part 3): messages encoded and parsed by pymavlink as a board
sends them, read in the project's frame and units, logged, and reported by `hil report`'s code."""
from __future__ import annotations

import math

import pytest

from drivers.mavlink_telemetry import FirmwareTelemetry
from drivers.mavlink_transport import mavlink2
from hil.base.frames import LocalFrame, course_deg
from hil.config.mission import load_mission
from hil.log.mcaplog import McapLog
from hil.log.runmeta import run_metadata
from hil.report.run_report import load_run, summarize
from hil.run.firmware_records import CONTROLLER, FirmwareRecords
from sim.sitl.outputs import BLUE_LADY_PARM, ServoOutputs, read_parameter_files

FRAME = LocalFrame(53.5960, 19.5630)
CALIBRATION = ServoOutputs.from_parameters(read_parameter_files([BLUE_LADY_PARM])).calibration


def from_board(make):
    """A message through pymavlink's encoder and parser, as it arrives from system 1."""
    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return mavlink2.MAVLink(None).parse_char(make(sender).pack(sender))


def board_messages(t_ms: int, north_m: float, east_m: float, psi_deg: float, v_north_m_s: float,
                   v_east_m_s: float, r_deg_s: float, steer_us: int, throttle_us: int) -> list:
    lat_deg, lon_deg = FRAME.to_geodetic(north_m, east_m)
    return [
        from_board(lambda m: m.global_position_int_encode(t_ms, round(lat_deg * 1e7), round(lon_deg * 1e7),
                                                          0, 0, round(v_north_m_s * 100),
                                                          round(v_east_m_s * 100), 0, 0)),
        from_board(lambda m: m.attitude_encode(t_ms, 0.0, 0.0, math.radians(psi_deg), 0.0, 0.0,
                                               math.radians(r_deg_s))),
        from_board(lambda m: m.servo_output_raw_encode(t_ms * 1000, 0, steer_us, 1500, throttle_us,
                                                       *[0] * 5)),
    ]


def test_nothing_until_position_attitude_and_outputs_have_come():
    telemetry = FirmwareTelemetry(FRAME, CALIBRATION)
    first, second, third = board_messages(1000, 10.0, 20.0, 45.0, 0.5, 0.5, 0.0, 1500, 1500)
    no_fix = from_board(lambda m: m.global_position_int_encode(900, 0, 0, 0, 0, 0, 0, 0, 0))
    for msg in (no_fix, first):
        telemetry.observe(msg)
    assert telemetry.estimate() is None and telemetry.command() is None
    telemetry.observe(second)
    assert telemetry.estimate() is not None and telemetry.command() is None
    telemetry.observe(third)
    assert telemetry.command() is not None


def test_position_heading_and_velocity_in_the_projects_frame():
    telemetry = FirmwareTelemetry(FRAME, CALIBRATION)
    # heading east (90 deg), sailing east at 0.8 m/s and drifting north (to port) at 0.1 m/s,
    # turning to starboard at 0.4 deg/s
    for msg in board_messages(5000, 312.0, -845.0, 90.0, 0.1, 0.8, 0.4, 1500, 1500):
        telemetry.observe(msg)
    estimate = telemetry.estimate()
    assert estimate.north_m == pytest.approx(312.0, abs=0.02)
    assert estimate.east_m == pytest.approx(-845.0, abs=0.02)
    assert estimate.psi_deg == pytest.approx(90.0)
    assert estimate.u_m_s == pytest.approx(0.8) and estimate.v_m_s == pytest.approx(-0.1)   # to port
    assert estimate.r_deg_s == pytest.approx(0.4)
    assert estimate.time_boot_ms == 5000
    for msg in board_messages(5100, 0.0, 0.0, 178.0, -0.8, 0.0, -0.2, 1500, 1500)[1:2]:   # yaw 178°
        telemetry.observe(msg)
    assert telemetry.estimate().psi_deg == pytest.approx(178.0)
    for msg in board_messages(5200, 0.0, 0.0, -179.0, -0.8, 0.0, -0.2, 1500, 1500)[:2]:
        telemetry.observe(msg)
    assert telemetry.estimate().psi_deg == pytest.approx(-179.0)
    # sailing south, heading 1 deg west of south: ahead at 0.8 cos 1°, drifting 0.8 sin 1° to port
    assert telemetry.estimate().u_m_s == pytest.approx(0.8 * math.cos(math.radians(1.0)), abs=1e-6)
    assert telemetry.estimate().v_m_s == pytest.approx(-0.8 * math.sin(math.radians(1.0)), abs=1e-6)


def test_servo_outputs_are_the_commands_rover_steering_to_starboard_is_a_negative_rudder():
    telemetry = FirmwareTelemetry(FRAME, CALIBRATION)
    for steer_us, throttle_us, rudder_deg, propeller in ((2000, 2000, -35.0, 700.0), (1000, 1500, 35.0, 0.0),
                                                         (1600, 1750, -7.0, 350.0)):
        telemetry.observe(board_messages(0, 0, 0, 0, 0, 0, 0, steer_us, throttle_us)[2])
        command = telemetry.command()
        assert (command.rudder_cmd_deg, command.propeller_cmd) == (pytest.approx(rudder_deg),
                                                                   pytest.approx(propeller))


def voyage(route, offset_m: float, rudder_us: int):
    """Board messages at 10 Hz of a boat sailing each leg of ``route`` offset_m to starboard of it,
    at the leg's course, 0.8 m/s; the leg it sails."""
    t_ms = 0
    for leg in range(route.legs_total):
        (n0, e0), (n1, e1) = route.waypoints_m[leg], route.waypoints_m[leg + 1]
        course = course_deg(n0, e0, n1, e1)
        c, s = math.cos(math.radians(course)), math.sin(math.radians(course))
        steps = int(route.leg_length_m(leg) / 0.08)
        for i in range(steps):
            along = i * 0.08
            north, east = n0 + along * c - offset_m * s, e0 + along * s + offset_m * c
            yield leg, t_ms / 1000.0, board_messages(t_ms, north, east, course, 0.8 * c, 0.8 * s, 0.0,
                                                     rudder_us, 1700)
            t_ms += 100


def test_a_logged_voyage_gives_table_7_and_the_hardware_indices(tmp_path):
    mission = load_mission()                     # the bundled route, controller "ardupilot-auto"'s log
    telemetry, records = FirmwareTelemetry(mission.frame, CALIBRATION), FirmwareRecords(mission.route)
    path = tmp_path / "auto.mcap"
    with McapLog(path, run_metadata(mission, "sim", 0)) as log:
        legs = list(voyage(mission.route, offset_m=2.0, rudder_us=1550))
        for index, (leg, t_s, messages) in enumerate(legs):
            for msg in messages:
                telemetry.observe(msg)
            log.write_records(records.tick(t_s, telemetry.estimate(), telemetry.command(), leg,
                                           complete=index == len(legs) - 1))
    summary = summarize(load_run(path))
    assert summary["finished"] and summary["legs_completed"] == summary["legs_total"] == 3
    indices = summary["indices"]
    assert indices["e_yE"] == pytest.approx(2.0, abs=0.02)         # 2 m to starboard all along
    assert indices["delta_E"] == pytest.approx(35.0 * 50 / 500)      # SERVO1 1550 µs: 3.5°
    assert indices["v_E"] == pytest.approx(0.0, abs=0.01) and indices["psi_E"] == pytest.approx(0.0, abs=0.01)
    assert indices["rudder_travel_deg_min"] == 0.0
    assert indices["cross_track_settled_m"] == pytest.approx(2.0, abs=0.02)
    assert records.cross_track_integral_m_s == pytest.approx(2.0 * legs[-1][1], rel=0.01)


def test_control_records_name_the_firmware_and_a_tick_without_telemetry_writes_nothing():
    records = FirmwareRecords(load_mission().route)
    assert records.tick(0.0, None, None, 0, False) == []
    telemetry = FirmwareTelemetry(FRAME, CALIBRATION)
    for msg in board_messages(0, -20.0, 0.0, 0.0, 0.8, 0.0, 0.0, 1500, 1500):
        telemetry.observe(msg)
    ticked = records.tick(0.1, telemetry.estimate(), telemetry.command(), -1, False)
    control = [r for r in ticked if r.topic == "/control"]
    guidance = [r for r in ticked if r.topic == "/guidance"]
    assert control[0].message == {"controller": CONTROLLER, "rudder_cmd_deg": 0.0, "propeller_cmd": 0.0}
    assert guidance[0].message["leg"] == 0
    assert guidance[0].message["cross_track_m"] == pytest.approx(0.0, abs=0.02)
    assert guidance[0].message["distance_to_waypoint_m"] == pytest.approx(420.0, abs=0.02)
