"""QGroundControl ``.plan`` files (JSON; QGroundControl developer guide, "Plan File Format").

Layout read and written::

    {"fileType": "Plan", "version": 1, "groundStation": "...",
     "mission": {"version": 2, "firmwareType": 3, "vehicleType": 11, "cruiseSpeed": ..,
                 "hoverSpeed": .., "plannedHomePosition": [lat, lon, alt],
                 "items": [{"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true,
                            "doJumpId": 1, "params": [p1, ..., p7]}, ...]},
     "geoFence": {...}, "rallyPoints": {...}}

SimpleItems are MAVLink mission items, read by :mod:`hil.config.exchange.mission_items` (a ``null``
param is NaN, as QGroundControl writes an unset yaw). Older files that QGroundControl still reads
are read too: 4 ``params`` and a ``coordinate`` [lat, lon, alt] for params 5-7, or ``param1`` ...
``param4`` keys and a ``coordinate``. ComplexItems (survey, corridor and structure
scans), geofences and rally points have no meaning for track-keeping: listed as unused. The planned
home position is the launch point, not part of the route: not read (the origin is the first waypoint).
Written: firmwareType 3 (MAV_AUTOPILOT_ARDUPILOTMEGA: the boat's board runs ArduPilot Rover),
vehicleType 11 (MAV_TYPE_SURFACE_BOAT), the home at the mission's origin, cruiseSpeed and hoverSpeed
the first leg's speed.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from hil.config.exchange.georoute import GeoRoute, ImportDefaults
from hil.config.exchange.mission_items import (
    NAV_SPLINE_WAYPOINT,
    NAV_WAYPOINT,
    MissionItem,
    items_of_route,
    route_of_items,
)
from hil.config.strict_toml import ConfigError

FILE_VERSION = 1
MISSION_VERSION = 2
FIRMWARE_ARDUPILOT = 3
VEHICLE_SURFACE_BOAT = 11
GROUND_STATION = "bluelady-hil"
"""Written as the plan's groundStation: the program that made the file."""


def read(path: str | Path, text: str, defaults: ImportDefaults = ImportDefaults()) -> GeoRoute:
    """The route of a .plan file's text (ConfigError naming the field for a bad file)."""
    def error(where: str, reason: str) -> ConfigError:
        return ConfigError(path, where, reason)

    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error("", f"not valid JSON (line {exc.lineno} column {exc.colno}: {exc.msg})") from None
    if not isinstance(document, dict) or document.get("fileType") != "Plan":
        raise error("fileType", "must be \"Plan\": not a QGroundControl plan file")
    if document.get("version") != FILE_VERSION:
        raise error("version", f"plan file version {document.get('version')!r} not read "
                               f"(only {FILE_VERSION})")
    mission = document.get("mission")
    if not isinstance(mission, dict):
        raise error("mission", "must be an object holding the mission items")
    if mission.get("version") != MISSION_VERSION:
        raise error("mission.version", f"mission version {mission.get('version')!r} not read (only "
                                       f"{MISSION_VERSION}, written by QGroundControl since 3.3)")
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise error("mission.items", "must be a list of mission items")
    items, unused = [], []
    for i, raw in enumerate(raw_items):
        where = f"mission.items[{i}]"
        if not isinstance(raw, dict):
            raise error(where, "must be an object")
        kind = raw.get("type")
        if kind == "SimpleItem":
            items.append(_simple_item(raw, where, error))
        elif kind == "ComplexItem":
            unused.append(f"{where} complex item {raw.get('complexItemType', '?')!r}")
        else:
            raise error(f"{where}.type", f"must be \"SimpleItem\" or \"ComplexItem\", got {kind!r}")
    route = route_of_items(items, error, name=Path(path).stem)
    unused += _fence_and_rally(document)
    return GeoRoute(route.waypoints, route.leg_speeds_m_s, tuple(unused) + route.unused, route.notes,
                    route.name)


def _simple_item(raw: dict[str, Any], where: str, error) -> MissionItem:
    for key in ("command", "frame"):
        value = raw.get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"{where}.{key}", f"must be an integer, got {value!r}")
    params = raw.get("params")
    if params is None and all(f"param{i}" in raw for i in range(1, 5)):
        params = [raw[f"param{i}"] for i in range(1, 5)]          # oldest layout: param1..param4
    if "coordinate" in raw:                                       # older layout: params 5-7 apart
        coordinate = raw["coordinate"]
        if not isinstance(coordinate, list) or len(coordinate) != 3:
            raise error(f"{where}.coordinate", f"must be [lat, lon, alt], got {coordinate!r}")
        if not isinstance(params, list) or len(params) != 4:
            raise error(f"{where}.params", f"must be a list of 4 numbers or nulls beside a coordinate, "
                                           f"got {params!r}")
        params = params + coordinate
    if not isinstance(params, list) or len(params) != 7:
        raise error(f"{where}.params", f"must be a list of 7 numbers or nulls, got {params!r}")
    values = []
    for j, value in enumerate(params):
        if value is None:
            values.append(math.nan)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            values.append(float(value))
        else:
            raise error(f"{where}.params[{j}]", f"must be a number or null, got {value!r}")
    return MissionItem(where, raw["command"], raw["frame"], tuple(values))


def _fence_and_rally(document: dict[str, Any]) -> list[str]:
    unused = []
    fence = document.get("geoFence")
    if isinstance(fence, dict):
        for key in ("polygons", "circles"):
            shapes = fence.get(key)
            if isinstance(shapes, list) and shapes:
                unused.append(f"geoFence.{key}: {len(shapes)} fence {key}")
    rally = document.get("rallyPoints")
    if isinstance(rally, dict) and isinstance(rally.get("points"), list) and rally["points"]:
        unused.append(f"rallyPoints: {len(rally['points'])} rally points")
    return unused


def write(route: GeoRoute, origin: tuple[float, float] | None = None) -> str:
    """A .plan file of the route; origin (lat, lon) is the planned home (default: the first waypoint)."""
    home = origin if origin is not None else (route.waypoints[0].lat_deg, route.waypoints[0].lon_deg)
    items = []
    for jump_id, (command, frame, params) in enumerate(items_of_route(route), start=1):
        item: dict[str, Any] = {"autoContinue": True, "command": command, "doJumpId": jump_id,
                                "frame": frame,
                                "params": [None if math.isnan(p) else p for p in params],
                                "type": "SimpleItem"}
        if command in (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT):
            item.update({"AMSLAltAboveTerrain": None, "Altitude": 0, "AltitudeMode": 1})
        items.append(item)
    speed = next((u for u in route.leg_speeds_m_s if u is not None), 1.0)
    document = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": GROUND_STATION,
        "mission": {"cruiseSpeed": speed, "firmwareType": FIRMWARE_ARDUPILOT,
                    "globalPlanAltitudeMode": 1, "hoverSpeed": speed, "items": items,
                    "plannedHomePosition": [home[0], home[1], 0], "vehicleType": VEHICLE_SURFACE_BOAT,
                    "version": MISSION_VERSION},
        "rallyPoints": {"points": [], "version": 2},
        "version": FILE_VERSION,
    }
    return json.dumps(document, indent=4) + "\n"
