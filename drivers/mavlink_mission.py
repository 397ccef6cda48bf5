"""A route as an ArduPilot Rover mission: upload, WP_RADIUS/WP_SPEED, arm, AUTO, and its progress.

Usage (``conn`` a pymavlink connection to the board, its heartbeat seen)::

    mission = route_mission(mission.route, mission.frame)        # pure: the items, no I/O
    link = MissionLink(conn, observe=keep)                      # keep(msg): every message read
    link.set_parameters(mission.parameters())                   # WP_RADIUS, WP_SPEED, confirmed
    link.upload(mission.items)                                  # MISSION_COUNT ... MISSION_ACK
    link.arm()                                                  # waits for the armed heartbeat
    link.set_mode(AUTO_MODE)                                    # custom mode 10: sailing
    progress = MissionProgress(mission)                         # fed every message afterwards
    progress.observe(msg); progress.active_leg; progress.complete

**The items** (:func:`route_mission`; ``route`` is anything with ``waypoints_m`` (north, east m in
``frame``), ``acceptance_radii_m`` and ``leg_speeds_m_s``, as hil.core.guidance.Route):

- seq 0 is home (ArduPilot's convention: the board keeps its home in slot 0 and rewrites it when it
  arms): MAV_CMD_NAV_WAYPOINT at ``home`` (default the frame's origin, which is SITL's home for the
  JSON physics);
- then one MAV_CMD_NAV_WAYPOINT per route waypoint, MAV_FRAME_GLOBAL_RELATIVE_ALT, altitude 0,
  latitude and longitude ×1e7 from ``LocalFrame.to_geodetic`` — the same geodesy the SITL physics
  uses (sim.sitl.protocol.ardupilot_position_m tells SITL the offsets that make its latitude and
  longitude LocalFrame's), so the firmware's waypoints are ours to the centimetre. Waypoint 0 (the
  start of leg 0) is an item too: the boat first makes for it, then sails leg 0 from it as our
  guidance does. param2 carries the waypoint's circle for a reader of the mission; Rover ignores it
  (it keeps param1 only, a hold time, 0 here) and takes one radius for all, WP_RADIUS;
- a MAV_CMD_DO_CHANGE_SPEED (ground speed, m/s; throttle −1: unchanged) after waypoint k wherever
  leg k's speed differs from the one sailed before (never for leg 0: WP_SPEED is leg 0's). ArduPilot
  starts the DO commands that follow a NAV command when that NAV command completes (AP_Mission:
  advance_current_nav_cmd), so the new speed holds from waypoint k on: leg k.

**Parameters** (:meth:`RouteMission.parameters`): WP_RADIUS = the smallest circle of waypoints 1..N
(the board's one radius; a waypoint is reached inside it or once passed, AR_WPNav), WP_SPEED = leg
0's speed (the approach to waypoint 0 and leg 0).

**The protocol** (:class:`MissionLink`; MAVLink's mission microservice, mission type 0): MISSION_COUNT,
then the board asks for each item with MISSION_REQUEST_INT (or MISSION_REQUEST) and gets it as
MISSION_ITEM_INT, and ends with MISSION_ACK (type MAV_MISSION_ACCEPTED, else :class:`MissionError`
naming the result). MISSION_COUNT is sent again when no request comes within ``timeout_s``, up to
``retries`` times; a request repeated by the board is answered again. PARAM_SET is confirmed by the
PARAM_VALUE echo (equal as a float32), sent again after ``timeout_s``. Arming
(MAV_CMD_COMPONENT_ARM_DISARM) and the mode (MAV_CMD_DO_SET_MODE, custom mode) are asked again
every ``timeout_s`` until the board's heartbeat says so, or ``wait_s`` has passed (the EKF may not
be ready to arm yet: the board's last "PreArm:" text is in the error). Every wait is wall-clock;
the board's own clock (SITL's) may run at any multiple of it. Every message read while waiting is
handed to ``observe`` (so a caller loses none of the board's telemetry).

**Progress** (:class:`MissionProgress`, pure): MISSION_CURRENT (the NAV item sailed for),
MISSION_ITEM_REACHED, and the STATUSTEXT "Mission Complete" that Rover sends when it leaves the
mission. Rover 4.7 reports MISSION_ITEM_REACHED with the seq of the last item it *started* (the
DO_CHANGE_SPEED after a waypoint, measured), so a report of seq s means every waypoint whose NAV
item is at or before s, and MISSION_CURRENT moving on to waypoint k's item means waypoints before k.
``active_leg``: the route leg sailed (making for waypoint k + 1 is leg k; making for waypoint 0
counts as leg 0); ``waypoints_reached``: the route waypoints reached, in order;
``complete``: "Mission Complete" seen or the last waypoint reached.
"""
from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from drivers.mavlink_transport import mavlink2
from hil.base.frames import LocalFrame

