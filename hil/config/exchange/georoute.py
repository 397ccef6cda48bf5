"""The route as planning tools hold it: geodetic waypoints, each with an optional acceptance radius,
an optional set speed per leg, and what the source file held that track-keeping cannot use.

Import (:func:`mission_toml`): the origin of the local frame is the first waypoint, every waypoint
goes through :class:`hil.base.frames.LocalFrame` to north_m/east_m; a waypoint without a radius
gets ``ImportDefaults.acceptance_radius_m``, a leg without a speed ``ImportDefaults.speed_m_s``.
The text written is a whole mission file, checked by :func:`hil.config.mission.parse_mission`
before it is returned, so a route the gateway would refuse (coinciding waypoints) is refused here.

Export (:func:`route_of_mission`): every waypoint of a mission back to (lat, lon) through the
mission's own frame, with its radius and its leg's speed.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from hil.config.strict_toml import ConfigError, Table

if TYPE_CHECKING:
    from hil.config.mission import Mission

# The frame (numpy) and the mission reader (the step's settings) are imported where they are used:
# `hil mission import --help` reads this module's defaults and must stay light (docs/architecture.md).

DEFAULT_ACCEPTANCE_RADIUS_M = 30.0
"""The bundled mission's circle of acceptance (about 2.2 boat lengths): used where a file gives none."""
DEFAULT_SPEED_M_S = 0.8
"""The paper's set speed (m/s): used for legs before any speed item."""
DEFAULT_TRACK_TOLERANCE_M = 5.0
"""How far (m) a recorded GPX track may be from the legs it is simplified to."""
LOCAL_DECIMALS = 6
"""Local coordinates are written to the micrometre: far below any position fix, and readable."""
REPEAT_M = 0.01
"""A waypoint within this distance (m) of the one before repeats it (planners repeat a waypoint to
run a command there): merged, as a leg of no length has no course."""
DURATION_MARGIN = 1.5
"""max_duration_s of an imported mission: this many times the route's sailing time, plus 300 s."""


@dataclass(frozen=True)
class GeoWaypoint:
    """A waypoint (deg, WGS-84); acceptance_radius_m None: the file gave none."""
    lat_deg: float
    lon_deg: float
    acceptance_radius_m: float | None = None
    name: str = ""


@dataclass(frozen=True)
class GeoRoute:
    """Waypoints, one speed per leg (m/s, None: the file set none), and the warnings of the import:
    ``unused`` names every item with no meaning for track-keeping (never dropped silently),
    ``notes`` what was read but changed (a hold time not kept, a spline sailed straight)."""
    waypoints: tuple[GeoWaypoint, ...]
    leg_speeds_m_s: tuple[float | None, ...]
    unused: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    name: str = ""

    def __post_init__(self) -> None:
        if len(self.leg_speeds_m_s) != max(len(self.waypoints) - 1, 0):
            raise ValueError(f"{len(self.waypoints)} waypoints need {len(self.waypoints) - 1} leg "
                             f"speeds, got {len(self.leg_speeds_m_s)}")


@dataclass(frozen=True)
class ImportDefaults:
    """What an import uses where the file says nothing (m, m/s)."""
    acceptance_radius_m: float = DEFAULT_ACCEPTANCE_RADIUS_M
    speed_m_s: float = DEFAULT_SPEED_M_S
    track_tolerance_m: float = DEFAULT_TRACK_TOLERANCE_M


def route_of_mission(mission: Mission) -> GeoRoute:
    """A mission's route in geodetic form, for export."""
    frame = mission.frame
    route = mission.route
    origin = (mission.origin_lat_deg, mission.origin_lon_deg)
    points = tuple(GeoWaypoint(*(origin if (n, e) == (0.0, 0.0) else frame.to_geodetic(n, e)),
                               acceptance_radius_m=r, name=f"WP{i}")
                   for i, ((n, e), r) in enumerate(zip(route.waypoints_m, route.acceptance_radii_m)))
    return GeoRoute(points, tuple(route.leg_speeds_m_s), name=mission.name)


