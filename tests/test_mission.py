"""Mission files: the bundled default reads; every kind of bad file is refused naming file and field."""
from __future__ import annotations

from pathlib import Path

import pytest

from hil.config.mission import bundled_mission_path, load_mission
from hil.config.strict_toml import ConfigError

GOOD = bundled_mission_path().read_text()


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "m.toml"
    path.write_text(text)
    return path


def test_default_mission_is_the_three_leg_route_at_0_8_m_s():
    mission = load_mission()
    assert mission.route.legs_total == 3
    assert mission.route.leg_speeds_m_s == (0.8, 0.8, 0.8)
    assert mission.rate_hz == 10.0
    assert mission.controller == "lqg"
    assert "[[route.waypoint]]" in mission.source_text


def test_waypoints_in_lat_lon_land_where_local_ones_do(tmp_path):
    mission = load_mission()
    lat, lon = mission.frame.to_geodetic(600.0, 120.0)
    text = GOOD.replace("north_m = 600.0\neast_m = 120.0", f"lat_deg = {lat!r}\nlon_deg = {lon!r}")
    assert text != GOOD
    other = load_mission(write(tmp_path, text))
    north, east = other.route.waypoints_m[2]
    assert north == pytest.approx(600.0, abs=1e-6) and east == pytest.approx(120.0, abs=1e-6)


@pytest.mark.parametrize("change, field, reason", [
    (("rate_hz = 10.0", "rate_hz = 1000.0"), "mission.rate_hz", "<= 100"),
    (("rate_hz = 10.0", 'rate_hz = "fast"'), "mission.rate_hz", "finite number"),
    (('controller = "lqg"', 'controller = "mpc"'), "mission.controller", "one of lqg, pdpi"),
    (("leg_speeds_m_s = [0.8, 0.8, 0.8]", "leg_speeds_m_s = [0.8, 0.8]"), "route.leg_speeds_m_s",
     "one speed per leg"),
    (("acceptance_radius_m = 30.0", "acceptance_radius_m = -1.0"), "route.waypoint[0]"
     ".acceptance_radius_m", "> 0"),
    (("seed = 1", "seed = 1\nsede = 2"), "sim.sede", "unknown field"),
    (("[sim.initial]", "[sim.wind]\nspeed_m_s = 4.0\n[sim.initial]"), "sim.wind", "unknown field"),
    (("origin_lat_deg = 53.5960", "origin_lat_deg = 95.0"), "mission.origin_lat_deg", "<= 89.9"),
    (('start_utc = "2016-06-01T10:00:00+00:00"', 'start_utc = "yesterday"'), "sim.start_utc",
     "ISO 8601"),
])
def test_bad_field_is_named_with_its_reason(tmp_path, change, field, reason):
    old, new = change
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    assert info.value.field == field
    assert reason in info.value.reason
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_mission(write(tmp_path, "[mission\nname="))
    with pytest.raises(ConfigError, match="no such file"):
        load_mission(tmp_path / "absent.toml")


def test_sensor_and_environment_sections_override_defaults(tmp_path):
    text = GOOD.replace("[sim.initial]", "[sim.dgps]\nrate_hz = 5.0\n[sim.environment]\n"
                        "wind_speed_m_s = 4.0\n[sim.initial]")
    mission = load_mission(write(tmp_path, text))
    assert mission.sim.dgps.rate_hz == 5.0
    assert mission.sim.environment.wind_speed_m_s == 4.0


# Tables whose fields are also checked together (each settings class's problems(), past the ranges
# of single fields): the first problem is the file's error, at its field.
@pytest.mark.parametrize("table, field, reason", [
    ('[trial]\nkind = "circle"', "trial.kind", "must be one of zigzag, step, turn, got 'circle'"),
    ("[trial]\nswitch_heading_deg = 180.0", "trial.switch_heading_deg", "must be in [0, 180)"),
    ("[track_pilot]\nsway_max_m_s = 0.0", "track_pilot.sway_max_m_s", "must be > 0, got 0.0"),
    ("[plausibility]\nreinit_after = 1", "plausibility.reinit_after", "must be >= 2"),
])
def test_a_table_checked_as_a_whole_names_its_first_problem(tmp_path, table, field, reason):
    path = write(tmp_path, f"{GOOD}\n{table}\n")
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    assert (info.value.field, str(path) in str(info.value)) == (field, True)
    assert info.value.reason.startswith(reason), info.value.reason
