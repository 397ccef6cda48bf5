"""Fault files (TOML): which faults to inject into a simulated run, when, and how strong.

::

    seed = 7                     # optional: the random bits of noise_burst (default 1)

    [[fault]]
    kind = "gyro_dropout"        # one of FAULT_KINDS
    start_s = 60.0               # run time (s) the fault begins, >= 0
    duration_s = 10.0            # how long it lasts (s), > 0
    # kind-specific fields (see FAULT_KINDS): north_m, east_m, quality, deg, s, byte_error_rate, source

Used by ``hil sim --faults``, ``hil run --sim --faults`` and ``hil devices --faults``; injected by
hil/run/faults.py. Every value is range-checked; a bad file is refused with one line (ConfigError).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from hil.config.strict_toml import ConfigError, Table, load_toml

SOURCES = ("dgps", "gyro", "all")

FAULT_KINDS: dict[str, str] = {
    "dgps_dropout": "the DGPS sends nothing (a cut cable)",
    "dgps_jump": "every fix displaced by north_m, east_m (m)",
    "dgps_quality": "GGA quality replaced by quality (0-8; 1 = GPS, 6 = dead reckoning)",
    "gyro_dropout": "the gyro sends nothing",
    "gyro_frozen": "THS and HDT repeat the last heading before the fault (ROT still live)",
    "gyro_offset": "every heading turned by deg (deg)",
    "actuator_link_down": "no MAVLink either way: commands lost, no feedback or heartbeat",
    "rudder_stuck": "the rudder goes to deg and stays there, whatever it is commanded",
    "latency_spike": "sentences of source arrive s seconds late",
    "noise_burst": "each byte of source's sentences has a bit flipped with byte_error_rate",
}
"""Every fault kind and what it does."""

_FIELDS: dict[str, tuple[str, ...]] = {
    "dgps_jump": ("north_m", "east_m"), "dgps_quality": ("quality",), "gyro_offset": ("deg",),
    "rudder_stuck": ("deg",), "latency_spike": ("s", "source"), "noise_burst": ("byte_error_rate", "source"),
}
"""Kind-specific fields each kind takes (the others are refused)."""

MAX_JUMP_M = 1000.0
MAX_LATENCY_S = 10.0


@dataclass(frozen=True)
class Fault:
    """One fault: kind, start_s, duration_s (s), and its kind's fields (others at their defaults)."""
    kind: str
    start_s: float
    duration_s: float
    north_m: float = 0.0
    east_m: float = 0.0
    quality: int = 1
    deg: float = 0.0
    s: float = 1.0
    byte_error_rate: float = 0.05
    source: str = "all"

    def active(self, t_s: float) -> bool:
        """True at run time t_s in [start_s, start_s + duration_s)."""
        return self.start_s <= t_s < self.start_s + self.duration_s

    def affects(self, source: str) -> bool:
        return self.source in ("all", source)

    def describe(self) -> str:
        extra = ", ".join(f"{name} {getattr(self, name)}" for name in _FIELDS.get(self.kind, ()))
        return (f"{self.kind} from {self.start_s:g} s for {self.duration_s:g} s"
                + (f" ({extra})" if extra else ""))


@dataclass(frozen=True)
class FaultPlan:
    faults: tuple[Fault, ...] = ()
    seed: int = 1
    source_path: str = ""
    source_text: str = dataclasses.field(default="", repr=False)


def load_faults(path: str | Path) -> FaultPlan:
    """Read and check a fault file; ConfigError (one line) naming file, field and reason."""
    data, text = load_toml(path)
    root = Table(data, path, "")
    seed = root.integer("seed", 1, minimum=0)
    faults = tuple(_fault(table) for table in root.tables("fault"))
    if not faults:
        raise root.error("fault", "no [[fault]] entries")
    root.refuse_unknown()
    return FaultPlan(faults=faults, seed=seed, source_path=str(path), source_text=text)


def _fault(table: Table) -> Fault:
    kind = table.string("kind", choices=tuple(FAULT_KINDS))
    values: dict = {
        "kind": kind,
        "start_s": table.number("start_s", minimum=0.0, maximum=1e6),
        "duration_s": table.number("duration_s", minimum=0.0, maximum=1e6, exclusive_minimum=True),
    }
    for name in _FIELDS.get(kind, ()):
        if name in ("north_m", "east_m"):
            values[name] = _bounded(table, name, 0.0, -MAX_JUMP_M, MAX_JUMP_M)
        elif name == "quality":
            quality = table.integer(name, 1, minimum=0)
            if quality > 8:
                raise table.error(name, f"must be a GGA quality 0-8, got {quality}")
            values[name] = quality
        elif name == "deg":
            limit = 35.0 if kind == "rudder_stuck" else 180.0
            values[name] = table.number(name, minimum=-limit, maximum=limit)
        elif name == "s":
            values[name] = table.number(name, minimum=0.0, maximum=MAX_LATENCY_S, exclusive_minimum=True)
        elif name == "byte_error_rate":
            values[name] = table.number(name, 0.05, minimum=0.0, maximum=1.0, exclusive_minimum=True)
        elif name == "source":
            values[name] = table.string(name, "all", choices=SOURCES)
    try:
        table.refuse_unknown()
    except ConfigError as exc:
        allowed = ", ".join(("kind", "start_s", "duration_s") + _FIELDS.get(kind, ()))
        raise ConfigError(exc.path, exc.field, f"not a field of {kind} (it takes {allowed})") from None
    return Fault(**values)


def _bounded(table: Table, name: str, default: float, low: float, high: float) -> float:
    return table.number(name, default, minimum=low, maximum=high)