AUTO_MODE = 10
"""Rover's custom mode AUTO (the mission)."""
MANUAL_MODE = 0
ACRO_MODE = 1
HOLD_MODE = 4
NAV_WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT
DO_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED
WAYPOINT_FRAME = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
COMMAND_FRAME = mavlink2.MAV_FRAME_MISSION
MISSION_TYPE = mavlink2.MAV_MISSION_TYPE_MISSION
MISSION_COMPLETE_TEXT = "Mission Complete"
ARMED_FLAG = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
_ACK_NAMES = {value: entry.name for value, entry in mavlink2.enums["MAV_MISSION_RESULT"].items()}


class RouteLike(Protocol):
    """What a route must offer (hil.core.guidance.Route does)."""
    waypoints_m: Sequence[tuple[float, float]]
    acceptance_radii_m: Sequence[float]
    leg_speeds_m_s: Sequence[float]


class MissionError(RuntimeError):
    """The board refused or did not answer an upload, a parameter, arming or a mode (one line)."""


@dataclass(frozen=True, slots=True)
class MissionItemInt:
    """One MISSION_ITEM_INT's fields: seq, frame, command, param1..4, x = lat·1e7, y = lon·1e7
    (int), z altitude (m)."""
    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int = 0
    y: int = 0
    z: float = 0.0


@dataclass(frozen=True)
class RouteMission:
    """A route's mission (module docstring): ``items`` from seq 0 (home); ``waypoint_seqs[k]`` the
    seq of route waypoint k; WP_RADIUS (m) and WP_SPEED (m/s) to set before AUTO."""
    items: tuple[MissionItemInt, ...]
    waypoint_seqs: tuple[int, ...]
    wp_radius_m: float
    wp_speed_m_s: float

    def parameters(self) -> dict[str, float]:
        """{WP_RADIUS, WP_SPEED} for :meth:`MissionLink.set_parameters`."""
        return {"WP_RADIUS": self.wp_radius_m, "WP_SPEED": self.wp_speed_m_s}

    def waypoint_of_seq(self, seq: int) -> int | None:
        """The route waypoint whose NAV item is ``seq`` (None for home or a DO item)."""
        try:
            return self.waypoint_seqs.index(seq)
        except ValueError:
            return None


def _waypoint_item(seq: int, lat_deg: float, lon_deg: float, radius_m: float) -> MissionItemInt:
    return MissionItemInt(seq, WAYPOINT_FRAME, NAV_WAYPOINT, (0.0, radius_m, 0.0, math.nan),
                          round(lat_deg * 1e7), round(lon_deg * 1e7), 0.0)


def route_mission(route: RouteLike, frame: LocalFrame,
                  home: tuple[float, float] | None = None) -> RouteMission:
    """The mission items and parameters of a route in ``frame`` (module docstring); ``home`` (lat,
    lon deg) for item 0, default the frame's origin."""
    home_lat, home_lon = home if home is not None else (frame.origin_lat_deg, frame.origin_lon_deg)
    items = [_waypoint_item(0, home_lat, home_lon, 0.0)]
    seqs: list[int] = []
    speeds = list(route.leg_speeds_m_s)
    for k, (north_m, east_m) in enumerate(route.waypoints_m):
        lat_deg, lon_deg = frame.to_geodetic(north_m, east_m)
        seqs.append(len(items))
        items.append(_waypoint_item(len(items), lat_deg, lon_deg, route.acceptance_radii_m[k]))
        if 0 < k < len(speeds) and speeds[k] != speeds[k - 1]:
            items.append(MissionItemInt(len(items), COMMAND_FRAME, DO_CHANGE_SPEED,
                                        (float(mavlink2.SPEED_TYPE_GROUNDSPEED), speeds[k], -1.0, 0.0)))
    return RouteMission(tuple(items), tuple(seqs), min(route.acceptance_radii_m[1:]), speeds[0])


