"""MAVLink mission items (MAV_CMD with 7 params in a MAV_FRAME) as a route: what the .plan and the
QGC WPL formats share. Numbers and names are the common dialect's, from pymavlink.

Read in list order:

- MAV_CMD_NAV_WAYPOINT (16) in a global frame: a waypoint at (param5, param6) = (lat, lon) deg;
  param2 > 0 is its acceptance radius (m), else the import default; a hold time (param1 > 0) is not
  kept (noted); altitude (param7) and yaw are of no use on a lake and ignored.
- MAV_CMD_NAV_SPLINE_WAYPOINT (82): a waypoint like 16, sailed on a straight leg (noted).
- MAV_CMD_DO_CHANGE_SPEED (178), speed type (param1) airspeed or ground speed: param2 m/s is the set
  speed from there on, so the speed of leg k (waypoint k → k + 1) is the last one set before
  waypoint k + 1's item; −1 is "no change", −2 "back to the default" (the import default). Climb
  and descent speeds have no meaning on a boat (unused).
- Everything else (take-off, loiter, return to launch, jumps, camera, ...) is listed as unused.

A waypoint in a local or body frame, a position outside (−90..90, −180..180) or not finite, or
(0, 0) (the "no position" placeholder planners write) is refused: ConfigError naming the item.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from hil.config.exchange.georoute import GeoRoute, GeoWaypoint
from hil.config.strict_toml import ConfigError

NAV_WAYPOINT = mav.MAV_CMD_NAV_WAYPOINT
NAV_SPLINE_WAYPOINT = mav.MAV_CMD_NAV_SPLINE_WAYPOINT
DO_CHANGE_SPEED = mav.MAV_CMD_DO_CHANGE_SPEED
GLOBAL_FRAMES = frozenset({mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                           mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
GLOBAL_FRAME = mav.MAV_FRAME_GLOBAL
EXPORT_FRAME = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
"""Frame of exported waypoints (QGroundControl's default for a new waypoint)."""
COMMAND_FRAME = mav.MAV_FRAME_MISSION
"""Frame of exported DO_ items (position-free commands)."""
SPEED_TYPES = frozenset({mav.SPEED_TYPE_AIRSPEED, mav.SPEED_TYPE_GROUNDSPEED})
SPEED_NO_CHANGE = -1.0
SPEED_DEFAULT = -2.0


@dataclass(frozen=True)
class MissionItem:
    """One item as a file holds it; ``where`` names it in messages ("items[3]", "line 5")."""
    where: str
    command: int
    frame: int
    params: tuple[float, ...]  # 7 values, NaN where the file has none


def command_name(command: int) -> str:
    entry = mav.enums["MAV_CMD"].get(command)
    return f"{entry.name.removeprefix('MAV_CMD_')} ({command})" if entry else f"command {command}"


def frame_name(frame: int) -> str:
    entry = mav.enums["MAV_FRAME"].get(frame)
    return entry.name if entry else f"frame {frame}"


def route_of_items(items: Iterable[MissionItem], error: Callable[[str, str], ConfigError],
                   name: str = "") -> GeoRoute:
    """The route of mission items read by the rules of the module docstring."""
    waypoints: list[GeoWaypoint] = []
    speeds: list[float | None] = []
    unused: list[str] = []
    notes: list[str] = []
    speed: float | None = None
    for item in items:
        p = item.params
        if item.command in (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT):
            waypoints.append(_waypoint(item, error, len(waypoints)))
            if len(waypoints) > 1:
                speeds.append(speed)
            if item.command == NAV_SPLINE_WAYPOINT:
                notes.append(f"{item.where}: spline waypoint sailed as the end of a straight leg")
            if math.isfinite(p[0]) and p[0] > 0:
                notes.append(f"{item.where}: hold time {p[0]:g} s not kept (the boat sails on)")
        elif item.command == DO_CHANGE_SPEED and (not math.isfinite(p[0]) or int(p[0]) in SPEED_TYPES):
            if not math.isfinite(p[1]):
                raise error(item.where, f"CHANGE_SPEED speed (param2) must be a number, got {p[1]}")
            if p[1] == SPEED_DEFAULT:
                speed = None
            elif p[1] >= 0:
                speed = p[1]
            elif p[1] != SPEED_NO_CHANGE:
                raise error(item.where, f"CHANGE_SPEED speed (param2) must be >= 0, -1 (no change) "
                                        f"or -2 (default), got {p[1]:g}")
        else:
            unused.append(f"{item.where} {command_name(item.command)}")
    return GeoRoute(tuple(waypoints), tuple(speeds), tuple(unused), tuple(notes), name)


def _waypoint(item: MissionItem, error: Callable[[str, str], ConfigError], index: int) -> GeoWaypoint:
    if item.frame not in GLOBAL_FRAMES:
        raise error(item.where, f"waypoint in {frame_name(item.frame)}: only global (lat/lon) "
                                "frames can be sailed")
    lat, lon, radius = item.params[4], item.params[5], item.params[1]
    if not (math.isfinite(lat) and math.isfinite(lon)) or not -90 <= lat <= 90 or not -180 <= lon <= 180:
        raise error(item.where, f"waypoint position ({lat}, {lon}) is not a latitude/longitude in degrees")
    if lat == 0.0 and lon == 0.0:
        raise error(item.where, "waypoint at (0, 0): the file gives no position")
    if not math.isfinite(radius) or radius < 0:
        raise error(item.where, f"acceptance radius (param2) must be >= 0 m, got {radius}")
    return GeoWaypoint(lat, lon, radius if radius > 0 else None, f"WP{index}")


def items_of_route(route: GeoRoute) -> list[tuple[int, int, list[float]]]:
    """(command, frame, 7 params) of a route for export: each waypoint with its radius, and a ground
    speed CHANGE_SPEED after waypoint k wherever leg k's speed differs from the one before (always
    after the first waypoint), so that reading them back by the rules above gives the same speeds."""
    items: list[tuple[int, int, list[float]]] = []
    previous: float | None = None
    for k, point in enumerate(route.waypoints):
        radius = point.acceptance_radius_m if point.acceptance_radius_m is not None else 0.0
        items.append((NAV_WAYPOINT, EXPORT_FRAME,
                      [0.0, radius, 0.0, math.nan, point.lat_deg, point.lon_deg, 0.0]))
        if k < len(route.leg_speeds_m_s):
            speed = route.leg_speeds_m_s[k]
            if k == 0 or speed != previous:
                value = speed if speed is not None else SPEED_DEFAULT
                items.append((DO_CHANGE_SPEED, COMMAND_FRAME,
                              [float(mav.SPEED_TYPE_GROUNDSPEED), value, SPEED_NO_CHANGE,
                               0.0, 0.0, 0.0, 0.0]))
            previous = speed
    return items
