"""The firmware's own estimate as /firmware/estimate (drivers/mavlink_telemetry.py,
hil/run/firmware_records.py; issue 23 part 3): messages encoded and parsed by pymavlink as a board
sends them, as the link hands them on (drivers.mavlink_link.message_fields), read in the project's
frame and units, and as the tick's record. The firmware's own, in the loop: tests/test_sitl_run.py."""
from __future__ import annotations

import math

import pytest

from drivers.mavlink_link import message_fields
from drivers.mavlink_telemetry import FirmwareTelemetry
from drivers.mavlink_transport import mavlink2
from hil.base.frames import LocalFrame
from hil.log.contract import SCHEMAS
from hil.run.firmware_records import TOPIC, FirmwareEstimates

FRAME = LocalFrame(53.5960, 19.5630)
HELD_S = 40.0   # SITL's clock at the plant's release: the route's t = 0


def from_board(make) -> dict:
    """A message through pymavlink's encoder and parser, as it arrives from system 1, as the link
    hands it to on_message."""
    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return message_fields(mavlink2.MAVLink(None).parse_char(make(sender).pack(sender)))


def board_messages(t_ms: int, north_m: float, east_m: float, psi_deg: float, v_north_m_s: float,
                   v_east_m_s: float, r_deg_s: float) -> list[dict]:
    lat_deg, lon_deg = FRAME.to_geodetic(north_m, east_m)
    return [
        from_board(lambda m: m.global_position_int_encode(t_ms, round(lat_deg * 1e7), round(lon_deg * 1e7),
                                                          0, 0, round(v_north_m_s * 100),
                                                          round(v_east_m_s * 100), 0, 0)),
        from_board(lambda m: m.attitude_encode(t_ms, 0.0, 0.0, math.radians(psi_deg), 0.0, 0.0,
                                               math.radians(r_deg_s))),
    ]


def test_nothing_until_a_position_with_a_fix_and_an_attitude_have_come():
    telemetry = FirmwareTelemetry(FRAME)
    position, attitude = board_messages(1000, 10.0, 20.0, 45.0, 0.5, 0.5, 0.0)
    no_fix = from_board(lambda m: m.global_position_int_encode(900, 0, 0, 0, 0, 0, 0, 0, 0))
    outputs = from_board(lambda m: m.servo_output_raw_encode(0, 0, 1500, 1500, 1500, *[0] * 5))
    assert not telemetry.observe(no_fix) and not telemetry.observe(outputs)
    assert telemetry.observe(position) and telemetry.estimate() is None
    no_yaw = dict(attitude, yaw=None)                       # a NaN, as the link hands it on
    assert not telemetry.observe(no_yaw) and telemetry.estimate() is None
    assert telemetry.observe(attitude) and telemetry.estimate() is not None


def test_position_heading_and_velocity_in_the_projects_frame():
    telemetry = FirmwareTelemetry(FRAME)
    # heading east (90 deg), sailing east at 0.8 m/s and drifting north (to port) at 0.1 m/s,
    # turning to starboard at 0.4 deg/s
    for fields in board_messages(5000, 312.0, -845.0, 90.0, 0.1, 0.8, 0.4):
        telemetry.observe(fields)
    estimate = telemetry.estimate()
    assert estimate.north_m == pytest.approx(312.0, abs=0.02)
    assert estimate.east_m == pytest.approx(-845.0, abs=0.02)
    assert estimate.psi_deg == pytest.approx(90.0)
    assert estimate.u_m_s == pytest.approx(0.8) and estimate.v_m_s == pytest.approx(-0.1)   # to port
    assert estimate.r_deg_s == pytest.approx(0.4)
    assert estimate.time_boot_ms == 5000
    telemetry.observe(board_messages(5100, 0.0, 0.0, 178.0, -0.8, 0.0, -0.2)[1])   # yaw 178°
    assert telemetry.estimate().psi_deg == pytest.approx(178.0)
    for fields in board_messages(5200, 0.0, 0.0, -179.0, -0.8, 0.0, -0.2):
        telemetry.observe(fields)
    assert telemetry.estimate().psi_deg == pytest.approx(-179.0)
    # sailing south, heading 1 deg west of south: ahead at 0.8 cos 1°, drifting 0.8 sin 1° to port
    assert telemetry.estimate().u_m_s == pytest.approx(0.8 * math.cos(math.radians(1.0)), abs=1e-6)
    assert telemetry.estimate().v_m_s == pytest.approx(-0.8 * math.sin(math.radians(1.0)), abs=1e-6)


def route_time_s(sitl_s: float) -> float:
    return sitl_s - HELD_S


def test_a_record_at_the_tick_after_new_messages_stamped_on_their_arrival_with_estimates_fields():
    firmware = FirmwareEstimates(FRAME)
    assert firmware.record(0.0, -1.0, route_time_s) is None
    position, attitude = board_messages(41000, -20.0, 3.0, 10.0, 0.8, 0.0, 0.0)
    firmware.observe("out", HELD_S + 0.9, position)         # what the gateway sent: not the board's
    firmware.observe("out", HELD_S + 0.9, attitude)
    assert firmware.record(1.0, 0.9, route_time_s) is None
    firmware.observe("in", HELD_S + 1.03, position)
    assert firmware.record(1.1, 1.0, route_time_s) is None   # no attitude yet
    firmware.observe("in", HELD_S + 1.14, attitude)
    record = firmware.record(1.2, 1.1, route_time_s)
    assert record.topic == TOPIC == "/firmware/estimate" and record.t_s == pytest.approx(1.14)
    assert set(record.message) == set(SCHEMAS["/estimate"]["properties"]) == set(SCHEMAS[TOPIC]["required"])
    assert record.message["x_m"] == pytest.approx(-20.0, abs=0.02)
    assert record.message["y_m"] == pytest.approx(3.0, abs=0.02)
    assert record.message["psi_deg"] == pytest.approx(10.0)
    assert record.message["u_m_s"] == pytest.approx(0.8 * math.cos(math.radians(10.0)), abs=1e-6)
    assert firmware.record(1.3, 1.2, route_time_s) is None   # nothing new: nothing logged twice
    firmware.observe("in", HELD_S + 0.5, attitude)           # arrived before the last tick's time
    assert firmware.record(1.4, 1.3, route_time_s).t_s == pytest.approx(1.3 + 1e-9)
    firmware.observe("in", HELD_S + 2.0, attitude)           # after this tick's time
    assert firmware.record(1.5, 1.4, route_time_s).t_s == pytest.approx(1.5)
