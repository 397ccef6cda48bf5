"""Values that cannot crash (issue 10 part 4): every number of a mission or devices file has a range;
inside it the step runs, outside it the command says so in one line and exits with status 2.

The property test draws missions from the bundled one with a few numbers changed: inside their
ranges (hil.config.strict_toml.field_range; mission scalars and route fields by their readers)
a short lockstep run completes; one number beyond its range is refused by `hil sim` with one line
naming the field and status 2. The CLI cases of the issue follow, each as the user meets them.
"""
from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
import tomllib
import typing

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil.base.ranges import Range
from hil.config.mission import (
    EstimatorSettings,
    FailsafeSettings,
    InitialState,
    bundled_mission_path,
    load_mission,
)
from hil.config.strict_toml import ConfigError, field_range
from hil.core.controllers import LqgGains, PdpiGains, SpeedGains
from hil.log.mcaplog import McapLog
from hil.run.lockstep import run_lockstep
from sim.actuators import ActuatorConfig
from sim.environment import Environment
from sim.sensors import DgpsConfig, GyroConfig
from support import hil

TABLES = {("estimator",): EstimatorSettings, ("lqg",): LqgGains, ("pdpi",): PdpiGains,
          ("speed",): SpeedGains, ("failsafe",): FailsafeSettings,
          ("sim", "initial"): InitialState, ("sim", "dgps"): DgpsConfig,
          ("sim", "gyro"): GyroConfig, ("sim", "environment"): Environment,
          ("sim", "actuators"): ActuatorConfig}
SCALARS = {("mission", "rate_hz"): (Range(1.0, 100.0), float),
           ("mission", "rudder_limit_deg"): (Range(0.0, 35.0, exclusive_minimum=True), float),
           ("mission", "max_duration_s"): (Range(0.0, 86400.0, exclusive_minimum=True), float),
           ("sim", "seed"): (Range(0, 2**31 - 1), int),
           ("sim", "plant_step_s"): (Range(1e-4, 0.1), float)}


def knobs() -> dict[tuple[str, ...], tuple[Range, type]]:
    """Every number of the mission file this test varies: (table..., key) → (range, type)."""
    out = dict(SCALARS)
    for path, cls in TABLES.items():
        hints = typing.get_type_hints(cls)
        for field in dataclasses.fields(cls):
            if hints[field.name] in (int, float):
                out[(*path, field.name)] = (field_range(cls, field.name), hints[field.name])
    return out


KNOBS = knobs()
NAMES = sorted(KNOBS)
BASE = tomllib.loads(bundled_mission_path().read_text())