def merge_repeats(route: GeoRoute) -> GeoRoute:
    """The route with every waypoint that repeats the one before (within REPEAT_M) merged into it,
    keeping the first one's radius and name, dropping the leg of no length between them (noted)."""
    if not route.waypoints:
        return route
    from hil.base.frames import LocalFrame

    frame = LocalFrame(route.waypoints[0].lat_deg, route.waypoints[0].lon_deg)
    kept, speeds, notes = [route.waypoints[0]], [], list(route.notes)
    for k, (point, speed) in enumerate(zip(route.waypoints[1:], route.leg_speeds_m_s), start=1):
        n0, e0 = frame.to_local(kept[-1].lat_deg, kept[-1].lon_deg)
        n1, e1 = frame.to_local(point.lat_deg, point.lon_deg)
        if math.hypot(n1 - n0, e1 - e0) < REPEAT_M:
            notes.append(f"waypoint {k} ({point.name!r}) repeats the position of the one before: merged")
            continue
        kept.append(point)
        speeds.append(speed)
    return GeoRoute(tuple(kept), tuple(speeds), route.unused, tuple(notes), route.name)


def warnings_of(route: GeoRoute) -> list[str]:
    """The import's warnings, one line each: the unused items (all of them in one line) and notes."""
    lines = []
    if route.unused:
        lines.append(f"{len(route.unused)} item(s) with no meaning for track-keeping, not used: "
                     + "; ".join(route.unused))
    lines.extend(route.notes)
    return lines


def mission_toml(route: GeoRoute, name: str, source: str | Path,
                 defaults: ImportDefaults = ImportDefaults()) -> str:
    """A whole mission file for the route (see the module docstring); ConfigError naming source."""
    if len(route.waypoints) < 2:
        raise ConfigError(source, "", f"a route needs at least 2 waypoints, found {len(route.waypoints)}")
    from hil.base.frames import LocalFrame
    from hil.config.mission import parse_mission

    first = route.waypoints[0]
    frame = LocalFrame(first.lat_deg, first.lon_deg)
    local = [frame.to_local(w.lat_deg, w.lon_deg) for w in route.waypoints]
    radii = [w.acceptance_radius_m if w.acceptance_radius_m is not None else defaults.acceptance_radius_m
             for w in route.waypoints]
    speeds = [u if u is not None else defaults.speed_m_s for u in route.leg_speeds_m_s]
    lengths = [math.hypot(n1 - n0, e1 - e0) for (n0, e0), (n1, e1) in zip(local, local[1:])]
    sailing_s = sum(length / u for length, u in zip(lengths, speeds) if u > 0)
    course = math.degrees(math.atan2(local[1][1] - local[0][1], local[1][0] - local[0][0]))
    lines = [f"# Imported by `hil mission import` from {_comment(Path(source).name)}"
             + (f" (route {route.name!r})" if route.name and route.name != Path(source).stem else "") + ".",
             "# Origin of the local frame: the first waypoint. Radii given by the file are kept; "
             f"others are {defaults.acceptance_radius_m:g} m.",
             f"# Legs without a speed item sail at {defaults.speed_m_s:g} m/s."]
    lines += [f"# warning: {_comment(line, None)}" for line in warnings_of(route)]
    lines += ["", "[mission]", f"name = {_string(name)}", f"origin_lat_deg = {first.lat_deg!r}",
              f"origin_lon_deg = {first.lon_deg!r}",
              f"max_duration_s = {math.ceil(DURATION_MARGIN * sailing_s + 300.0):.1f}",
              "", "[route]", f"leg_speeds_m_s = [{', '.join(repr(u) for u in speeds)}]"]
    for waypoint, (north, east), radius in zip(route.waypoints, local, radii):
        lines += ["", "[[route.waypoint]]" + (f"  # {_comment(waypoint.name)}" if waypoint.name else ""),
                  f"north_m = {round(north, LOCAL_DECIMALS)!r}", f"east_m = {round(east, LOCAL_DECIMALS)!r}",
                  f"acceptance_radius_m = {radius!r}"]
    lines += ["", "[sim.initial]  # the simulated boat starts on the first waypoint, on the first leg",
              "north_m = 0.0", "east_m = 0.0", f"psi_deg = {course!r}", f"u_m_s = {speeds[0]!r}", ""]
    text = "\n".join(lines)
    try:
        parse_mission(Table(tomllib.loads(text), source, ""), source)
    except ConfigError as exc:
        raise ConfigError(source, "", f"the route cannot be sailed: {exc.field}: {exc.reason}") from None
    return text


def _string(text: str) -> str:
    """A TOML basic string."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    return '"' + "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in escaped) + '"'


def _comment(text: str, limit: int | None = 80) -> str:
    """Text fit for a TOML comment: one line (a newline would end the comment), at most limit chars."""
    line = "".join(c if c.isprintable() else " " for c in " ".join(text.split()))
    return line[:limit] if limit is not None else line
