"""A JSON schema per MAVLink message type, from the dialect's own field definitions, and the log body
of a message that conforms to it.

pymavlink's generated classes carry, per message, ``fieldnames``, ``fieldtypes`` (the C types of
the XML definition: ``uint16_t``, ``float``, ``char`` …), ``array_lengths`` (0 for a scalar) and
``fieldunits_by_name``. The schema maps them to one JSON type per field, as the viewers' schema
readers require:

- integer C types → ``integer`` (with the type's range); ``float``/``double`` → ``number``;
- ``char``, ``char[N]`` → ``string`` (pymavlink decodes them so); other arrays → ``array`` of
  those items (non-finite floats in a float array become 0.0: an array keeps its positions).

Float fields are optional: MAVLink uses NaN for "no value" (e.g. the unused params of COMMAND_LONG)
and JSON has no NaN, so a non-finite float is left out of the body. Every other field is required.
Messages of an id the dialect does not know (pymavlink's ``UNKNOWN_<id>``) get one schema,
``mavlink.UNKNOWN``, with the payload as hex.
"""
from __future__ import annotations

import math
import os
from functools import cache
from typing import Any

os.environ["MAVLINK20"] = "1"  # before pymavlink: it reads it at import

from pymavlink.dialects.v20 import ardupilotmega as dialect  # noqa: E402

_INTEGER_RANGES = {
    "int8_t": (-2 ** 7, 2 ** 7 - 1), "uint8_t": (0, 2 ** 8 - 1),
    "int16_t": (-2 ** 15, 2 ** 15 - 1), "uint16_t": (0, 2 ** 16 - 1),
    "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
    "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1),
    "uint8_t_mavlink_version": (0, 2 ** 8 - 1),
}
_FLOATS = {"float", "double"}
_BY_NAME = {cls.msgname: cls for cls in dialect.mavlink_map.values()}

UNKNOWN_SCHEMA: dict[str, Any] = {
    "title": "mavlink.UNKNOWN",
    "description": "A MAVLink message of an id the dialect (ardupilotmega) does not define",
    "type": "object",
    "properties": {"mavpackettype": {"type": "string", "description": "UNKNOWN_<message id>"},
                   "data": {"type": "string", "description": "payload bytes as hex"}},
    "required": ["mavpackettype", "data"],
}


def _item_schema(c_type: str) -> dict[str, Any]:
    if c_type in _FLOATS:
        return {"type": "number"}
    low, high = _INTEGER_RANGES[c_type]
    return {"type": "integer", "minimum": low, "maximum": high}


@cache
def message_schema(name: str) -> dict[str, Any]:
    """JSON schema of message type ``name`` (e.g. "SERVO_OUTPUT_RAW") in the ardupilotmega dialect."""
    cls = _BY_NAME.get(name)
    if cls is None:
        return UNKNOWN_SCHEMA
    units = getattr(cls, "fieldunits_by_name", {}) or {}
    properties: dict[str, Any] = {"mavpackettype": {"type": "string", "const": name}}
    required = ["mavpackettype"]
    for field, c_type, length in _fields(cls):
        if c_type == "char":  # pymavlink decodes char and char[N] as text
            schema: dict[str, Any] = {"type": "string", "maxLength": length or 1}
        elif length:
            schema = {"type": "array", "items": _item_schema(c_type), "maxItems": length}
        else:
            schema = _item_schema(c_type)
        schema["description"] = c_type + (f"[{length}]" if length else "") + (
            f", {units[field]}" if field in units else "")
        properties[field] = schema
        if c_type not in _FLOATS:
            required.append(field)
    return {"title": f"mavlink.{name}", "description": f"MAVLink {name} (ardupilotmega dialect)",
            "type": "object", "properties": properties, "required": required}


def _fields(cls: Any) -> list[tuple[str, str, int]]:
    """(name, C type, array length or 0) of each field in definition order. pymavlink keeps
    fieldtypes in definition order but array_lengths in wire order (ordered_fieldnames: largest
    types first), so the lengths are looked up by name."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    return [(name, c_type, lengths[name]) for name, c_type in zip(cls.fieldnames, cls.fieldtypes)]


_LEFT_OUT = object()  # a field's value that is not put in the body


def message_body(fields: dict[str, Any]) -> dict[str, Any]:
    """A message's fields (pymavlink's to_dict, bytes possibly already as hex) as its schema wants:
    non-finite floats left out, byte payloads as lists of integers (or hex for unknown ids)."""
    name = fields.get("mavpackettype", "")
    cls = _BY_NAME.get(name)
    if cls is None:
        return _unknown_body(name, fields.get("data", ""))
    body: dict[str, Any] = {"mavpackettype": name}
    for field, c_type, length in _fields(cls):
        if field not in fields:
            continue
        value = _field_value(fields[field], c_type, length)
        if value is not _LEFT_OUT:
            body[field] = value
    return body


def _unknown_body(name: Any, data: Any) -> dict[str, Any]:
    """The body of a message of an id the dialect does not know: its payload as hex."""
    if isinstance(data, (bytes, bytearray)):
        data = bytes(data).hex()
    elif not isinstance(data, str):
        data = str(data)
    return {"mavpackettype": str(name), "data": data}


def _field_value(value: Any, c_type: str, length: int) -> Any:
    """One field's value as its schema wants, or _LEFT_OUT for a float with no value."""
    if c_type in _FLOATS:
        if length:
            return [float(v) if v is not None and math.isfinite(v) else 0.0 for v in value]
        if value is None or not math.isfinite(value):  # the link writes NaN as None (null)
            return _LEFT_OUT
        return value
    if length and c_type != "char":
        if isinstance(value, str):  # bytes the link wrote as hex
            return list(bytes.fromhex(value))
        return list(value)
    if c_type == "char" and isinstance(value, (bytes, bytearray)):
        return bytes(value).decode("latin-1")
    return value
