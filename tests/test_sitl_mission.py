"""A route as an ArduPilot Rover mission (drivers/mavlink_mission.py, issue 23 part 3).

The items are checked without I/O (and read back by the project's own mission-item reader), the
protocol against a board peer written with pymavlink on a real UDP socket (it drops the first
MISSION_COUNT and repeats a request, as a lossy link would), the progress from pymavlink-encoded
messages; with ``ARDUPILOT_SITL``, the real firmware sails a two-leg route on the Blue Lady plant in
AUTO (tests/sitl_mission_session.py).
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from drivers.mavlink_mission import (
    AUTO_MODE,
    DO_CHANGE_SPEED,
    NAV_WAYPOINT,
    MissionError,
    MissionLink,
    MissionProgress,
    route_mission,
)
from drivers.mavlink_transport import mavlink2, mavutil
from hil.base.frames import LocalFrame
from hil.config.exchange.mission_items import MissionItem, route_of_items
from hil.config.strict_toml import ConfigError
from hil.core.guidance import Route
from sim.sitl.firmware import ENVIRONMENT_VARIABLE

FRAME = LocalFrame(53.5960, 19.5630)
ROUTE = Route(((0.0, 0.0), (400.0, 0.0), (600.0, 120.0), (700.0, 400.0)), (30.0, 25.0, 12.0, 20.0),
              (0.8, 0.5, 0.5))
SESSION = Path(__file__).with_name("sitl_mission_session.py")
SITL = os.environ.get(ENVIRONMENT_VARIABLE)


# -- the items, without I/O ----------------------------------------------------------------------

def test_item_zero_is_home_and_each_waypoint_an_item_at_localframes_latitude_and_longitude():
    mission = route_mission(ROUTE, FRAME)
    home = mission.items[0]
    assert (home.seq, home.command, home.x, home.y) == (0, NAV_WAYPOINT, 535960000, 195630000)
    assert [item.seq for item in mission.items] == list(range(len(mission.items)))
    assert mission.waypoint_seqs == (1, 2, 4, 5)
    for (north_m, east_m), seq in zip(ROUTE.waypoints_m, mission.waypoint_seqs):
        item = mission.items[seq]
        assert item.command == NAV_WAYPOINT and item.frame == mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
        back = FRAME.to_local(item.x / 1e7, item.y / 1e7)
        assert math.hypot(back[0] - north_m, back[1] - east_m) < 0.02     # 1e-7 deg is 1.1 cm
    assert mission.waypoint_of_seq(3) is None and mission.waypoint_of_seq(4) == 2


def test_a_speed_change_follows_the_waypoint_whose_leg_changes_speed_and_only_there():
    mission = route_mission(ROUTE, FRAME)
    changes = [(item.seq, item.params[:3]) for item in mission.items if item.command == DO_CHANGE_SPEED]
    assert changes == [(3, (float(mavlink2.SPEED_TYPE_GROUNDSPEED), 0.5, -1.0))]   # after waypoint 1
    assert mission.parameters() == {"WP_RADIUS": 12.0, "WP_SPEED": 0.8}         # smallest of 1..N
    same_speed = Route(ROUTE.waypoints_m, ROUTE.acceptance_radii_m, (0.8, 0.8, 0.8))
    assert not [i for i in route_mission(same_speed, FRAME).items if i.command == DO_CHANGE_SPEED]


def test_the_projects_own_mission_item_reader_reads_the_route_back():
    mission = route_mission(ROUTE, FRAME)

    def error(where: str, text: str) -> ConfigError:
        return ConfigError(f"{where}: {text}")
    items = [MissionItem(f"items[{i.seq}]", i.command, i.frame, (*i.params, i.x / 1e7, i.y / 1e7, i.z))
             for i in mission.items[1:]]
    geo = route_of_items(items, error)
    # leg 0's speed is WP_SPEED (no item), the reader's "default": None; the change holds from leg 1
    assert geo.leg_speeds_m_s == (None, 0.5, 0.5)
    assert [w.acceptance_radius_m for w in geo.waypoints] == list(ROUTE.acceptance_radii_m)


# -- the protocol, against a board written with pymavlink ----------------------------------------

class Board(threading.Thread):
    """The board's side of the mission, parameter, arming and mode exchanges (ArduPilot's answers),
    on a pymavlink udpin socket. Drops the first MISSION_COUNT; asks for item 1 twice."""

    def __init__(self, refuse_with: int | None = None, keep_parameter: str = "") -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1)
        self.port = self.conn.port.getsockname()[1]
        self.refuse_with, self.keep_parameter = refuse_with, keep_parameter
        self.items: dict[int, object] = {}
        self.parameters: dict[str, float] = {}
        self.counts_seen, self.armed, self.mode, self.repeated = 0, False, 0, False
        self.running = True

    def run(self) -> None:
        while self.running:
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is None:
                continue
            self.conn.mav.heartbeat_send(mavlink2.MAV_TYPE_SURFACE_BOAT, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                         128 if self.armed else 0, self.mode, 0)
            self.handle(msg)

    def handle(self, msg) -> None:
        kind, mav = msg.get_type(), self.conn.mav
        if kind == "MISSION_COUNT":
            self.counts_seen += 1
            self.total = msg.count
            if self.counts_seen > 1:                             # the first one is "lost"
                mav.mission_request_int_send(255, 0, 0, 0)
        elif kind == "MISSION_ITEM_INT":
            self.items[msg.seq] = msg
            if msg.seq == 1 and not self.repeated:
                self.repeated = True
                mav.mission_request_int_send(255, 0, 1, 0)       # as if our item 1 had been lost
            elif msg.seq + 1 < self.total:
                mav.mission_request_int_send(255, 0, msg.seq + 1, 0)
            else:
                mav.mission_ack_send(255, 0, self.refuse_with or mavlink2.MAV_MISSION_ACCEPTED, 0)
        elif kind == "PARAM_SET":
            value = 99.0 if msg.param_id == self.keep_parameter else msg.param_value
            self.parameters[msg.param_id] = value
            mav.param_value_send(msg.param_id.encode(), value, mavlink2.MAV_PARAM_TYPE_REAL32, 100, 1)
        elif kind == "COMMAND_LONG" and msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 == 1.0
        elif kind == "COMMAND_LONG" and msg.command == mavlink2.MAV_CMD_DO_SET_MODE:
            self.mode = int(msg.param2)


@pytest.fixture
def board_and_link():
    made = []

    def make(**options):
        board = Board(**options)
        board.start()
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{board.port}", source_system=255)
        conn.mav.heartbeat_send(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        made.append((board, conn))
        return board, MissionLink(conn, target=(1, 1), timeout_s=0.5, retries=4)
    yield make
    for board, conn in made:
        board.running = False
        board.join(5.0)
        board.conn.close()
        conn.close()


def test_upload_params_arm_and_auto_reach_the_board_through_a_lost_count_and_a_repeated_request(
        board_and_link):
    board, link = board_and_link()
    mission = route_mission(ROUTE, FRAME)
    link.start_auto(mission, arm_wait_s=30.0)
    assert board.counts_seen >= 2
    assert sorted(board.items) == list(range(len(mission.items)))
    for item in mission.items:
        got = board.items[item.seq]
        assert (got.command, got.frame, got.x, got.y, got.mission_type) == (item.command, item.frame,
                                                                             item.x, item.y, 0)
    assert board.parameters == {"WP_RADIUS": 12.0, "WP_SPEED": pytest.approx(0.8)}
    assert board.armed and board.mode == AUTO_MODE


def test_a_refused_upload_and_an_unconfirmed_parameter_are_one_line_errors(board_and_link):
    _, link = board_and_link(refuse_with=mavlink2.MAV_MISSION_NO_SPACE, keep_parameter="WP_SPEED")
    with pytest.raises(MissionError, match="refused: MAV_MISSION_NO_SPACE"):
        link.upload(route_mission(ROUTE, FRAME).items)
    with pytest.raises(MissionError, match="WP_SPEED = 0.8 not confirmed"):
        link.set_parameter("WP_SPEED", 0.8)


def test_a_silent_board_fails_the_upload_after_its_retries():
    conn = mavutil.mavlink_connection("udpout:127.0.0.1:9", source_system=255)   # discard: nobody
    try:
        link = MissionLink(conn, target=(1, 1), timeout_s=0.2, retries=2)
        with pytest.raises(MissionError, match="no answer to MISSION_COUNT 6 after 2 tries"):
            link.upload(route_mission(ROUTE, FRAME).items)
    finally:
        conn.close()


# -- the progress, from the board's messages -------------------------------------------------------

def encoded(make) -> object:
    """A message through pymavlink's encoder and parser, as it arrives from a board."""
    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    receiver = mavlink2.MAVLink(None)
    return receiver.parse_char(make(sender).pack(sender))


