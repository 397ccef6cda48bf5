"""Strict reading of TOML tables: every value type- and range-checked, unknown keys refused.

A ConfigError names the file, the dotted field and the reason, so the CLI can print one line and
exit with status 2.

Ranges: every number read has one. A settings dataclass declares it next to the field with
``Annotated[float, Range(...)]`` (hil.base.ranges); a field without one gets the range of its unit
suffix (:data:`UNIT_RANGES`: ``_s`` a day, ``_m`` 100 km, ...) or, without a unit, |x| ≤ 1e6; the
explicit readers (Table.number, Table.integer) take ``within=Range(...)`` or minimum/maximum.
So no value from a file can carry 1e300 into the step, and a refusal names the range and its reason.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from pathlib import Path
from typing import Any, TypeVar

from hil.base.ranges import Range

UNIT_RANGES: tuple[tuple[str, Range], ...] = (
    ("_deg_s", Range(-360.0, 360.0, "a turn rate beyond a full turn per second")),
    ("_m_s", Range(-50.0, 50.0, "speeds of a model boat, its wind and current")),
    ("_hz", Range(0.0, 1000.0, "rates this gateway's loop and sensors can run at",
                  exclusive_minimum=True)),
    ("_s", Range(0.0, 86400.0, "durations and times up to a day")),
    ("_m", Range(-100_000.0, 100_000.0, "distances on a lake, within 100 km")),
    ("_deg", Range(-3600.0, 3600.0, "angles within ten turns")),
    ("_us", Range(0.0, 65535.0, "a PWM pulse width in a MAVLink uint16")),
)
"""The range of a number without a declared one, by the unit its name ends in (first match)."""
UNITLESS_RANGE = Range(-1e6, 1e6, "no declared range: a gain, factor or count of sensible size")
INTEGER_RANGE = Range(-2**31, 2**31 - 1, "a 32-bit integer")


def default_range(name: str, integer: bool = False) -> Range:
    """The range a field without a declared one gets (:data:`UNIT_RANGES` by its name)."""
    for suffix, limits in UNIT_RANGES:
        if name.endswith(suffix):
            return limits
    return INTEGER_RANGE if integer else UNITLESS_RANGE


def explicit_range(key: str, minimum: float | None, maximum: float | None,
                   exclusive_minimum: bool = False, integer: bool = False) -> Range:
    """minimum/maximum given to a reader, with the missing side from :func:`default_range`."""
    fallback = default_range(key, integer)
    return Range(fallback.minimum if minimum is None else minimum,
                 fallback.maximum if maximum is None else maximum,
                 fallback.why if minimum is None or maximum is None else "",
                 exclusive_minimum=exclusive_minimum if minimum is not None
                 else fallback.exclusive_minimum)


def field_range(cls: type, name: str) -> Range:
    """The range of a dataclass field: its ``Annotated`` Range, else :func:`default_range`."""
    hint = typing.get_type_hints(cls, include_extras=True)[name]
    for mark in getattr(hint, "__metadata__", ()):
        if isinstance(mark, Range):
            return mark
    return default_range(name, integer=typing.get_args(hint)[:1] == (int,) or hint is int)


class ConfigError(Exception):
    """A bad configuration file: ``str()`` is one line naming file, field and reason."""

    def __init__(self, path: str | Path, field: str, reason: str) -> None:
        self.path, self.field, self.reason = str(path), field, reason
        where = f"{self.path}: {field}" if field else self.path
        super().__init__(f"{where}: {reason}")


def load_toml(path: str | Path) -> tuple[dict[str, Any], str]:
    """Parsed table and source text of a TOML file, or a ConfigError saying why not."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(path, "", "no such file") from None
    except IsADirectoryError:
        raise ConfigError(path, "", "is a directory, not a TOML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "", f"cannot be read ({exc})") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "", f"not valid TOML ({exc})") from None


class Table:
    """A view of one TOML table that remembers which keys were read, to refuse the rest."""

    def __init__(self, data: Any, path: str | Path, where: str) -> None:
        if not isinstance(data, dict):
            raise ConfigError(path, where, f"must be a table, got {type(data).__name__}")
        self.data, self.path, self.where = data, path, where
        self._read: set[str] = set()

    def field(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def error(self, key: str, reason: str) -> ConfigError:
        return ConfigError(self.path, self.field(key), reason)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        self._read.add(key)
        return self.data.get(key, default)

    def number(self, key: str, default: float | None = None, *, minimum: float | None = None,
               maximum: float | None = None, exclusive_minimum: bool = False,
               within: Range | None = None) -> float:
        """A finite number in range: ``within`` if given, else minimum/maximum, else the
        default range of the key's unit suffix (:func:`default_range`)."""
        value = self.raw(key, default)
        if value is None:
            raise self.error(key, "is required")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(key, f"must be a finite number, got {value!r}")
        if within is None:
            within = explicit_range(key, minimum, maximum, exclusive_minimum)
        problem = within.problem(float(value))
        if problem:
            raise self.error(key, problem)
        return float(value)

    def integer(self, key: str, default: int | None = None, *, minimum: int | None = None,
                maximum: int | None = None, within: Range | None = None) -> int:
        value = self.raw(key, default)
        if value is None:
            raise self.error(key, "is required")
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {value!r}")
        if within is None:
            within = explicit_range(key, minimum, maximum, integer=True)
        problem = within.problem(value) if abs(value) < 2**63 else (
            f"must be {within.text()}, got {value}")
        if problem:
            raise self.error(key, problem)
        return value

    def string(self, key: str, default: str | None = None, *, choices: tuple[str, ...] = ()) -> str:
        value = self.raw(key, default)
        if value is None:
            raise self.error(key, "is required")
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        if choices and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def table(self, key: str) -> Table:
        return Table(self.raw(key, {}), self.path, self.field(key))

    def tables(self, key: str) -> list[Table]:
        value = self.raw(key, [])
        if not isinstance(value, list):
            raise self.error(key, "must be an array of tables ([[...]])")
        return [Table(item, self.path, f"{self.field(key)}[{i}]") for i, item in enumerate(value)]

    def numbers(self, key: str, *, minimum: float | None = None, maximum: float | None = None,
                within: Range | None = None) -> list[float]:
        value = self.raw(key)
        if value is None:
            raise self.error(key, "is required")
        if not isinstance(value, list):
            raise self.error(key, f"must be an array of numbers, got {value!r}")
        if within is None:
            within = explicit_range(key, minimum, maximum)
        out = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
                raise self.error(f"{key}[{i}]", f"must be a finite number, got {item!r}")
            problem = within.problem(float(item))
            if problem:
                raise self.error(f"{key}[{i}]", problem)
            out.append(float(item))
        return out

    def refuse_unknown(self) -> None:
        unknown = sorted(set(self.data) - self._read)
        if unknown:
            raise self.error(unknown[0], "unknown field (check the spelling)")


T = TypeVar("T")


def dataclass_from_table(cls: type[T], table: Table, base: T | None = None) -> T:
    """An instance of a frozen dataclass with fields overridden from the table, each type-checked
    against the field's annotation (float, int, bool, str, tuple of float pairs). Unknown keys refused."""
    base = base if base is not None else cls()
    hints = typing.get_type_hints(cls)
    changes: dict[str, Any] = {}
    for field in dataclasses.fields(cls):
        if not field.init or not table.has(field.name):
            continue
        hint = hints[field.name]
        value = table.raw(field.name)
        if hint is float:
            changes[field.name] = table.number(field.name, within=field_range(cls, field.name))
        elif hint is bool:
            if not isinstance(value, bool):
                raise table.error(field.name, f"must be true or false, got {value!r}")
            changes[field.name] = value
        elif hint is int:
            changes[field.name] = table.integer(field.name, within=field_range(cls, field.name))
        elif hint is str:
            changes[field.name] = table.string(field.name)
        elif typing.get_origin(hint) is tuple:
            changes[field.name] = _pairs(table, field.name, value, field_range(cls, field.name))
        else:
            raise table.error(field.name, f"cannot be set from a mission file ({hint})")
    table.refuse_unknown()
    try:
        return dataclasses.replace(base, **changes)
    except ValueError as exc:  # the class's own cross-field checks (__post_init__): one line
        raise ConfigError(table.path, table.where, str(exc)) from None


def _pairs(table: Table, key: str, value: Any, within: Range) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(x, (int, float)) and not
                                                        isinstance(x, bool) for x in p) for p in value):
        raise table.error(key, f"must be an array of [start, end] number pairs, got {value!r}")
    pairs = tuple((float(a), float(b)) for a, b in value)
    for i, (start, end) in enumerate(pairs):
        problem = within.problem(start) or within.problem(end)
        if problem:
            raise table.error(f"{key}[{i}]", problem)
        if end < start:
            raise table.error(f"{key}[{i}]", f"end {end} is before start {start}")
    return pairs
