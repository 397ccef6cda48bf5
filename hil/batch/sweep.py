"""Sweep files: a base mission and the axes to vary, read strictly into the list of cases.

    mission = "silm-3leg"          # a bundled mission's name or a path (relative to the sweep file)
    duration_s = 600.0             # optional, as `hil sim --duration`
    group_by = ["controller"]      # optional: the axes the summary groups by (default: all but the seed)
    [axes]                         # the product of every axis, in file order (the last varies fastest)
    controller = ["lqg", "pdpi"]
    "sim.seed" = [1, 2, 3]         # any mission field by its dotted path
    [[case]]                       # explicit cases, after the product (or instead of it)
    controller = "lqg"
    "sim.seed" = 7

An axis is a mission field by its dotted TOML path ("sim.environment.wind_speed_m_s", "lqg.k1",
"route.waypoint.1.north_m": a number indexes an array of tables), or one of the short names in
ALIASES; ``set_speed_m_s`` sets every leg's speed. A case's mission is the base mission's TOML table
with its axes' values put in, read by the same strict reader as a mission file
(hil.config.mission.mission_from_toml): an unknown field or a bad value is refused before anything
runs, with one line naming the sweep file, the axis and the reason. The case's mission is also kept
as TOML text (``Case.mission_text``): `hil sim` on that text sails the same case.

The ``autopilot`` axis is not a mission field either: "standin" (plain lockstep) or "ardupilot"
(ArduPilot Rover SITL in the loop, one firmware per case, hil.run.sitl_lockstep); a case whose
controller is the firmware's own ("ardupilot-auto") sails on the firmware without it
(``case_autopilot``).

The ``faults`` axis is not a mission field: its values are fault files (hil/config/faults.py; a
path relative to the sweep file, or "" for none), injected on the case's wires as `hil sim --faults`
does. Each file is read and checked with the sweep; the plan travels with the case (``Case.faults``),
so a worker needs no copy of the file.
"""
from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from hil.config.faults import FaultPlan, load_faults
from hil.config.mission import Mission, bundled_mission_path, mission_from_toml
from hil.config.strict_toml import ConfigError, Table, load_toml

ALIASES = {
    "controller": "mission.controller",
    "estimator": "mission.estimator",
    "seed": "sim.seed",
    "wind_speed_m_s": "sim.environment.wind_speed_m_s",
    "wind_from_deg": "sim.environment.wind_from_deg",
    "current_speed_m_s": "sim.environment.current_speed_m_s",
    "current_to_deg": "sim.environment.current_to_deg",
    "dgps_sigma_m": "sim.dgps.sigma_m",
    "gyro_sigma_deg": "sim.gyro.sigma_deg",
}
"""Short axis names for the usual questions, and the mission field each one sets."""

AUTOPILOT = "autopilot"  # the autopilot board of a case (not a mission field): see case_autopilot
AUTOPILOTS = ("standin", "ardupilot")
SET_SPEED = "set_speed_m_s"  # every leg's u_z: route.leg_speeds_m_s = [v] * legs
SEED_PATH = "sim.seed"
FAULTS = "faults"  # a fault file per case (not a mission field)


@dataclass(frozen=True)
class Case:
    """One run of a sweep: its axes as written in the sweep file, and its whole mission."""
    index: int
    axes: dict[str, Any]
    mission_text: str
    seed: int
    faults: FaultPlan | None = None   # the case's fault file, read (None: no faults)
    autopilot: str = "standin"        # "ardupilot": the firmware in the loop (hil.run.sitl_lockstep)

    @property
    def name(self) -> str:
        return f"case-{self.index:03d}"


@dataclass(frozen=True)
class Sweep:
    path: Path
    text: str
    mission_path: Path
    duration_s: float | None
    axis_names: tuple[str, ...]
    group_by: tuple[str, ...]
    cases: tuple[Case, ...]


def field_path(axis: str) -> str:
    """The dotted mission path an axis sets (an alias resolved)."""
    return ALIASES.get(axis, axis)


