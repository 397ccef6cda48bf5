"""Issue 22 part 4: the actuator link keeps its vehicle's heartbeats under a flood from other senders
on its UDP endpoint. 10^5 datagrams at ~1 900/s made the gateway miss the real vehicle's heartbeats
(three failsafe stops): every datagram was parsed and logged before the pinning check, and the
socket's default receive buffer (~200 kB) held a tenth of a second of the flood, so the vehicle's
heartbeats were dropped by the kernel behind the backlog.

Here: the link listens (``udpin``, as on the boat behind a radio bridge or MAVProxy), the stand-in
vehicle heartbeats to it at 1 Hz from its own socket, and another socket sends 20 000 datagrams of
valid MAVLink from another system (the costliest kind: each one would parse) as fast as it can,
bounded by count, while the link's on_message does what the gateway's does (hil.run.boat: the
message body and its JSON, twice). Every flood datagram must be read and set aside (none dropped
at the socket, where the vehicle's heartbeats would be dropped too), and no link lost. Before the
fix the link read about 13 000 of the 20 000 here. Waits are on conditions only.
"""
from __future__ import annotations

import json
import socket
import threading

import pytest

from drivers.calibration import ActuatorCalibration, PwmChannel
from drivers.mavlink_link import MavlinkActuatorLink, mavlink2
from drivers.mavlink_schema import message_body
from hil.base.alarm_names import Alarm
from sim.standins.vehicle import StandinVehicle
from support import LinkRecorder, free_port, wait_until

pytestmark = pytest.mark.realtime

CAL = ActuatorCalibration(rudder=PwmChannel(1, dead_zone_us=30), throttle=PwmChannel(3, dead_zone_us=30))
FLOOD_DATAGRAMS = 20_000
FLOOD_RATE_HZ = 50_000.0  # as fast as a Python sender goes here (~25 000/s), bounded by the count


def flood_packets() -> list[bytes]:
    """Valid MAVLink 2 from system 42 (not a vehicle: ATTITUDE and a GCS heartbeat mixed in)."""
    mav = mavlink2.MAVLink(None, srcSystem=42, srcComponent=1)
    packets = [mav.attitude_encode(i, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mav) for i in range(50)]
    packets.append(mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                        0, 0, 0).pack(mav))
    return packets


def flood(port: int, done: threading.Event, sent: list[int]) -> None:
    packets = flood_packets()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        sender.bind(("127.0.0.1", 0))
        period_s = 1.0 / FLOOD_RATE_HZ
        pace = threading.Event()
        for i in range(FLOOD_DATAGRAMS):
            try:
                sender.sendto(packets[i % len(packets)], ("127.0.0.1", port))
            except OSError:
                pass  # the receiver's buffer is full: the flood goes on, as a real one would
            sent[0] += 1
            if i % 20 == 19:
                pace.wait(20 * period_s)
    done.set()


def test_heartbeats_survive_a_flood_from_another_sender(rig):
    port = free_port(socket.SOCK_DGRAM)
    vehicle_side, link_side = LinkRecorder((0.0, 0.0)), LinkRecorder((0.0, 0.0))

    def on_message(direction: str, t_s: float, fields: dict) -> None:  # as hil.run.boat's
        body = message_body(fields)
        json.dumps(body), json.dumps(body)
        link_side.on_message(direction, t_s, fields)

    link = rig(MavlinkActuatorLink(f"udpin:127.0.0.1:{port}", CAL, on_message,
                                   link_side.on_event, link_timeout_s=2.0))
    vehicle = rig(StandinVehicle(f"udpout:127.0.0.1:{port}", CAL, vehicle_side.on_command,
                                 lambda: (0.0, 0.0), armed=True))
    link.start()
    vehicle.start()
    wait_until(lambda: link.link_up, "the vehicle pinned and its link up")
    heartbeats_before = link.counts["heartbeats_in"]
    done, sent = threading.Event(), [0]
    threading.Thread(target=flood, args=(port, done, sent), daemon=True).start()
    wait_until(done.is_set, f"{FLOOD_DATAGRAMS} flood datagrams sent", timeout_s=120.0)
    # the link went on hearing its vehicle through the flood (one heartbeat a second) ...
    during = link.counts["heartbeats_in"] - heartbeats_before
    wait_until(lambda: link.counts["heartbeats_in"] - heartbeats_before >= during + 2,
               "two more vehicle heartbeats after the flood")
    assert "mavlink.link_lost" not in link_side.event_names()
    assert link.alarm_raises[Alarm.ACTUATOR_LINK_LOST] == 0
    assert link.link_up
    # ... read every flood datagram (none dropped at the socket) and set it aside, not believed:
    # no second vehicle, nothing pinned anew
    wait_until(lambda: link.counts["other_sources"] >= FLOOD_DATAGRAMS,
               f"all {FLOOD_DATAGRAMS} flood datagrams read (read so far: "
               f"{link.counts['other_sources']})", timeout_s=10.0)
    assert link.target == (1, mavlink2.MAV_COMP_ID_AUTOPILOT1)
    assert link.alarm_raises[Alarm.ACTUATOR_SECOND_VEHICLE] == 0
