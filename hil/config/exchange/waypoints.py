"""QGC WPL 110 ``.waypoints`` files (mavlink.io, "File Formats": Mission Plain-Text File Format),
as Mission Planner and QGroundControl write them for ArduPilot.

The first line is ``QGC WPL 110``; each further line is one mission item of 12 fields, separated by
tabs (any whitespace is read, as some tools write spaces)::

  INDEX CURRENT_WP FRAME COMMAND PARAM1 PARAM2 PARAM3 PARAM4 LAT(PARAM5) LON(PARAM6) ALT(PARAM7) AUTOCONTINUE

Indices run 0, 1, 2, ... Item 0 is the vehicle's home position (ArduPilot's mission item 0, which
both planners write first): it is not a waypoint of the route (noted in the warnings). Items 1...
are read by :mod:`hil.config.exchange.mission_items`. Written: the home at the mission's origin in
MAV_FRAME_GLOBAL, then the route's items; numbers with Python's shortest round-trip repr.
"""
from __future__ import annotations

import math
from pathlib import Path

from hil.config.exchange.georoute import GeoRoute, ImportDefaults
from hil.config.exchange.mission_items import (
    GLOBAL_FRAME,
    NAV_WAYPOINT,
    MissionItem,
    items_of_route,
    route_of_items,
)
from hil.config.strict_toml import ConfigError

HEADER = "QGC WPL 110"
FIELDS = 12
HOME_INDEX = 0


def read(path: str | Path, text: str, defaults: ImportDefaults = ImportDefaults()) -> GeoRoute:
    """The route of a QGC WPL 110 file's text (ConfigError naming the line for a bad file)."""
    def error(where: str, reason: str) -> ConfigError:
        return ConfigError(path, where, reason)

    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        first = lines[0].strip()[:40] if lines else ""
        raise error("line 1", f"must be {HEADER!r} (a QGC WPL 110 file), got {first!r}")
    items, notes = [], []
    expected = 0
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        where = f"line {number}"
        fields = line.split()
        if len(fields) != FIELDS:
            raise error(where, f"must have {FIELDS} fields (index, current, frame, command, 7 params, "
                               f"autocontinue), got {len(fields)}")
        try:
            index, current, frame, command = (int(f) for f in fields[:4])
            autocontinue = int(fields[11])
        except ValueError:
            raise error(where, "index, current, frame, command and autocontinue must be integers") from None
        try:
            params = tuple(float(f) for f in fields[4:11])
        except ValueError:
            raise error(where, "params 1-7 must be numbers") from None
        if index != expected:
            raise error(where, f"item index must be {expected} (items are numbered in order), got {index}")
        if current not in (0, 1) or autocontinue not in (0, 1):
            raise error(where, "current and autocontinue must be 0 or 1")
        expected += 1
        if index == HOME_INDEX:
            notes.append(f"{where}: item 0 is the home position, not a waypoint of the route")
            continue
        items.append(MissionItem(f"{where} item {index}", command, frame, params))
    route = route_of_items(items, error, name=Path(path).stem)
    return GeoRoute(route.waypoints, route.leg_speeds_m_s, route.unused, tuple(notes) + route.notes,
                    route.name)


def write(route: GeoRoute, origin: tuple[float, float] | None = None) -> str:
    """A QGC WPL 110 file of the route; origin (lat, lon) is item 0, home (default: first waypoint)."""
    home = origin if origin is not None else (route.waypoints[0].lat_deg, route.waypoints[0].lon_deg)
    rows = [(GLOBAL_FRAME, NAV_WAYPOINT, [0.0, 0.0, 0.0, 0.0, home[0], home[1], 0.0])]
    rows += [(frame, command, params) for command, frame, params in items_of_route(route)]
    lines = [HEADER]
    for index, (frame, command, params) in enumerate(rows):
        values = "\t".join(_number(p) for p in params)
        lines.append(f"{index}\t{1 if index == HOME_INDEX else 0}\t{frame}\t{command}\t{values}\t1")
    return "\n".join(lines) + "\n"


def _number(value: float) -> str:
    """A param as text: NaN (an unset yaw) as 0, which is what the planners write there."""
    return "0" if math.isnan(value) else repr(value)
