"""GPX 1.1 routes and tracks (topografix.com/GPX/1/1, gpx.xsd; GPX 1.0 files are read alike).

Read (with defusedxml: a hostile file cannot expand entities or reach the network):

- the first ``<rte>`` with at least 2 ``<rtept lat=".." lon="..">``: its points are the waypoints;
- else the first ``<trk>``: the ``<trkpt>`` of all its ``<trkseg>`` in order, a recorded track of
  many close points, simplified to waypoints by Ramer–Douglas–Peucker in the local frame of its first
  point (every recorded point stays within ``ImportDefaults.track_tolerance_m`` of the legs; noted);
- further routes and tracks and the file's ``<wpt>`` (waypoints outside a route) are listed as unused.

GPX has no acceptance radius or set speed. Ours travel in the ``<extensions>`` of each point, in the
namespace :data:`HIL_NAMESPACE` (the schema lets extensions of other namespaces through):
``<hil:acceptance_radius_m>`` and ``<hil:leg_speed_m_s>`` (the speed of the leg that starts at this
point); a point without them gets the import defaults. Other extensions are listed as unused.
Written: one ``<rte>`` named after the mission, one ``<rtept>`` per waypoint (``<name>WPk</name>``,
then the extensions, the order gpx.xsd requires).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from defusedxml import DefusedXmlException
from defusedxml.ElementTree import fromstring

from hil.base.frames import LocalFrame
from hil.config.exchange.georoute import GeoRoute, GeoWaypoint, ImportDefaults
from hil.config.strict_toml import ConfigError

GPX_11 = "http://www.topografix.com/GPX/1/1"
GPX_10 = "http://www.topografix.com/GPX/1/0"
HIL_NAMESPACE = "urn:x-bluelady-hil:gpx:1"
"""Namespace of our per-point extensions (acceptance radius, leg speed)."""
SCHEMA_LOCATION = f"{GPX_11} http://www.topografix.com/GPX/1/1/gpx.xsd"
XSI = "http://www.w3.org/2001/XMLSchema-instance"
CREATOR = "bluelady-hil"


def read(path: str | Path, text: str, defaults: ImportDefaults = ImportDefaults()) -> GeoRoute:
    """The route of a GPX file's text (ConfigError naming the element for a bad file)."""
    def error(where: str, reason: str) -> ConfigError:
        return ConfigError(path, where, reason)

    try:
        root = fromstring(text.encode("utf-8"))
    except ET.ParseError as exc:
        raise error("", f"not well-formed XML ({exc})") from None
    except DefusedXmlException as exc:
        raise error("", f"refused: {type(exc).__name__} "
                        "(entities and external references are not read)") from None
    ns = root.tag[1:].split("}")[0] if root.tag.startswith("{") else ""
    if ns not in (GPX_11, GPX_10) or root.tag != f"{{{ns}}}gpx":
        raise error("gpx", f"root element must be <gpx> in the namespace {GPX_11}, got {root.tag}")
    q = lambda tag: f"{{{ns}}}{tag}"  # noqa: E731 - the file's namespace
    routes = root.findall(q("rte"))
    tracks = root.findall(q("trk"))
    unused = [f"wpt: {n} waypoints outside a route"] if (n := len(root.findall(q("wpt")))) else []
    chosen = next((i for i, rte in enumerate(routes) if len(rte.findall(q("rtept"))) >= 2), None)
    notes: list[str] = []
    if chosen is not None:
        rte = routes[chosen]
        name = _text(rte, q("name"))
        points = [_point(p, f"rte[{chosen}].rtept[{j}]", q, error, unused)
                  for j, p in enumerate(rte.findall(q("rtept")))]
        unused += [f"rte[{i}] {_text(r, q('name'))!r}" for i, r in enumerate(routes) if i != chosen]
        unused += [f"trk[{i}] {_text(t, q('name'))!r}" for i, t in enumerate(tracks)]
    elif tracks:
        trk = tracks[0]
        name = _text(trk, q("name"))
        recorded = [_point(p, f"trk[0].trkseg[{s}].trkpt[{j}]", q, error, [])
                    for s, seg in enumerate(trk.findall(q("trkseg")))
                    for j, p in enumerate(seg.findall(q("trkpt")))]
        if len(recorded) < 2:
            raise error("trk[0]", f"a track needs at least 2 points, found {len(recorded)}")
        points = simplify(recorded, defaults.track_tolerance_m)
        notes.append(f"trk[0]: track of {len(recorded)} points simplified to {len(points)} waypoints "
                     f"(within {defaults.track_tolerance_m:g} m)")
        unused += [f"rte[{i}] {_text(r, q('name'))!r} (fewer than 2 points)" for i, r in enumerate(routes)]
        unused += [f"trk[{i}] {_text(t, q('name'))!r}" for i, t in enumerate(tracks) if i > 0]
    else:
        raise error("gpx", "no <rte> with at least 2 <rtept> and no <trk>: nothing to sail")
    waypoints = tuple(GeoWaypoint(lat, lon, radius, label or f"WP{k}")
                      for k, (lat, lon, radius, _, label) in enumerate(points))
    speeds = tuple(speed for _, _, _, speed, _ in points[:-1])
    return GeoRoute(waypoints, speeds, tuple(unused), tuple(notes), name or Path(path).stem)


