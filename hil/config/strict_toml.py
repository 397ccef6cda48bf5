"""Strict reading of TOML tables: every value type- and range-checked, unknown keys refused.

A ConfigError names the file, the dotted field and the reason, so the CLI can print one line and
exit with status 2.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from pathlib import Path
from typing import Any, TypeVar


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
               maximum: float | None = None, exclusive_minimum: bool = False) -> float:
        value = self.raw(key, default)
        if value is None:
            raise self.error(key, "is required")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(key, f"must be a finite number, got {value!r}")
        if minimum is not None and (value < minimum or (exclusive_minimum and value == minimum)):
            raise self.error(key, f"must be {'>' if exclusive_minimum else '>='} {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be <= {maximum}, got {value}")
        return float(value)

    def integer(self, key: str, default: int | None = None, *, minimum: int | None = None) -> int:
        value = self.raw(key, default)
        if value is None:
            raise self.error(key, "is required")
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}, got {value}")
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

    def table(self, key: str) -> "Table":
        return Table(self.raw(key, {}), self.path, self.field(key))

    def tables(self, key: str) -> list["Table"]:
        value = self.raw(key, [])
        if not isinstance(value, list):
            raise self.error(key, "must be an array of tables ([[...]])")
        return [Table(item, self.path, f"{self.field(key)}[{i}]") for i, item in enumerate(value)]

    def numbers(self, key: str, *, minimum: float | None = None) -> list[float]:
        value = self.raw(key)
        if value is None:
            raise self.error(key, "is required")
        if not isinstance(value, list):
            raise self.error(key, f"must be an array of numbers, got {value!r}")
        out = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
                raise self.error(f"{key}[{i}]", f"must be a finite number, got {item!r}")
            if minimum is not None and item < minimum:
                raise self.error(f"{key}[{i}]", f"must be >= {minimum}, got {item}")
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
            changes[field.name] = table.number(field.name)
        elif hint is bool:
            if not isinstance(value, bool):
                raise table.error(field.name, f"must be true or false, got {value!r}")
            changes[field.name] = value
        elif hint is int:
            changes[field.name] = table.integer(field.name)
        elif hint is str:
            changes[field.name] = table.string(field.name)
        elif typing.get_origin(hint) is tuple:
            changes[field.name] = _pairs(table, field.name, value)
        else:
            raise table.error(field.name, f"cannot be set from a mission file ({hint})")
    table.refuse_unknown()
    try:
        return dataclasses.replace(base, **changes)
    except ValueError as exc:  # the dataclass's own check (__post_init__): one line naming the field
        named = [name for name in changes if str(exc).startswith(name)]
        raise table.error(named[0] if named else next(iter(changes), ""), str(exc)) from None


def _pairs(table: Table, key: str, value: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(x, (int, float)) and not
                                                        isinstance(x, bool) for x in p) for p in value):
        raise table.error(key, f"must be an array of [start, end] number pairs, got {value!r}")
    pairs = tuple((float(a), float(b)) for a, b in value)
    for i, (start, end) in enumerate(pairs):
        if end < start:
            raise table.error(f"{key}[{i}]", f"end {end} is before start {start}")
    return pairs
