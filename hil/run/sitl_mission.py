"""The minimum of a route as an ArduPilot Rover mission, for ``ardupilot-auto`` where the project's
mission module (drivers/mavlink_mission.py, issue 23 part 3) is not there: parameters, upload, arm,
mode, over a pymavlink connection.

Usage::

    board = MinimalMission(conn)                       # conn: pymavlink, the board's heartbeat seen
    board.set_parameters({"WP_RADIUS": 30.0, "WP_SPEED": 0.8})
    board.upload(mission_items(mission.route, mission.frame))
    board.arm(); board.set_mode(AUTO_MODE)

Items: seq 0 home (the frame's origin: SITL's home), then one MAV_CMD_NAV_WAYPOINT per route
waypoint at LocalFrame's latitude and longitude (the physics tells SITL the offsets that make its
geodesy LocalFrame's), and a MAV_CMD_DO_CHANGE_SPEED after waypoint k where leg k's speed differs
from the one before. WP_RADIUS is the smallest circle of acceptance (Rover has one radius for all),
WP_SPEED leg 0's speed. Every wait is on the wall clock with a bound; a refusal is MissionError.
"""
from __future__ import annotations

import time
from typing import Any

from drivers.mavlink_transport import mavlink2
from hil.base.frames import LocalFrame

AUTO_MODE = 10
"""Rover's custom mode AUTO."""
_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED


class MissionError(RuntimeError):
    """The board refused or did not answer (one line)."""


def mission_parameters(route: Any) -> dict[str, float]:
    """WP_RADIUS (the smallest circle of waypoints 1..N, m) and WP_SPEED (leg 0's, m/s)."""
    return {"WP_RADIUS": float(min(route.acceptance_radii_m[1:])),
            "WP_SPEED": float(route.leg_speeds_m_s[0])}


def mission_items(route: Any, frame: LocalFrame) -> list[tuple[int, float, float, list[float]]]:
    """(command, lat deg, lon deg, params 1-4) per item, seq 0 the home."""
    items = [(mavlink2.MAV_CMD_NAV_WAYPOINT, frame.origin_lat_deg, frame.origin_lon_deg, [0.0] * 4)]
    speed = route.leg_speeds_m_s[0]
    for k, (north_m, east_m) in enumerate(route.waypoints_m):
        lat_deg, lon_deg = frame.to_geodetic(north_m, east_m)
        items.append((mavlink2.MAV_CMD_NAV_WAYPOINT, lat_deg, lon_deg,
                      [0.0, route.acceptance_radii_m[k], 0.0, 0.0]))
        if 0 < k < len(route.leg_speeds_m_s) and route.leg_speeds_m_s[k] != speed:
            speed = route.leg_speeds_m_s[k]
            items.append((mavlink2.MAV_CMD_DO_CHANGE_SPEED, 0.0, 0.0, [1.0, speed, -1.0, 0.0]))
    return items


class MinimalMission:
    """Parameters, upload, arming and mode on one board (module docstring)."""

    def __init__(self, conn: Any, wait_s: float = 60.0, retry_s: float = 2.0) -> None:
        self.conn, self.wait_s, self.retry_s = conn, wait_s, retry_s
        self.target = (conn.target_system or 1, conn.target_component or 1)

    def _until(self, done, ask, what: str, types: list[str]) -> Any:
        """ask() every retry_s until a message of types makes done(msg) true, within wait_s."""
        deadline, next_ask = time.monotonic() + self.wait_s, 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_ask:
                ask()
                next_ask = time.monotonic() + self.retry_s
            msg = self.conn.recv_match(type=types, blocking=True, timeout=0.1)
            if msg is not None and msg.get_srcSystem() == self.target[0] and done(msg):
                return msg
        raise MissionError(f"no {what} within {self.wait_s:g} s")

    def set_parameters(self, values: dict[str, float]) -> None:
        for name, value in values.items():
            self._until(lambda m, n=name, v=value: m.param_id.rstrip("\x00") == n
                        and abs(m.param_value - v) < 1e-4 * max(1.0, abs(v)),
                        lambda n=name, v=value: self.conn.mav.param_set_send(
                            *self.target, n.encode(), v, mavlink2.MAV_PARAM_TYPE_REAL32),
                        f"PARAM_VALUE {name} = {value:g}", ["PARAM_VALUE"])

    def upload(self, items: list[tuple[int, float, float, list[float]]]) -> None:
        """MISSION_COUNT, each MISSION_REQUEST(_INT) answered with MISSION_ITEM_INT, MISSION_ACK."""
        requested = []

        def ask() -> None:  # MISSION_COUNT again only while the board has asked for nothing
            if not requested:
                self.conn.mav.mission_count_send(*self.target, len(items), 0)

        def answer(msg: Any) -> bool:
            if msg.get_type() == "MISSION_ACK":
                if not requested:
                    return False        # an answer to an earlier exchange
                if msg.type != mavlink2.MAV_MISSION_ACCEPTED:
                    raise MissionError(f"mission refused: MISSION_ACK type {msg.type}")
                return True
            requested.append(msg.seq)
            command, lat_deg, lon_deg, params = items[msg.seq]
            frame = (mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT if command == mavlink2.MAV_CMD_NAV_WAYPOINT
                     else mavlink2.MAV_FRAME_MISSION)
            self.conn.mav.mission_item_int_send(*self.target, msg.seq, frame, command, 0, 1, *params,
                                                round(lat_deg * 1e7), round(lon_deg * 1e7), 0.0, 0)
            return False
        self._until(answer, ask, "MISSION_ACK", ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"])

    def _command(self, command: int, *params: float) -> None:
        self.conn.mav.command_long_send(*self.target, command, 0, *(list(params) + [0.0] * (7 - len(params))))

    def arm(self) -> None:
        self._until(lambda hb: bool(hb.base_mode & _ARMED),
                    lambda: self._command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
                    "armed heartbeat", ["HEARTBEAT"])

    def set_mode(self, custom_mode: int) -> None:
        self._until(lambda hb: hb.custom_mode == custom_mode,
                    lambda: self._command(mavlink2.MAV_CMD_DO_SET_MODE,
                                          float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                          float(custom_mode)),
                    f"heartbeat in mode {custom_mode}", ["HEARTBEAT"])