Point = tuple[float, float, "float | None", "float | None", str]
"""(lat_deg, lon_deg, acceptance_radius_m, leg_speed_m_s, name) of one GPX point."""


def _point(element: ET.Element, where: str, q, error, unused: list[str]) -> Point:
    try:
        lat, lon = float(element.attrib["lat"]), float(element.attrib["lon"])
    except KeyError as exc:
        raise error(where, f"attribute {exc.args[0]} is required") from None
    except ValueError:
        raise error(where, f"lat/lon must be numbers, got {element.attrib.get('lat')!r}, "
                           f"{element.attrib.get('lon')!r}") from None
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0 and math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise error(where, f"lat {lat} must be in [-90, 90] and lon {lon} in [-180, 180]")
    radius = speed = None
    extensions = element.find(q("extensions"))
    for child in (extensions if extensions is not None else ()):
        if child.tag == f"{{{HIL_NAMESPACE}}}acceptance_radius_m":
            radius = _number(child, f"{where}.extensions.acceptance_radius_m", error, exclusive=True)
        elif child.tag == f"{{{HIL_NAMESPACE}}}leg_speed_m_s":
            speed = _number(child, f"{where}.extensions.leg_speed_m_s", error, exclusive=False)
        else:
            unused.append(f"{where} extension {child.tag}")
    return lat, lon, radius, speed, _text(element, q("name"))


def _number(element: ET.Element, where: str, error, exclusive: bool) -> float:
    try:
        value = float((element.text or "").strip())
    except ValueError:
        raise error(where, f"must be a number, got {element.text!r}") from None
    if not math.isfinite(value) or value < 0 or (exclusive and value == 0):
        raise error(where, f"must be {'>' if exclusive else '>='} 0, got {value}")
    return value


def _text(element: ET.Element, tag: str) -> str:
    child = element.find(tag)
    return (child.text or "").strip() if child is not None else ""


def simplify(points: list[Point], tolerance_m: float) -> list[Point]:
    """Ramer–Douglas–Peucker: the fewest points, first and last kept, such that every point lies
    within tolerance_m of the polyline through the kept ones (distances in the local frame of the
    first point). Iterative, so a track of any length is safe."""
    frame = LocalFrame(points[0][0], points[0][1])
    xy = [frame.to_local(p[0], p[1]) for p in points]
    keep = {0, len(points) - 1}
    stack = [(0, len(points) - 1)]
    while stack:
        start, end = stack.pop()
        (n0, e0), (n1, e1) = xy[start], xy[end]
        length = math.hypot(n1 - n0, e1 - e0)
        worst, worst_i = -1.0, None
        for i in range(start + 1, end):
            n, e = xy[i]
            d = (abs((n1 - n0) * (e0 - e) - (n0 - n) * (e1 - e0)) / length if length > 0
                 else math.hypot(n - n0, e - e0))
            if d > worst:
                worst, worst_i = d, i
        if worst_i is not None and worst > tolerance_m:
            keep.add(worst_i)
            stack += [(start, worst_i), (worst_i, end)]
    return [points[i] for i in sorted(keep)]


def write(route: GeoRoute, origin: tuple[float, float] | None = None) -> str:
    """A GPX 1.1 file with the route as one <rte> (origin: unused, GPX has no home)."""
    ET.register_namespace("", GPX_11)
    ET.register_namespace("hil", HIL_NAMESPACE)
    ET.register_namespace("xsi", XSI)
    g = lambda tag: f"{{{GPX_11}}}{tag}"  # noqa: E731
    h = lambda tag: f"{{{HIL_NAMESPACE}}}{tag}"  # noqa: E731
    root = ET.Element(g("gpx"), {"version": "1.1", "creator": CREATOR,
                                 f"{{{XSI}}}schemaLocation": SCHEMA_LOCATION})
    metadata = ET.SubElement(root, g("metadata"))
    ET.SubElement(metadata, g("name")).text = route.name
    rte = ET.SubElement(root, g("rte"))
    ET.SubElement(rte, g("name")).text = route.name
    for k, point in enumerate(route.waypoints):
        rtept = ET.SubElement(rte, g("rtept"), {"lat": repr(point.lat_deg), "lon": repr(point.lon_deg)})
        ET.SubElement(rtept, g("name")).text = point.name or f"WP{k}"
        speed = route.leg_speeds_m_s[k] if k < len(route.leg_speeds_m_s) else None
        if point.acceptance_radius_m is not None or speed is not None:
            extensions = ET.SubElement(rtept, g("extensions"))
            if point.acceptance_radius_m is not None:
                ET.SubElement(extensions, h("acceptance_radius_m")).text = repr(point.acceptance_radius_m)
            if speed is not None:
                ET.SubElement(extensions, h("leg_speed_m_s")).text = repr(speed)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
