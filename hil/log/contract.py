"""The log contract: every MCAP topic the gateway writes, with its JSON schema.

Message encoding ``json``, schema encoding ``jsonschema``. ``log_time`` is when the value was produced,
in nanoseconds since the Unix epoch. Angles in degrees, everything else SI; field names carry units.
Replay, identification and outside viewers (Foxglove) rely on these names: add topics, never rename.
docs/log-contract.md is the human-readable copy of this table.
"""
from __future__ import annotations

from typing import Any

NUMBER = {"type": "number"}
INTEGER = {"type": "integer"}
STRING = {"type": "string"}
BOOLEAN = {"type": "boolean"}

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {"sec": {"type": "integer", "minimum": 0},
                   "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
}

# foxglove.LocationFix and foxglove.Log, as Foxglove publishes them in its jsonschema set.
LOCATION_FIX = {
    "title": "foxglove.LocationFix",
    "description": "A navigation satellite fix for any Global Navigation Satellite System",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": STRING,
        "latitude": NUMBER,
        "longitude": NUMBER,
        "altitude": NUMBER,
        "position_covariance": {"type": "array", "items": NUMBER, "minItems": 9, "maxItems": 9},
        "position_covariance_type": {"type": "integer", "enum": [0, 1, 2, 3]},
    },
}

LOG = {
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5]},
        "message": STRING,
        "name": STRING,
        "file": STRING,
        "line": {"type": "integer", "minimum": 0},
    },
}

def _object(title: str, **fields: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": fields, "required": sorted(fields)}


_STATE = dict(x_m=NUMBER, y_m=NUMBER, psi_deg=NUMBER, u_m_s=NUMBER, v_m_s=NUMBER, r_deg_s=NUMBER)

SCHEMAS: dict[str, dict[str, Any]] = {
    "/dgps/nmea": _object("hil.NmeaSentence", sentence=STRING),
    "/gyro/nmea": _object("hil.NmeaSentence", sentence=STRING),
    "/dgps/fix": LOCATION_FIX,
    "/gyro/heading": _object("hil.Heading", heading_deg=NUMBER,
                             rate_of_turn_deg_s={"type": ["number", "null"]}),
    "/estimate": _object("hil.Estimate", **_STATE),
    "/guidance": _object("hil.Guidance", leg=INTEGER, psi_k_deg=NUMBER, cross_track_m=NUMBER,
                         cross_track_integral_m_s=NUMBER, speed_set_m_s=NUMBER,
                         distance_to_waypoint_m=NUMBER),
    "/control": _object("hil.Control", controller=STRING, rudder_cmd_deg=NUMBER, propeller_cmd=NUMBER),
    "/actuators/state": _object("hil.ActuatorState", rudder_deg=NUMBER, propeller=NUMBER),
    "/sim/truth": _object("hil.Truth", **_STATE),
    "/loop": _object("hil.LoopTick", tick=INTEGER, latency_s=NUMBER, exec_s=NUMBER, overrun=BOOLEAN),
    "/events": LOG,
    # every MAVLink message of the actuator link, as pymavlink's to_dict() (fields vary by type;
    # "mavpackettype" names it; bytes as hex, NaN/inf as null): an open object schema
    "/mavlink/in": {"title": "hil.MavlinkMessage", "type": "object"},
    "/mavlink/out": {"title": "hil.MavlinkMessage", "type": "object"},
}


def schema_for(topic: str) -> dict[str, Any]:
    """The schema of a topic; topics outside the table get an open object schema named after them."""
    try:
        return SCHEMAS[topic]
    except KeyError:
        return {"title": "hil" + topic.replace("/", "."), "type": "object"}


def foxglove_time(t_ns: int) -> dict[str, int]:
    """A foxglove ``time`` object from nanoseconds since the epoch."""
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
