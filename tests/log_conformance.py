"""What a viewer needs of a log, checked as `mcap doctor` and the viewers' readers check it.

- every schema record is a valid JSON Schema (Draft 2020-12 meta-schema) of encoding jsonschema,
  and no two schema records are the same schema;
- every schema types each field with one JSON type (a string "type", never a list such as
  ["number", "null"], which Lichtblick's reader refuses and with it the whole topic);
- every foxglove.* schema is the published one (vendored in hil/log/foxglove_schemas/);
- every message is strict JSON (no NaN or Infinity, which JSON has not) and valid against its
  channel's schema.
File order (log times non-decreasing) is checked elsewhere.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import jsonschema
from mcap.reader import make_reader

from hil.log.contract import FRAME_TRANSFORM, GEOJSON, LOCATION_FIX, LOG

PUBLISHED = {schema["title"]: schema for schema in (LOCATION_FIX, LOG, GEOJSON, FRAME_TRANSFORM)}


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def strict_json(data: bytes) -> Any:
    return json.loads(data, parse_constant=_reject_constant)


def multi_typed_fields(schema: Any, path: str = "$") -> list[str]:
    """Paths of the (sub)schemas whose "type" is not one string (a field may be named "type")."""
    if not isinstance(schema, dict):
        return []
    found = []
    if "type" in schema and not isinstance(schema["type"], str):
        found.append(f"{path}: type {schema['type']!r}")
    for name, sub in schema.get("properties", {}).items():
        found += multi_typed_fields(sub, f"{path}.{name}")
    if "items" in schema:
        found += multi_typed_fields(schema["items"], f"{path}[]")
    for key in ("oneOf", "anyOf", "allOf"):
        for k, sub in enumerate(schema.get(key, [])):
            found += multi_typed_fields(sub, f"{path}.{key}[{k}]")
    return found


def log_problems(path: str | Path) -> tuple[list[str], Counter]:
    """(problems found, messages per topic) of an MCAP log."""
    problems: list[str] = []
    counts: Counter = Counter()
    validators: dict[int, jsonschema.protocols.Validator] = {}
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        seen: dict[bytes, str] = {}
        for schema_id, schema in summary.schemas.items():
            if schema.encoding != "jsonschema":
                problems.append(f"schema {schema.name}: encoding {schema.encoding!r}")
                continue
            if schema.data in seen:
                problems.append(f"schema {schema.name}: written twice (also as {seen[schema.data]})")
            seen[schema.data] = schema.name
            body = strict_json(schema.data)
            try:
                jsonschema.Draft202012Validator.check_schema(body)
            except jsonschema.SchemaError as exc:
                problems.append(f"schema {schema.name}: not a valid JSON schema: {exc.message}")
                continue
            problems += [f"schema {schema.name}: {p}" for p in multi_typed_fields(body)]
            if schema.name.startswith("foxglove.") and body != PUBLISHED.get(schema.name):
                problems.append(f"schema {schema.name}: not the published foxglove schema")
            validators[schema_id] = jsonschema.Draft202012Validator(body)
        for _schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            try:
                body = strict_json(message.data)
            except ValueError as exc:
                problems.append(f"{channel.topic} at {message.log_time}: {exc}")
                continue
            validator = validators.get(channel.schema_id)
            if validator is None:
                problems.append(f"{channel.topic}: no usable schema")
                continue
            error = jsonschema.exceptions.best_match(validator.iter_errors(body))
            if error is not None:
                problems.append(f"{channel.topic} at {message.log_time}: {error.message}")
    # one line per kind of problem is enough to read
    unique = list(dict.fromkeys(problems))
    return unique[:50], counts
