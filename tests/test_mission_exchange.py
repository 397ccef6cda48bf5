"""`hil mission import/export`: QGroundControl .plan, QGC WPL 110 .waypoints and GPX, read from
files written to the formats' documentation (tests/data/missions/README.md), round trips through
every format, pymavlink's own WPL reader and writer as a peer we did not write, bad files refused
with one line and status 2, and the done-when: a .plan route over Lake Silm imported and sailed."""
from __future__ import annotations

import dataclasses
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from hil.base.frames import LocalFrame
from hil.cli.main import main
from hil.config.exchange import gpx, plan, waypoints
from hil.config.exchange.formats import FORMATS, read_route
from hil.config.exchange.georoute import ImportDefaults, mission_toml, route_of_mission, warnings_of
from hil.config.mission import bundled_mission_path, load_mission
from hil.log.mcaplog import read_metadata
from support import hil

DATA = Path(__file__).parent / "data" / "missions"
ROUTE_LOCAL_M = [(0.0, 0.0), (300.0, 50.0), (520.0, 220.0), (600.0, 500.0), (550.0, 800.0)]
"""The fixture route as designed (north, east) m from its first waypoint; the files hold it to 1e-7 deg."""
FIXTURE_M = 0.02      # 1e-7 deg of latitude is 1.1 cm
ROUND_TRIP_M = 1e-5   # local coordinates are written to the micrometre


def imported(path: Path, tmp_path: Path, defaults: ImportDefaults = ImportDefaults()):
    """The mission a file imports to, read back through the ordinary mission loader."""
    out = tmp_path / f"{path.stem}-{path.suffix[1:]}.toml"
    out.write_text(mission_toml(read_route(path, defaults), path.stem, path, defaults))
    return load_mission(out)


def assert_same_route(a, b, tol_m: float = ROUND_TRIP_M) -> None:
    np.testing.assert_allclose(a.route.waypoints_m, b.route.waypoints_m, rtol=0, atol=tol_m)
    assert a.route.acceptance_radii_m == b.route.acceptance_radii_m
    assert a.route.leg_speeds_m_s == b.route.leg_speeds_m_s


# --- the fixtures, read as their documentation defines them ------------------------------------

def test_plan_gives_waypoints_radii_speeds_and_the_origin_at_the_first_waypoint(tmp_path):
    mission = imported(DATA / "silm-route.plan", tmp_path)
    assert (mission.origin_lat_deg, mission.origin_lon_deg) == (53.596, 19.563)  # not the planned home
    np.testing.assert_allclose(mission.route.waypoints_m, ROUTE_LOCAL_M, rtol=0, atol=FIXTURE_M)
    assert mission.route.acceptance_radii_m == (30.0, 25.0, 30.0, 30.0, 30.0)  # param2, else the default
    assert mission.route.leg_speeds_m_s == (0.8, 0.8, 0.7, 0.7)                # DO_CHANGE_SPEED items
    route = read_route(DATA / "silm-route.plan")
    assert route.unused == ("mission.items[7] NAV_RETURN_TO_LAUNCH (20)",)
    # the simulated boat starts on the first waypoint heading along the first leg
    assert mission.sim.initial.psi_deg == pytest.approx(math.degrees(math.atan2(50, 300)), abs=0.01)


def test_the_same_route_in_each_format_imports_alike(tmp_path):
    from_plan = imported(DATA / "silm-route.plan", tmp_path)
    from_wpl = imported(DATA / "silm-route.waypoints", tmp_path)
    assert_same_route(from_plan, from_wpl, tol_m=1e-9)
    assert_same_route(from_plan, imported(DATA / "silm-route-coordinate-layout.plan", tmp_path), tol_m=1e-9)
    assert (from_wpl.origin_lat_deg, from_wpl.origin_lon_deg) == (53.596, 19.563)  # item 0 is home
    wpl_route = read_route(DATA / "silm-route.waypoints")
    assert wpl_route.unused == ("line 10 item 8 NAV_RETURN_TO_LAUNCH (20)",)
    assert wpl_route.notes[0].startswith("line 2: item 0 is the home position")

    from_gpx = imported(DATA / "silm-route.gpx", tmp_path, ImportDefaults(acceptance_radius_m=12.0,
                                                                           speed_m_s=0.6))
    np.testing.assert_allclose(from_gpx.route.waypoints_m, from_plan.route.waypoints_m, rtol=0, atol=1e-9)
    assert from_gpx.route.acceptance_radii_m == (12.0,) * 5   # GPX has neither: the defaults given
    assert from_gpx.route.leg_speeds_m_s == (0.6,) * 4
    gpx_route = read_route(DATA / "silm-route.gpx")
    assert gpx_route.name == "silm-route"
    assert [w.name for w in gpx_route.waypoints] == ["Start", "Buoy 1", "Buoy 2", "Buoy 3", "Finish"]
    assert gpx_route.unused == ("wpt: 1 waypoints outside a route",)