def float32(value: float) -> float:
    """value as the board stores a REAL32 parameter."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


@dataclass
class MissionLink:
    """The mission, parameter, arming and mode exchanges with one board (module docstring) on a
    pymavlink connection ``conn``; ``target`` (system, component), default the connection's."""
    conn: Any
    observe: Callable[[Any], None] | None = None
    target: tuple[int, int] | None = None
    timeout_s: float = 2.0
    retries: int = 10
    statustext: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.target is None:
            self.target = (self.conn.target_system or 1, self.conn.target_component or 1)

    def _read(self, until_s: float) -> Any | None:
        """The next message from the board before wall time ``until_s`` (time.monotonic), or None."""
        remaining = until_s - time.monotonic()
        if remaining <= 0.0:
            return None
        msg = self.conn.recv_match(blocking=True, timeout=min(remaining, 0.2))
        if msg is None or msg.get_type() == "BAD_DATA":
            return None
        if self.observe is not None:
            self.observe(msg)
        if msg.get_type() == "STATUSTEXT":
            self.statustext.append(msg.text)
        return msg

    def _from_board(self, msg: Any) -> bool:
        return msg.get_srcSystem() == self.target[0]

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """PARAM_SET each value and wait for its PARAM_VALUE echo; MissionError if never confirmed."""
        for name, value in values.items():
            self.set_parameter(name, value)

    def set_parameter(self, name: str, value: float) -> None:
        """PARAM_SET ``name`` = ``value`` (REAL32), confirmed by the board's PARAM_VALUE."""
        wanted = float32(value)
        for _ in range(self.retries):
            self.conn.mav.param_set_send(*self.target, name.encode("ascii"), value,
                                         mavlink2.MAV_PARAM_TYPE_REAL32)
            deadline = time.monotonic() + self.timeout_s
            while (msg := self._read(deadline)) is not None or time.monotonic() < deadline:
                if msg is not None and msg.get_type() == "PARAM_VALUE" and self._from_board(msg) \
                        and msg.param_id == name:
                    if float32(msg.param_value) == wanted:
                        return
                    break                       # the board kept another value: ask again
        raise MissionError(f"parameter {name} = {value:g} not confirmed by the board after "
                           f"{self.retries} tries")

    def upload(self, items: Sequence[MissionItemInt]) -> None:
        """The mission protocol of the module docstring; MissionError on a refusal or silence."""
        count_sent = 0
        deadline = 0.0
        bound_s = self.timeout_s * self.retries * (len(items) + 1)   # a board that asks forever
        give_up = time.monotonic() + bound_s
        while True:
            if time.monotonic() >= give_up:
                raise MissionError(f"mission upload of {len(items)} items not acknowledged within "
                                   f"{bound_s:g} s")
            if time.monotonic() >= deadline:
                if count_sent >= self.retries:
                    raise MissionError(f"mission upload: no answer to MISSION_COUNT {len(items)} "
                                       f"after {count_sent} tries")
                self.conn.mav.mission_count_send(*self.target, len(items), MISSION_TYPE)
                count_sent += 1
                deadline = time.monotonic() + self.timeout_s
            msg = self._read(deadline)
            if msg is None or not self._from_board(msg):
                continue
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.mission_type == MISSION_TYPE:
                if not 0 <= msg.seq < len(items):
                    raise MissionError(f"mission upload: the board asked for item {msg.seq} of "
                                       f"{len(items)}")
                self._send_item(items[msg.seq])
                deadline = time.monotonic() + self.timeout_s * self.retries   # the board drives now
            elif kind == "MISSION_ACK" and msg.mission_type == MISSION_TYPE:
                if msg.type == mavlink2.MAV_MISSION_ACCEPTED:
                    return
                raise MissionError(f"mission upload refused: {_ACK_NAMES.get(msg.type, msg.type)}")

    def _send_item(self, item: MissionItemInt) -> None:
        self.conn.mav.mission_item_int_send(*self.target, item.seq, item.frame, item.command,
                                            0, 1, *item.params, item.x, item.y, item.z, MISSION_TYPE)

    def _heartbeat_until(self, done: Callable[[Any], bool], ask: Callable[[], None], what: str,
                         wait_s: float) -> None:
        """ask() every timeout_s until a heartbeat of the board satisfies done, within wait_s."""
        end = time.monotonic() + wait_s
        while time.monotonic() < end:
            ask()
            deadline = min(end, time.monotonic() + self.timeout_s)
            while (msg := self._read(deadline)) is not None or time.monotonic() < deadline:
                if msg is not None and msg.get_type() == "HEARTBEAT" and self._from_board(msg) \
                        and msg.get_srcComponent() == self.target[1] and done(msg):
                    return
        prearm = [text for text in self.statustext if text.startswith("PreArm")]
        raise MissionError(f"{what}: not confirmed by the board within {wait_s:g} s"
                           + (f" (last: {prearm[-1]})" if prearm else ""))

    def _command(self, command: int, *params: float) -> None:
        values = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(*self.target, command, 0, *values)

    def arm(self, wait_s: float = 120.0) -> None:
        """Arm (MAV_CMD_COMPONENT_ARM_DISARM 1) until the heartbeat says armed, within wait_s (s)."""
        self._heartbeat_until(lambda hb: bool(hb.base_mode & ARMED_FLAG),
                              lambda: self._command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
                              "arming", wait_s)

    def set_mode(self, custom_mode: int, wait_s: float = 60.0) -> None:
        """MAV_CMD_DO_SET_MODE to Rover's ``custom_mode`` until the heartbeat shows it."""
        self._heartbeat_until(lambda hb: hb.custom_mode == custom_mode,
                              lambda: self._command(mavlink2.MAV_CMD_DO_SET_MODE,
                                                    float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                                    float(custom_mode)),
                              f"mode {custom_mode}", wait_s)

    def start_auto(self, mission: RouteMission, arm_wait_s: float = 120.0) -> None:
        """Parameters, upload, arm, AUTO: the whole start of a mission, in that order."""
        self.set_parameters(mission.parameters())
        self.upload(mission.items)
        self.arm(arm_wait_s)
        self.set_mode(AUTO_MODE)