def to_toml(data: dict, prefix: str = "") -> str:
    """A TOML text of a parsed mission (tables, arrays of tables, numbers, strings, number lists)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return v.isoformat() if hasattr(v, "isoformat") else str(v)
    lines, tables = [], []
    for key, v in data.items():
        if isinstance(v, dict):
            tables.append((key, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.append((key, v))
        else:
            lines.append(f"{key} = {value(v)}")
    text = "\n".join(lines) + ("\n" if lines else "")
    for key, v in tables:
        name = f"{prefix}{key}"
        if isinstance(v, dict):
            text += f"\n[{name}]\n" + to_toml(v, name + ".")
        else:
            for item in v:
                text += f"\n[[{name}]]\n" + to_toml(item, name + ".")
    return text


def mission_with(changes: dict[tuple[str, ...], float | int]) -> str:
    data = tomllib.loads(bundled_mission_path().read_text())
    for path, number in changes.items():
        table = data
        for part in path[:-1]:
            table = table.setdefault(part, {})
        table[path[-1]] = number
    return to_toml(data)


def inside(limits: Range, kind: type) -> st.SearchStrategy:
    if kind is int:
        return st.integers(int(math.ceil(limits.minimum)), int(math.floor(limits.maximum)))
    return st.floats(limits.minimum, limits.maximum, allow_nan=False, allow_infinity=False,
                     exclude_min=limits.exclusive_minimum, exclude_max=limits.exclusive_maximum)


def outside(limits: Range, kind: type) -> st.SearchStrategy:
    choices = []
    if kind is int:
        if limits.maximum is not None:
            choices.append(st.integers(int(limits.maximum) + 1, 10**30))
        if limits.minimum is not None:
            choices.append(st.integers(-10**30, int(limits.minimum) - 1))
        return st.one_of(choices)
    if limits.maximum is not None:
        choices.append(st.floats(limits.maximum, 1e300, exclude_min=not limits.exclusive_maximum))
    if limits.minimum is not None:
        choices.append(st.floats(-1e300, limits.minimum, exclude_max=not limits.exclusive_minimum))
    return st.one_of(choices)


def test_every_number_of_the_mission_has_a_finite_range():
    for name, (limits, _kind) in KNOBS.items():
        assert limits.minimum is not None and limits.maximum is not None, name
        assert math.isfinite(limits.minimum) and math.isfinite(limits.maximum), name


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(data=st.data())
def test_inside_the_ranges_the_step_runs(tmp_path, data):
    names = data.draw(st.lists(st.sampled_from(NAMES), min_size=1, max_size=4, unique=True))
    changes = {name: data.draw(inside(*KNOBS[name]), label=".".join(name)) for name in names}
    path = tmp_path / "inside.toml"
    path.write_text(mission_with(changes))
    try:
        mission = load_mission(path)
    except ConfigError as exc:
        # the only refusals inside the ranges: fields that must agree with each other
        assert any(word in exc.reason for word in ("before", "exceed", "than")), exc
        return
    result = run_lockstep(mission, tmp_path / "inside.mcap", duration_s=2.0, log_writer=McapLog)
    assert result.ticks >= 2


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_beyond_a_range_one_line_and_status_2(tmp_path, capsys, data):
    from hil.cli.main import main
    name = data.draw(st.sampled_from(NAMES))
    value = data.draw(outside(*KNOBS[name]), label=".".join(name))
    path = tmp_path / "outside.toml"
    path.write_text(mission_with({name: value}))
    status = main(["sim", str(path), "--duration", "1", "--no-plots",
                   "--log", str(tmp_path / "never.mcap")])
    err = capsys.readouterr().err
    assert status == 2, (name, value, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and ".".join(name) in lines[0] and "Traceback" not in err, err
    assert not (tmp_path / "never.mcap").exists()


# --- the cases, as the user meets them ------------------------------------------------

def one_line_status_2(done: subprocess.CompletedProcess, fragment: str) -> None:
    assert done.returncode == 2, (done.returncode, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in done.stderr, done.stderr


def test_a_waypoint_at_1e300_is_refused_by_sim_and_run(tmp_path):
    text = bundled_mission_path().read_text().replace("north_m = 400.0", "north_m = 1e300", 1)
    (tmp_path / "far.toml").write_text(text)
    one_line_status_2(hil("sim", "far.toml", "--duration", "5", cwd=tmp_path),
                      "route.waypoint[1].north_m: must be <= 50000.0")
    one_line_status_2(hil("run", "far.toml", "--sim", "--duration", "5", cwd=tmp_path),
                      "route.waypoint[1].north_m")


DEVICES = """[dgps]
endpoint = "{dgps}"
[gyro]
endpoint = "udp://127.0.0.1:10111"
[actuators]
endpoint = "{actuators}"
"""


@pytest.mark.parametrize("dgps, actuators, field", [
    ("/dev/ttyUSB0?baud=99999999999999999999", "udpout:127.0.0.1:14550", "dgps.endpoint"),
    ("/dev/ttyUSB0?baud=4801", "udpout:127.0.0.1:14550", "dgps.endpoint"),
    ("/dev/ttyUSB0?baud=38400", "/dev/ttyACM0?baud=99999999999999999999", "actuators.endpoint"),
    ("/dev/ttyUSB0?baud=38400", "/dev/ttyACM0,1234", "actuators.endpoint"),
])
def test_a_baud_rate_outside_the_standard_set_is_refused(tmp_path, dgps, actuators, field):
    (tmp_path / "boat.toml").write_text(DEVICES.format(dgps=dgps, actuators=actuators))
    done = hil("run", str(bundled_mission_path()), "--devices", "boat.toml", "--duration", "1",
               cwd=tmp_path)
    one_line_status_2(done, f"boat.toml: {field}")
    assert "not a standard rate" in done.stderr


@pytest.mark.parametrize("table, key, value", [
    ("loop", "log_queue_records", 10**12), ("loop", "realtime_priority", 10**20),
    ("actuators", "link_timeout_s", 1e300), ("actuators.calibration", "propeller_max", 1e300),
    ("actuators.calibration", "control_group", 99999999999999999999),
])
def test_devices_numbers_have_ranges(tmp_path, table, key, value):
    from hil.config.devices import load_devices
    text = DEVICES.format(dgps="/dev/ttyUSB0?baud=38400", actuators="udpout:127.0.0.1:14550")
    # [actuators] is the last table of DEVICES: its keys go straight after it
    text += f"{key} = {value!r}\n" if table == "actuators" else f"\n[{table}]\n{key} = {value!r}\n"
    path = tmp_path / "boat.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_devices(path)
    assert info.value.field == f"{table}.{key}" and "\n" not in str(info.value)


def test_log_info_into_a_closed_pipe_says_nothing_more(tmp_path):
    from hil.config.mission import load_mission
    log = tmp_path / "run.mcap"
    run_lockstep(load_mission(), log, duration_s=5.0, log_writer=McapLog)
    for extra in ((), ("--json",)):
        reader = subprocess.Popen([sys.executable, "-m", "hil.cli", "log", "info", str(log),
                                   "--no-progress", *extra], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, env=dict(os.environ, MPLBACKEND="Agg"))
        reader.stdout.close()            # as `| head` does once it has its lines
        err = reader.stderr.read().decode()
        assert reader.wait(timeout=120) == 141, err      # 128 + SIGPIPE, as a shell reports it
        assert err == "", err


def test_a_function_that_overflows_is_one_line_without_the_library_warning(tmp_path):
    rows = ["t,delta_deg,psi_deg"] + [f"{0.1 * k:.1f},{5.0 if k % 200 < 100 else -5.0},"
                                        f"{0.01 * k:.3f}" for k in range(1200)]
    (tmp_path / "trial.csv").write_text("\n".join(rows) + "\n")
    done = hil("identify", "trial.csv", "--functions", "t**t**t**t**t**t", cwd=tmp_path)
    one_line_status_2(done, "not finite on the window")
    assert "Warning" not in done.stderr


def test_nomoto_plant_without_parameters_is_a_usage_error(tmp_path, capsys):
    from hil.cli.main import main
    assert main(["replay", str(tmp_path / "any.mcap"), "--mode", "sim", "--plant", "nomoto"]) == 2
    err = capsys.readouterr().err
    assert "--plant nomoto: needs --nomoto" in err and len(err.strip().splitlines()) == 1
