"""The route as a map can draw it: a GeoJSON FeatureCollection (RFC 7946) for foxglove.GeoJSON.

Features, in order:
- one LineString per leg (``kind`` "leg", ``leg`` 0-based, ``from``/``to`` waypoint names,
  ``speed_set_m_s`` the leg's set speed u_zk, ``course_deg`` ψ_k, ``length_m``, ``active`` true
  for the leg being sailed);
- one Point per waypoint (``kind`` "waypoint", ``name`` "WP0" …, ``acceptance_radius_m``);
- one Polygon per waypoint after the first (``kind`` "acceptance", ``name``): its circle of
  acceptance R_k (eq. 5), CIRCLE_VERTICES points on the local tangent plane, closed.

Coordinates are [longitude, latitude] in degrees (RFC 7946 order), from the mission's LocalFrame.
Legs and circles carry ``style`` (Leaflet path options, which the Foxglove/Lichtblick Map applies):
thin lines, the active leg thicker, circles lightly filled, so the fixes on top stay visible.
Plain code, no I/O: the step emits it on /route at its first tick and whenever the active leg changes.
"""
from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING

from hil.core.guidance import Route

if TYPE_CHECKING:
    from hil.base.frames import LocalFrame

CIRCLE_VERTICES = 48


def waypoint_name(index: int) -> str:
    """The name a waypoint is shown with: WP0, WP1, … (the mission's order)."""
    return f"WP{index}"


def _lon_lat(frame: LocalFrame, north_m: float, east_m: float) -> list[float]:
    lat, lon = frame.to_geodetic(north_m, east_m)
    return [lon, lat]


def route_geojson(route: Route, frame: LocalFrame, active_leg: int | None = None) -> str:
    """The route as GeoJSON text; active_leg marks the leg being sailed (None: none yet or done)."""
    features = []
    for leg in range(route.legs_total):
        (n0, e0), (n1, e1) = route.waypoints_m[leg], route.waypoints_m[leg + 1]
        features.append({"type": "Feature", "properties": {
            "kind": "leg", "leg": leg, "from": waypoint_name(leg), "to": waypoint_name(leg + 1),
            "name": f"leg {leg}: {waypoint_name(leg)} to {waypoint_name(leg + 1)}",
            "speed_set_m_s": route.leg_speeds_m_s[leg], "course_deg": route.leg_course_deg(leg),
            "length_m": route.leg_length_m(leg), "active": leg == active_leg,
            "style": {"weight": 4 if leg == active_leg else 2, "opacity": 0.7}},
            "geometry": {"type": "LineString",
                         "coordinates": [_lon_lat(frame, n0, e0), _lon_lat(frame, n1, e1)]}})
    for index, ((north, east), radius) in enumerate(zip(route.waypoints_m, route.acceptance_radii_m)):
        name = waypoint_name(index)
        features.append({"type": "Feature",
                         "properties": {"kind": "waypoint", "name": name, "acceptance_radius_m": radius},
                         "geometry": {"type": "Point", "coordinates": _lon_lat(frame, north, east)}})
        if index == 0:
            continue  # eq. 5 never tests the first waypoint's circle
        ring = [_lon_lat(frame, north + radius * math.cos(a), east + radius * math.sin(a))
                for a in (2.0 * math.pi * k / CIRCLE_VERTICES for k in range(CIRCLE_VERTICES))]
        ring.append(ring[0])
        # RFC 7946: exterior rings counter-clockwise; angle a runs clockwise from north, so reverse
        features.append({"type": "Feature",
                         "properties": {"kind": "acceptance", "name": f"{name} acceptance",
                                        "acceptance_radius_m": radius,
                                        "style": {"weight": 1, "fillOpacity": 0.1}},
                         "geometry": {"type": "Polygon", "coordinates": [ring[::-1]]}})
    return json.dumps({"type": "FeatureCollection", "features": features}, separators=(",", ":"))