@dataclass
class MissionProgress:
    """How far the board has sailed the mission, from its messages (module docstring). Pure."""
    mission: RouteMission
    current_seq: int | None = None
    waypoints_reached: list[int] = field(default_factory=list)
    completed_text: bool = False

    def observe(self, msg: Any) -> None:
        """Take one message of the board (others are ignored)."""
        kind = msg.get_type()
        if kind == "MISSION_CURRENT":
            self.current_seq = msg.seq
            self._reached_before(msg.seq)
        elif kind == "MISSION_ITEM_REACHED":
            self._reached_through(msg.seq)
        elif kind == "STATUSTEXT" and MISSION_COMPLETE_TEXT in msg.text:
            self.completed_text = True

    def _reached_through(self, seq: int) -> None:
        """Every route waypoint whose NAV item is at or before ``seq`` is reached."""
        for waypoint, waypoint_seq in enumerate(self.mission.waypoint_seqs):
            if waypoint_seq <= seq and waypoint not in self.waypoints_reached:
                self.waypoints_reached.append(waypoint)

    def _reached_before(self, seq: int) -> None:
        """Making for the NAV item ``seq``: every route waypoint before it is reached."""
        if self.mission.waypoint_of_seq(seq) is not None:
            self._reached_through(seq - 1)

    @property
    def legs_total(self) -> int:
        return len(self.mission.waypoint_seqs) - 1

    @property
    def active_leg(self) -> int:
        """The leg sailed: the NAV item made for is waypoint k + 1 → leg k (waypoint 0 → leg 0); the
        last leg once the mission is complete or before MISSION_CURRENT has come."""
        if self.complete:
            return self.legs_total - 1
        waypoint = self.mission.waypoint_of_seq(self.current_seq) if self.current_seq is not None else None
        if waypoint is None:
            reached = max(self.waypoints_reached, default=0)
            return min(max(reached, 0), self.legs_total - 1)
        return min(max(waypoint - 1, 0), self.legs_total - 1)

    @property
    def complete(self) -> bool:
        return self.completed_text or self.legs_total in self.waypoints_reached