def set_field(data: dict[str, Any], axis: str, value: Any) -> None:
    """Put value at the axis' dotted path in a mission's TOML table (in place), making the tables
    on the way. ValueError (the reason) when the path runs through something that is not a table."""
    if axis in (FAULTS, AUTOPILOT):
        return  # not a mission field: see fault_plan, case_autopilot
    if axis == SET_SPEED:
        legs = len(data.get("route", {}).get("leg_speeds_m_s", []))
        data.setdefault("route", {})["leg_speeds_m_s"] = [value] * max(legs, 1)
        return
    parts = field_path(axis).split(".")
    if not all(parts):
        raise ValueError("an empty name in the dotted path")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        where = ".".join(parts[:depth + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ValueError(f"{where}: the array has {len(node)} tables; index 0..{len(node) - 1}")
            node = node[int(part)]
        else:
            node = node.setdefault(part, {})
        if not isinstance(node, (dict, list)):
            raise ValueError(f"{where} is a value, not a table")
    if isinstance(node, list):
        raise ValueError(f"{'.'.join(parts[:-1])} is an array of tables: name one by its index")
    node[parts[-1]] = value


def case_mission(base: dict[str, Any], axes: dict[str, Any]) -> dict[str, Any]:
    """The base mission's TOML table with the axes' values put in (a copy)."""
    data = copy.deepcopy(base)
    for axis, value in axes.items():
        set_field(data, axis, value)
    return data


def load_sweep(path: str | Path) -> Sweep:
    """Read a sweep file and check every case's mission; ConfigError (one line) if anything is wrong."""
    path = Path(path)
    data, text = load_toml(path)
    root = Table(data, path, "")
    mission_path = _mission_path(root, path)
    duration_s = root.number("duration_s", minimum=0.0, exclusive_minimum=True) \
        if root.has("duration_s") else None
    base, base_text = load_toml(mission_path)
    mission_from_toml(copy.deepcopy(base), base_text, mission_path)  # the base itself must be good

    axes = _axes(root.table("axes"), path)
    explicit = [(f"case[{i}]", dict(t.data)) for i, t in enumerate(root.tables("case"))]
    for _, values in explicit:
        for name in values:
            if not isinstance(name, str) or not name:
                raise ConfigError(path, "case", "axis names must be non-empty strings")
    names = list(axes) + [n for _, c in explicit for n in c if n not in axes]
    axis_names = tuple(dict.fromkeys(names))
    if not axis_names and not explicit:
        raise ConfigError(path, "axes", "no cases: give [axes] (their product) or [[case]] tables")
    group_by = _group_by(root, path, axis_names)
    root.refuse_unknown()

    for name, values in axes.items():  # each value alone: the error names the axis that is wrong
        for value in values:
            _check(base, base_text, mission_path, {name: value}, path, f"axes.{name}")
    product = [("axes", dict(zip(axes, combo))) for combo in itertools.product(*axes.values())] \
        if axes else []
    cases = []
    plans: dict[str, FaultPlan | None] = {}
    for index, (where, case_axes) in enumerate(product + explicit):
        mission = _check(base, base_text, mission_path, case_axes, path, where)
        faults = fault_plan(case_axes.get(FAULTS, ""), path, f"{where}.{FAULTS}", plans)
        autopilot = case_autopilot(case_axes, mission, path, where)
        cases.append(Case(index, case_axes, mission_toml(base, case_axes, path, index),
                          mission.sim.seed, faults, autopilot))
    return Sweep(path, text, mission_path, duration_s, axis_names, group_by, tuple(cases))


def mission_toml(base: dict[str, Any], axes: dict[str, Any], sweep_path: Path, index: int) -> str:
    """A case's whole mission as TOML text (the base table with the axes put in)."""
    header = (f"# case {index} of the sweep {sweep_path}: "
              + ", ".join(f"{k} = {v!r}" for k, v in axes.items()) + "\n")
    if axes.get(FAULTS):
        header += (f"# sail it with its faults: hil sim THIS.toml --faults "
                   f"{sweep_path.parent / axes[FAULTS]}\n")
    return header + tomli_w.dumps(case_mission(base, axes))


def case_autopilot(axes: dict[str, Any], mission: Mission, sweep_path: Path, where: str) -> str:
    """The case's autopilot board: its ``autopilot`` axis ("standin", the stand-in vehicle of plain
    lockstep, or "ardupilot", ArduPilot Rover SITL in the loop: one firmware per case on an
    instance of its own), else "ardupilot" for a controller that is the firmware's own navigation
    and "standin" for the others. ConfigError for another value, a firmware controller on the
    stand-in, or "ardupilot" without ``ARDUPILOT_SITL`` (checked before anything sails)."""
    from hil.config.mission import FIRMWARE_CONTROLLERS
    from sim.sitl.firmware import FirmwareNotFound, firmware_path

    firmware_controller = mission.controller in FIRMWARE_CONTROLLERS
    value = axes.get(AUTOPILOT, "ardupilot" if firmware_controller else "standin")
    if value not in AUTOPILOTS:
        raise ConfigError(sweep_path, f"{where}.{AUTOPILOT}",
                          f"must be one of {', '.join(AUTOPILOTS)}, got {value!r}")
    if firmware_controller and value != "ardupilot":
        raise ConfigError(sweep_path, f"{where}.{AUTOPILOT}",
                          f"controller {mission.controller!r} is the firmware's own navigation: it "
                          "needs autopilot \"ardupilot\"")
    if value == "ardupilot":
        try:
            firmware_path()
        except FirmwareNotFound as exc:
            raise ConfigError(sweep_path, f"{where}.{AUTOPILOT}", str(exc)) from None
    return value


def fault_plan(value: Any, sweep_path: Path, where: str,
               plans: dict[str, FaultPlan | None]) -> FaultPlan | None:
    """The fault file a ``faults`` value names (relative to the sweep file), read once per name;
    None for "". ConfigError naming the sweep's axis, or the fault file's own field, when bad."""
    if not isinstance(value, str):
        raise ConfigError(sweep_path, where, f"must be a fault file's path or \"\", got {value!r}")
    if value not in plans:
        if not value:
            plans[value] = None
        else:
            fault_path = sweep_path.parent / value
            if not fault_path.is_file():
                raise ConfigError(sweep_path, where, f"no fault file {fault_path}")
            plans[value] = load_faults(fault_path)
    return plans[value]


def _mission_path(root: Table, sweep_path: Path) -> Path:
    name = root.string("mission")
    candidate = sweep_path.parent / name
    if name.endswith(".toml") or "/" in name or candidate.exists():
        if not candidate.is_file():
            raise root.error("mission", f"no mission file {candidate}")
        return candidate
    bundled = bundled_mission_path(name)
    if not bundled.is_file():
        raise root.error("mission", f"no bundled mission {name!r} and no file {candidate}")
    return bundled


def _axes(table: Table, path: Path) -> dict[str, list[Any]]:
    axes = {}
    for name in table.data:
        values = table.raw(name)
        if not isinstance(values, list):
            raise ConfigError(path, f"axes.{name}", f"must be an array of values, got {values!r}")
        if not values:
            raise ConfigError(path, f"axes.{name}", "is empty: the product of the axes has no case")
        axes[name] = values
    return axes


def _group_by(root: Table, path: Path, axis_names: tuple[str, ...]) -> tuple[str, ...]:
    if not root.has("group_by"):
        return tuple(n for n in axis_names if field_path(n) != SEED_PATH)
    value = root.raw("group_by")
    if not isinstance(value, list) or not all(isinstance(n, str) for n in value):
        raise ConfigError(path, "group_by", f"must be an array of axis names, got {value!r}")
    for name in value:
        if name not in axis_names:
            raise ConfigError(path, "group_by", f"{name!r} is not an axis of this sweep")
    return tuple(value)


def _check(base: dict[str, Any], base_text: str, mission_path: Path, axes: dict[str, Any],
           sweep_path: Path, where: str) -> Mission:
    try:
        data = case_mission(base, axes)
        return mission_from_toml(data, base_text, mission_path)
    except ValueError as exc:
        raise ConfigError(sweep_path, where, str(exc)) from None
    except ConfigError as exc:
        reason = f"mission field {exc.field}: {exc.reason}" if exc.field else exc.reason
        if exc.reason.startswith("unknown field"):
            reason = f"{exc.field} is not a mission field (check the spelling; docs/mission.md)"
        raise ConfigError(sweep_path, where, reason) from None