def test_progress_follows_mission_current_and_reached_as_rover_reports_them():
    progress = MissionProgress(route_mission(ROUTE, FRAME))       # waypoint seqs 1, 2, 4, 5
    assert progress.active_leg == 0 and not progress.complete
    progress.observe(encoded(lambda m: m.mission_current_encode(1)))
    assert progress.active_leg == 0 and progress.waypoints_reached == []
    progress.observe(encoded(lambda m: m.mission_current_encode(2)))
    assert progress.active_leg == 0 and progress.waypoints_reached == [0]
    # Rover reports the DO item it started after waypoint 1 (seq 3): waypoint 1 is reached
    progress.observe(encoded(lambda m: m.mission_item_reached_encode(3)))
    assert progress.waypoints_reached == [0, 1]
    progress.observe(encoded(lambda m: m.mission_current_encode(4)))
    assert progress.active_leg == 1
    progress.observe(encoded(lambda m: m.mission_current_encode(5)))
    assert progress.active_leg == 2 and progress.waypoints_reached == [0, 1, 2] and not progress.complete
    progress.observe(encoded(lambda m: m.statustext_encode(6, b"Mission Complete")))
    assert progress.complete and progress.active_leg == 2


# -- the real firmware ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def short_route(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("sitl-mission") / "short.json"
    done = subprocess.run([sys.executable, str(SESSION), "auto", str(out), "--route", "short",
                           "--speedup", "15", "--rate", "400"],
                          env=dict(os.environ, PYTHONPATH=str(SESSION.parents[1])), capture_output=True,
                          text=True, timeout=2400)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text())