def test_a_file_written_the_way_ardupilot_writes_its_missions(tmp_path):
    route = read_route(DATA / "ardupilot-style.waypoints")
    assert route.unused == ("line 6 item 4 DO_SET_SERVO (183)", "line 8 item 6 NAV_LOITER_TURNS (18)")
    assert route.notes == ("line 2: item 0 is the home position, not a waypoint of the route",
                           "waypoint 2 ('WP2') repeats the position of the one before: merged")
    mission = imported(DATA / "ardupilot-style.waypoints", tmp_path)
    # six decimals: 1e-6 deg is 0.11 m of latitude
    np.testing.assert_allclose(mission.route.waypoints_m, ROUTE_LOCAL_M[:4], rtol=0, atol=0.11)
    assert mission.route.leg_speeds_m_s == (1.2, 1.2, 1.2)   # speed type 0 (airspeed) on a boat


def test_every_item_without_meaning_for_track_keeping_is_named(tmp_path):
    route = read_route(DATA / "every-kind-of-item.plan")
    assert route.unused == (
        "mission.items[11] complex item 'survey'", "geoFence.circles: 1 fence circles",
        "rallyPoints: 1 rally points", "mission.items[0] NAV_TAKEOFF (22)",
        "mission.items[3] DO_SET_SERVO (183)", "mission.items[5] NAV_LOITER_TIME (19)",
        "mission.items[8] DO_CHANGE_SPEED (178)", "mission.items[10] DO_JUMP (177)")
    assert route.notes == ("mission.items[1]: hold time 5 s not kept (the boat sails on)",
                           "mission.items[4]: spline waypoint sailed as the end of a straight leg")
    assert [w.acceptance_radius_m for w in route.waypoints] == [None, None, 20.0, None]
    # leg 1: "no change" from nothing; leg 2: 1.0 m/s; leg 3: the climb speed is not a boat's,
    # then -2 goes back to the default
    assert route.leg_speeds_m_s == (None, 1.0, None)
    mission = imported(DATA / "every-kind-of-item.plan", tmp_path, ImportDefaults(speed_m_s=0.5))
    assert mission.route.leg_speeds_m_s == (0.5, 1.0, 0.5)
    assert mission.route.acceptance_radii_m == (30.0, 30.0, 20.0, 30.0)

    done = hil("mission", "import", str(DATA / "every-kind-of-item.plan"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    warnings = done.stderr.strip().splitlines()
    assert warnings[0].startswith(f"hil: warning: {DATA / 'every-kind-of-item.plan'}: 8 item(s) with "
                                  "no meaning for track-keeping, not used: ")
    assert all(item in warnings[0] for item in route.unused)
    assert len(warnings) == 1 + len(route.notes)
    # the mission file itself records them too
    assert all(f"# warning: {line}" in done.stdout for line in warnings_of(route))


def test_a_recorded_gpx_track_is_simplified_to_its_corners(tmp_path):
    """A track logged every 2 m with ±0.5 m of noise along the fixture route, in two segments."""
    frame = LocalFrame(53.596, 19.563)
    rng = np.random.default_rng(3)
    points = []
    for (n0, e0), (n1, e1) in zip(ROUTE_LOCAL_M, ROUTE_LOCAL_M[1:]):
        steps = int(math.hypot(n1 - n0, e1 - e0) / 2.0)
        points += [(n0 + (n1 - n0) * s / steps, e0 + (e1 - e0) * s / steps) for s in range(steps)]
    points.append(ROUTE_LOCAL_M[-1])
    noisy = [(n + rng.uniform(-0.5, 0.5), e + rng.uniform(-0.5, 0.5)) if 0 < i < len(points) - 1 else (n, e)
             for i, (n, e) in enumerate(points)]
    half = len(noisy) // 2
    segments = "".join(
        "<trkseg>" + "".join(f'<trkpt lat="{lat!r}" lon="{lon!r}"><ele>110</ele>'
                             f"<time>2016-06-01T10:{i // 60 % 60:02d}:{i % 60:02d}Z</time></trkpt>"
                             for i, (lat, lon) in enumerate(frame.to_geodetic(n, e) for n, e in part))
        + "</trkseg>" for part in (noisy[:half], noisy[half:]))
    path = tmp_path / "lake.gpx"
    path.write_text(f'<?xml version="1.0"?><gpx version="1.1" creator="a logger" '
                    f'xmlns="{gpx.GPX_11}"><trk><name>Tuesday</name>{segments}</trk></gpx>')
    route = read_route(path)
    assert len(route.waypoints) == len(ROUTE_LOCAL_M)
    assert route.notes == (f"trk[0]: track of {len(noisy)} points simplified to 5 waypoints (within 5 m)",)
    mission = imported(path, tmp_path)
    # each corner becomes a recorded point near it: within a 2 m spacing plus the noise
    np.testing.assert_allclose(mission.route.waypoints_m, ROUTE_LOCAL_M, rtol=0,
                               atol=2.0 + 0.5 * math.sqrt(2))
    # a tighter tolerance than the noise keeps more points
    assert len(read_route(path, ImportDefaults(track_tolerance_m=0.2)).waypoints) > 5


def test_names_from_a_file_cannot_break_out_of_the_mission_file(tmp_path):
    """A GPX point name with a newline and TOML in it stays inside a comment."""
    text = GOOD_GPX.replace("<name>Buoy 1</name>", "<name>Buoy 1\nmax_duration_s = 1.0\n[x]</name>")
    text = text.replace('lat="53.6006722" lon="19.5663228"><name>Buoy 2</name>',
                        'lat="53.5986955" lon="19.5637552"><name>again\n[y]</name>')   # a repeat
    path = tmp_path / "odd.gpx"
    path.write_text(text)
    mission = imported(path, tmp_path)
    assert mission.max_duration_s > 1000 and len(mission.route.waypoints_m) == 4
    assert "\n[x]" not in mission.source_text and "[y]" in mission.source_text   # in a comment


# --- export, to the formats' documentation, and round trips -------------------------------------

def varied_mission(tmp_path: Path):
    """The bundled mission with a radius and a speed of its own on every waypoint and leg."""
    text = bundled_mission_path().read_text()
    text = text.replace("leg_speeds_m_s = [0.8, 0.8, 0.8]", "leg_speeds_m_s = [0.8, 0.65, 0.65]")
    radii = iter(["acceptance_radius_m = 30.0", "acceptance_radius_m = 22.5",
                  "acceptance_radius_m = 35.0", "acceptance_radius_m = 18.0"])
    parts = text.split("acceptance_radius_m = 30.0")
    text = "".join(p + (next(radii) if i < len(parts) - 1 else "") for i, p in enumerate(parts))
    path = tmp_path / "varied.toml"
    path.write_text(text)
    return load_mission(path)


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_import_of_export_is_the_mission(tmp_path, fmt):
    for mission in (load_mission(), varied_mission(tmp_path)):
        exported = tmp_path / f"{mission.name}.{fmt}"
        exported.write_text(FORMATS[fmt].write(route_of_mission(mission),
                                               (mission.origin_lat_deg, mission.origin_lon_deg)))
        back = imported(exported, tmp_path)
        assert back.origin_lat_deg == pytest.approx(mission.origin_lat_deg, abs=1e-12)
        assert back.origin_lon_deg == pytest.approx(mission.origin_lon_deg, abs=1e-12)
        assert_same_route(back, mission)
        assert read_route(exported).unused == ()


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_a_mission_whose_origin_is_off_the_route_keeps_its_waypoints_on_the_earth(tmp_path, fmt):
    """The import puts the origin at the first waypoint, so the local coordinates shift by the
    first waypoint's; every waypoint stays where it was in latitude and longitude."""
    text = bundled_mission_path().read_text().replace("north_m = 0.0\neast_m = 0.0\nacceptance",
                                                      "north_m = 35.0\neast_m = -12.0\nacceptance")
    (tmp_path / "off.toml").write_text(text)
    mission = load_mission(tmp_path / "off.toml")
    exported = tmp_path / f"off.{fmt}"
    exported.write_text(FORMATS[fmt].write(route_of_mission(mission),
                                           (mission.origin_lat_deg, mission.origin_lon_deg)))
    back = imported(exported, tmp_path)
    for (n, e), (n2, e2) in zip(mission.route.waypoints_m, back.route.waypoints_m):
        lat, lon = mission.frame.to_geodetic(n, e)
        lat2, lon2 = back.frame.to_geodetic(n2, e2)
        assert (lat2, lon2) == pytest.approx((lat, lon), abs=1e-10)
    assert back.route.leg_speeds_m_s == mission.route.leg_speeds_m_s


def test_exported_files_have_the_documented_layout(tmp_path):
    mission = varied_mission(tmp_path)
    route = route_of_mission(mission)
    origin = (mission.origin_lat_deg, mission.origin_lon_deg)

    document = json.loads(plan.write(route, origin))
    assert (document["fileType"], document["version"], document["mission"]["version"]) == ("Plan", 1, 2)
    assert document["mission"]["plannedHomePosition"] == [*origin, 0]
    assert (document["mission"]["firmwareType"], document["mission"]["vehicleType"]) == (3, 11)
    items = document["mission"]["items"]
    assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
    assert all(i["type"] == "SimpleItem" and len(i["params"]) == 7 for i in items)
    assert [i["command"] for i in items] == [16, 178, 16, 178, 16, 16]   # a speed item where it changes
    assert [i["params"][1] for i in items] == [30.0, 0.8, 22.5, 0.65, 35.0, 18.0]

    lines = waypoints.write(route, origin).splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [line.split("\t") for line in lines[1:]]
    assert all(len(row) == 12 for row in rows)
    assert [int(row[0]) for row in rows] == list(range(len(rows)))
    assert rows[0][1] == "1" and (float(rows[0][8]), float(rows[0][9])) == origin   # item 0: home

    root = ET.fromstring(gpx.write(route, origin))
    ns = {"g": gpx.GPX_11, "hil": gpx.HIL_NAMESPACE}
    assert root.tag == f"{{{gpx.GPX_11}}}gpx" and root.get("version") == "1.1"
    rtepts = root.findall("g:rte/g:rtept", ns)
    assert len(rtepts) == 4
    assert [child.tag.split("}")[1] for child in rtepts[1]] == ["name", "extensions"]  # xsd order
    assert [float(p.find("g:extensions/hil:acceptance_radius_m", ns).text) for p in rtepts] == \
        [30.0, 22.5, 35.0, 18.0]


def test_pymavlink_reads_our_waypoints_file_and_we_read_its(tmp_path):
    """pymavlink's mavwp (the loader MAVProxy uses) as the peer: it reads what we write, and what it
    writes we import to the same route."""
    from pymavlink import mavwp

    mission = varied_mission(tmp_path)
    ours = tmp_path / "ours.waypoints"
    ours.write_text(waypoints.write(route_of_mission(mission),
                                    (mission.origin_lat_deg, mission.origin_lon_deg)))
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(ours)) == 7
    commands = [loader.wp(i).command for i in range(loader.count())]
    assert commands == [16, 16, 178, 16, 178, 16, 16]
    assert loader.wp(2).param2 == pytest.approx(0.8)
    theirs = tmp_path / "theirs.waypoints"
    loader.save(str(theirs))
    back = imported(theirs, tmp_path)
    # pymavlink writes positions with 6 decimals: 1e-6 deg is 0.11 m of latitude, 0.07 m of longitude
    np.testing.assert_allclose(back.route.waypoints_m, mission.route.waypoints_m, rtol=0, atol=0.11)
    np.testing.assert_allclose(back.route.leg_speeds_m_s, mission.route.leg_speeds_m_s, rtol=1e-6)
    np.testing.assert_allclose(back.route.acceptance_radii_m, mission.route.acceptance_radii_m, rtol=1e-6)


def test_cli_export_then_import_through_files(tmp_path):
    mission_path = bundled_mission_path()
    for fmt in FORMATS:
        out = tmp_path / f"route.{fmt}"
        assert main(["mission", "export", str(mission_path), "--format", fmt, "--output", str(out)]) == 0
        toml_path = tmp_path / f"back-{fmt}.toml"
        assert main(["mission", "import", str(out), "--output", str(toml_path)]) == 0
        assert_same_route(load_mission(toml_path), load_mission(mission_path))


# --- bad files: one line naming what and where, status 2 ----------------------------------------

GOOD_PLAN = (DATA / "silm-route.plan").read_text()
GOOD_WPL = (DATA / "silm-route.waypoints").read_text()
GOOD_GPX = (DATA / "silm-route.gpx").read_text()
BOMB = ('<?xml version="1.0"?><!DOCTYPE gpx [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;">]>'
        f'<gpx version="1.1" xmlns="{gpx.GPX_11}"><rte><name>&b;</name></rte></gpx>')


def _plan_with(change) -> str:
    document = json.loads(GOOD_PLAN)
    change(document)
    return json.dumps(document)


BAD_FILES = [
    ("a.plan", GOOD_PLAN[:-20], "not valid JSON (line"),
    ("a.plan", _plan_with(lambda d: d.update(fileType="Mission")), "fileType: must be \"Plan\""),
    ("a.plan", _plan_with(lambda d: d["mission"].update(version=1)), "mission.version: mission version 1"),
    ("a.plan", _plan_with(lambda d: d["mission"]["items"][2].update(params=[0, 25, 0, None, 53.6, 19.5])),
     "mission.items[2].params: must be a list of 7"),
    ("a.plan", _plan_with(lambda d: d["mission"]["items"][2].update(frame=1)),
     "mission.items[2]: waypoint in MAV_FRAME_LOCAL_NED"),
    ("a.plan", _plan_with(lambda d: d["mission"]["items"][2]["params"].__setitem__(4, 95.0)),
     "mission.items[2]: waypoint position (95.0"),
    ("a.plan", _plan_with(lambda d: d["mission"]["items"][2]["params"].__setitem__(1, "wide")),
     "mission.items[2].params[1]: must be a number or null"),
    ("a.plan", _plan_with(lambda d: [i["params"].__setitem__(slice(4, 6), [53.596, 19.563])
                                     for i in d["mission"]["items"] if i["command"] == 16]),
     "a route needs at least 2 waypoints, found 1"),      # all at one place: merged into one
    ("a.plan", _plan_with(lambda d: d["mission"].update(items=d["mission"]["items"][:2])),
     "a route needs at least 2 waypoints, found 1"),
    ("a.plan", _plan_with(lambda d: d["mission"]["items"][0]["params"].__setitem__(1, -3)),
     "mission.items[0]: CHANGE_SPEED speed (param2) must be >= 0"),
    ("a.waypoints", GOOD_WPL.replace("QGC WPL 110", "QGC WPL 100"), "line 1: must be 'QGC WPL 110'"),
    ("a.waypoints", GOOD_WPL.replace("\t2.000000\t1\n", "\t1\n", 1), "line 4: must have 12 fields"),
    ("a.waypoints", GOOD_WPL.replace("3\t0\t3\t16", "4\t0\t3\t16"), "line 5: item index must be 3"),
    ("a.waypoints", GOOD_WPL.replace("53.5986955", "53.59x"), "line 5: params 1-7 must be numbers"),
    ("a.waypoints", GOOD_WPL.replace("53.5986955\t19.5637552", "0\t0"), "waypoint at (0, 0)"),
    ("a.gpx", GOOD_GPX[:-30], "not well-formed XML"),
    ("a.gpx", GOOD_GPX.replace("GPX/1/1\"", "GPX/9/9\""), "gpx: root element must be <gpx>"),
    ("a.gpx", GOOD_GPX.replace('lat="53.5986955"', 'lat="north"'),
     "rte[0].rtept[1]: lat/lon must be numbers"),
    ("a.gpx", GOOD_GPX.replace('lat="53.5986955"', 'lat="91"'), "rte[0].rtept[1]: lat 91.0 must be in"),
    ("a.gpx", GOOD_GPX.replace(' lon="19.5637552"', ""), "rte[0].rtept[1]: attribute lon is required"),
    ("a.gpx", GOOD_GPX.split("<rte>")[0] + "</gpx>", "gpx: no <rte> with at least 2 <rtept>"),
    ("a.gpx", GOOD_GPX.replace("<name>Buoy 1</name>", "<extensions><hil:acceptance_radius_m xmlns:hil="
                                f'"{gpx.HIL_NAMESPACE}">0</hil:acceptance_radius_m></extensions>'),
     "rte[0].rtept[1].extensions.acceptance_radius_m: must be > 0"),
    ("a.gpx", BOMB, "refused: EntitiesForbidden"),
    ("a.kml", "<kml/>", "a.kml: gpx: root element must be <gpx>"),
    ("a.csv", "name,lat,lon\n", "a.csv: not a .plan (JSON), QGC WPL .waypoints or GPX file"),
    ("noext", "name,lat,lon\n", "noext: not a .plan (JSON)"),
]


@pytest.mark.parametrize("name, text, fragment", BAD_FILES, ids=[f"{n}:{f[:30]}" for n, _, f in BAD_FILES])
def test_bad_files_get_one_line_and_status_2(tmp_path, capsys, name, text, fragment):
    path = tmp_path / name
    path.write_text(text)
    assert main(["mission", "import", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"hil: error: {path}") and fragment in err, err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("args, fragment", [
    (["mission", "import", "nowhere.plan"], "nowhere.plan: no such file"),
    (["mission", "import", str(DATA / "silm-route.plan"), "--speed", "-1"], "--speed"),
    (["mission", "export", str(bundled_mission_path()), "--format", "kml"], "--format"),
    (["mission", "export", "nowhere.toml", "--format", "gpx"], "nowhere.toml: no such file"),
    (["mission", "export", str(bundled_mission_path()), "--format", "gpx", "--output", "/nonexistent/x.gpx"],
     "/nonexistent/x.gpx: cannot be written"),
])
def test_bad_options_get_one_line_and_status_2(capsys, args, fragment):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert fragment in err and len(err.strip().splitlines()) == 1


# --- done when: a route drawn in QGroundControl's .plan format sails in `hil sim` ---------------

def test_a_qgroundcontrol_plan_over_lake_silm_sails_every_leg_in_hil_sim(tmp_path):
    mission_path = tmp_path / "silm-route.toml"
    done = hil("mission", "import", str(DATA / "silm-route.plan"), "--output", str(mission_path),
               cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "NAV_RETURN_TO_LAUNCH (20)" in done.stderr          # named, not silently dropped
    sail = hil("sim", str(mission_path), "--json", "--no-plots", cwd=tmp_path)
    assert sail.returncode == 0, sail.stderr
    summary = json.loads(sail.stdout)
    assert summary["mission"] == "silm-route"
    assert summary["legs_total"] == 4 and summary["legs_completed"] == 4 and summary["finished"]
    assert summary["indices"]["e_yE"] < 10.0      # on track, not merely arrived (Table 7 size: ~4-6 m)
    metadata = read_metadata(Path(tmp_path, summary["log"]))
    assert metadata["mission"]["toml"] == mission_path.read_text()
    # what was sailed is what was planned: the log's mission has the plan's legs and speeds
    sailed = load_mission(mission_path)
    assert dataclasses.astuple(sailed.route)[2] == (0.8, 0.8, 0.7, 0.7)
