"""The log contract: every MCAP topic the gateway writes, with its JSON schema.

Message encoding ``json``, schema encoding ``jsonschema``. ``log_time`` is when the value was produced,
in nanoseconds since the Unix epoch. Angles in degrees, everything else SI; field names carry units.
Replay, identification and outside viewers (Foxglove) rely on these names: add topics, never rename.
Alarms and actions on /events are named by hil.base.alarm_names; an observation that replay feeds
back is an /events record with the boolean field ``observed`` (hil.core.alarms.OBSERVED_FIELD).
docs/log-contract.md is the human-readable copy of this table.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

NUMBER = {"type": "number"}
INTEGER = {"type": "integer"}
STRING = {"type": "string"}
BOOLEAN = {"type": "boolean"}

_FOXGLOVE_DIR = Path(__file__).with_name("foxglove_schemas")


def _foxglove(name: str) -> dict[str, Any]:
    """A published foxglove.* JSON schema, vendored unchanged (see foxglove_schemas/NOTICE.md)."""
    return json.loads((_FOXGLOVE_DIR / f"{name}.json").read_text())


LOCATION_FIX = _foxglove("LocationFix")
LOG = _foxglove("Log")
GEOJSON = _foxglove("GeoJSON")
FRAME_TRANSFORM = _foxglove("FrameTransform")
STAMPED_TITLES = frozenset(schema["title"] for schema in (LOCATION_FIX, LOG, FRAME_TRANSFORM))
"""Schemas whose ``timestamp`` the log fills in from the log time (records carry no clock)."""

def _object(title: str, optional: tuple[str, ...] = (), **fields: dict[str, Any]) -> dict[str, Any]:
    """An object schema; every field is required except those named in optional (omitted when
    they have no value: JSON has no NaN, and the viewers take one type per field, not a null)."""
    return {"title": title, "type": "object", "properties": fields,
            "required": sorted(set(fields) - set(optional))}


_STATE = dict(x_m=NUMBER, y_m=NUMBER, psi_deg=NUMBER, u_m_s=NUMBER, v_m_s=NUMBER, r_deg_s=NUMBER)

SCHEMAS: dict[str, dict[str, Any]] = {
    "/dgps/nmea": _object("hil.NmeaSentence", sentence=STRING),
    "/gyro/nmea": _object("hil.NmeaSentence", sentence=STRING),
    "/dgps/fix": LOCATION_FIX,
    # rate_of_turn_deg_s: the last ROT, omitted until a first one has arrived
    "/gyro/heading": _object("hil.Heading", optional=("rate_of_turn_deg_s",), heading_deg=NUMBER,
                             rate_of_turn_deg_s=NUMBER),
    "/estimate": _object("hil.Estimate", **_STATE),
    "/guidance": _object("hil.Guidance", leg=INTEGER, psi_k_deg=NUMBER, cross_track_m=NUMBER,
                         cross_track_integral_m_s=NUMBER, speed_set_m_s=NUMBER,
                         distance_to_waypoint_m=NUMBER),
    "/control": _object("hil.Control", controller=STRING, rudder_cmd_deg=NUMBER, propeller_cmd=NUMBER),
    "/actuators/state": _object("hil.ActuatorState", rudder_deg=NUMBER, propeller=NUMBER),
    "/sim/truth": _object("hil.Truth", **_STATE),
    # the firmware's own EKF (ArduPilot in the loop: hil.run.firmware_records)
    "/firmware/estimate": _object("hil.FirmwareEstimate", **_STATE),
    "/loop": _object("hil.LoopTick", tick=INTEGER, latency_s=NUMBER, exec_s=NUMBER, overrun=BOOLEAN),
    # foxglove.Log; an observation made outside the step (hil.core.alarms.observation_event) is a
    # record named by its alarm with the field "observed" (true: appeared, message its cause; false:
    # gone; docs/log-contract.md)
    "/events": LOG,
    # counts, not floods (hil.run.intake): per source and category, and the step's plausibility
    "/diagnostics": _object("hil.Diagnostics", sentences={"type": "object"},
                            plausibility={"type": "object"}),
    "/estimate/fix": LOCATION_FIX,
    "/estimate/pose": FRAME_TRANSFORM,
    "/sim/truth/pose": FRAME_TRANSFORM,
    "/route": GEOJSON,
    # every MAVLink message of the actuator link, as pymavlink's to_dict() (fields vary by type;
    # "mavpackettype" names it): bytes as hex, NaN/inf as null: an open object schema. Kept for
    # existing readers; the same messages are on /mavlink/in/<TYPE> and /mavlink/out/<TYPE>, with a
    # schema per type (MAVLINK_PREFIXES)
    "/mavlink/in": {"title": "hil.MavlinkMessage", "type": "object",
                    "properties": {"mavpackettype": STRING}, "required": ["mavpackettype"]},
    "/mavlink/out": {"title": "hil.MavlinkMessage", "type": "object",
                     "properties": {"mavpackettype": STRING}, "required": ["mavpackettype"]},
}

MAVLINK_PREFIXES = ("/mavlink/in/", "/mavlink/out/")
"""/mavlink/in/SERVO_OUTPUT_RAW …: one topic per message type and direction, its schema generated
from the dialect's field definitions (drivers/mavlink_schema.py)."""


SIM_ONLY_TOPICS = frozenset({"/sim/truth", "/sim/truth/pose"})
MAVLINK_TOPICS = frozenset({"/mavlink/in", "/mavlink/out"})
FIRMWARE_TOPICS = frozenset({"/firmware/estimate"})
"""Written only with ArduPilot SITL in the loop (hil sim --autopilot ardupilot)."""
LOCKSTEP_TOPICS = tuple(topic for topic in SCHEMAS if topic not in MAVLINK_TOPICS | FIRMWARE_TOPICS)
"""What a lockstep run writes (no actuator link); a run on devices writes the others but the
simulated truth and the firmware's estimate, and the per-type MAVLink topics."""
DEVICE_RUN_TOPICS = tuple(topic for topic in SCHEMAS if topic not in SIM_ONLY_TOPICS | FIRMWARE_TOPICS)


def schema_for(topic: str) -> dict[str, Any]:
    """The schema of a topic; topics outside the table get an open object schema named after them."""
    try:
        return SCHEMAS[topic]
    except KeyError:
        pass
    if topic.startswith(MAVLINK_PREFIXES):
        from drivers.mavlink_schema import message_schema  # pymavlink's dialect: loaded when used
        return message_schema(topic.rsplit("/", 1)[1])
    return {"title": "hil" + topic.replace("/", "."), "type": "object"}


def stamped(schema: dict[str, Any]) -> bool:
    """Whether messages of this schema get their foxglove ``timestamp`` from the log time."""
    return schema.get("title") in STAMPED_TITLES


def foxglove_time(t_ns: int) -> dict[str, int]:
    """A foxglove ``time`` object from nanoseconds since the epoch."""
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