needs_firmware = pytest.mark.skipif(not (SITL and Path(SITL).is_file()),
                                    reason=f"no ArduPilot SITL binary (${ENVIRONMENT_VARIABLE} not set)")


@needs_firmware
@pytest.mark.realtime
def test_the_firmware_takes_the_mission_and_sails_it_to_the_last_waypoint(short_route):
    assert short_route["complete"] and short_route["waypoints_reached"] == [0, 1, 2]
    assert "Flight plan received" in short_route["statustext"]
    echoes = {m["param_id"]: m["param_value"] for m in short_route["telemetry"]
              if m["mavpackettype"] == "PARAM_VALUE"}
    assert echoes["WP_RADIUS"] == 10.0 and echoes["WP_SPEED"] == pytest.approx(0.5)
    truth = short_route["truth"]
    waypoints = short_route["route"]["waypoints_m"]
    for k in (0, 1):     # the circles the firmware reached (the last one it may pass abeam)
        closest = min(math.hypot(r["north"] - waypoints[k][0], r["east"] - waypoints[k][1]) for r in truth)
        assert closest <= 10.0, (k, closest)
    assert [leg for leg in dict.fromkeys(r["leg"] for r in truth) if leg >= 0] == [0, 1]


@needs_firmware
@pytest.mark.realtime
def test_the_speed_change_after_waypoint_one_is_sailed(short_route):
    def speeds(leg: int) -> list[float]:
        return [r["u"] for r in short_route["truth"] if r["leg"] == leg
                and r["t"] > short_route["auto_at_s"] + 60.0]
    assert "speed: 0.8 m/s" in short_route["statustext"]
    # the hull gains speed at ATC_ACCEL_MAX (0.008 m/s/s) and the last leg ends in a stop at the
    # same rate, so leg 1's mean is not its set speed; Rover's throttle, proportional to the speed
    # asked, overshoots it (0.90 m/s measured: the hull's propeller curve does not pass through 0)
    assert sum(speeds(0)) / len(speeds(0)) == pytest.approx(0.5, abs=0.15)
    assert max(speeds(0)) < 0.7
    assert 0.75 <= max(speeds(1)) <= 1.0
