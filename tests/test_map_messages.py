"""The viewers' frame and messages: ENU conversion (hil/base/frames.py), foxglove.LocationFix and
FrameTransform bodies, the route as GeoJSON, and MAVLink schemas generated from the dialect; each
body validated against the published schema it claims."""
from __future__ import annotations

import json
import math

import jsonschema
import numpy as np
import pytest

from drivers.mavlink_schema import _BY_NAME, message_body, message_schema
from hil.base.frames import enu_covariance, enu_position, enu_quaternion, enu_yaw_rad
from hil.base.samples import PositionFix, PositionSigma
from hil.config.mission import load_mission
from hil.core.map_messages import ellipsoidal_altitude_m, estimate_fix, frame_transform, location_fix
from hil.core.route_map import route_geojson
from hil.log.contract import FRAME_TRANSFORM, GEOJSON, LOCATION_FIX, foxglove_time
from hil.log.mcaplog import read_messages
from log_conformance import multi_typed_fields


def rotate(q: tuple[float, float, float, float], v: tuple[float, float, float]) -> np.ndarray:
    """v rotated by the unit quaternion q = (x, y, z, w): q v q*."""
    x, y, z, w = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return r @ np.asarray(v)


@pytest.mark.parametrize("psi_deg, forward_enu", [
    (0.0, (0.0, 1.0)),      # heading north: bow along map +y (north)
    (90.0, (1.0, 0.0)),     # east: map +x
    (180.0, (0.0, -1.0)),   # south
    (-90.0, (-1.0, 0.0)),   # west
    (30.0, (0.5, math.sqrt(3) / 2)),
])
def test_body_axes_in_the_enu_map_frame(psi_deg, forward_enu):
    q = enu_quaternion(psi_deg)
    assert math.isclose(sum(c * c for c in q), 1.0)
    forward = rotate(q, (1.0, 0.0, 0.0))
    assert forward == pytest.approx([*forward_enu, 0.0], abs=1e-12)
    # base_link y is to port: 90° counter-clockwise from the bow seen from above; z stays up
    port = rotate(q, (0.0, 1.0, 0.0))
    assert port == pytest.approx([-forward_enu[1], forward_enu[0], 0.0], abs=1e-12)
    assert rotate(q, (0.0, 0.0, 1.0)) == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)


def test_position_yaw_and_covariance_orders():
    assert enu_position(north_m=3.0, east_m=-4.0) == (-4.0, 3.0, 0.0)
    assert enu_yaw_rad(0.0) == pytest.approx(math.pi / 2)
    assert enu_yaw_rad(-135.0) == pytest.approx(-3 * math.pi / 4)  # 225° ccw from east, wrapped
    covariance = enu_covariance(sigma_north_m=2.0, sigma_east_m=3.0, sigma_up_m=5.0)
    assert covariance[0] == 9.0 and covariance[4] == 4.0 and covariance[8] == 25.0
    assert sum(covariance) == 38.0


def test_location_fix_is_enu_with_ellipsoidal_altitude():
    fix = PositionFix(t_s=1.0, lat_deg=53.6, lon_deg=19.56, quality=2, num_satellites=9, hdop=0.8,
                      utc_s=36000.0, altitude_msl_m=100.3, geoid_separation_m=29.1)
    sigma = PositionSigma(t_s=1.0, sigma_lat_m=0.4, sigma_lon_m=0.7, utc_s=36000.0, sigma_alt_m=1.5)
    body = {"timestamp": foxglove_time(1_464_775_200_000_000_000), **location_fix(fix, sigma)}
    jsonschema.validate(body, LOCATION_FIX)
    assert body["altitude"] == pytest.approx(129.4)
    assert body["position_covariance"][0] == pytest.approx(0.49)  # east = σlon²
    assert body["position_covariance"][4] == pytest.approx(0.16)  # north = σlat²
    assert body["position_covariance"][8] == pytest.approx(2.25)  # up = σalt²
    assert body["position_covariance_type"] == 2
    no_sigma = location_fix(fix, None)
    assert no_sigma["position_covariance_type"] == 0 and not any(no_sigma["position_covariance"])
    # GGA without a geoid separation gives the height above MSL; without an altitude, 0
    assert ellipsoidal_altitude_m(PositionFix(1.0, 53.6, 19.56, 2, 9, 0.8, 0.0, 100.3)) == 100.3
    assert ellipsoidal_altitude_m(PositionFix(1.0, 53.6, 19.56, 2, 9, 0.8, 0.0)) == 0.0


def test_estimate_fix_and_pose_validate():
    stamp = {"timestamp": foxglove_time(5)}
    fix = {**stamp, **estimate_fix(53.6, 19.56, 129.4, psi_deg=-90.0)}
    jsonschema.validate(fix, LOCATION_FIX)
    assert fix["heading"] == pytest.approx(3 * math.pi / 2)  # rad clockwise from north, [0, 2π)
    pose = {**stamp, **frame_transform("base_link", north_m=10.0, east_m=20.0, psi_deg=90.0)}
    jsonschema.validate(pose, FRAME_TRANSFORM)
    assert pose["translation"] == {"x": 20.0, "y": 10.0, "z": 0.0}
    assert pose["parent_frame_id"] == "map" and pose["child_frame_id"] == "base_link"


def test_route_geojson_draws_legs_circles_and_names():
    mission = load_mission()
    route, frame = mission.route, mission.frame
    message = {"geojson": route_geojson(route, frame, active_leg=1)}
    jsonschema.validate(message, GEOJSON)
    features = json.loads(message["geojson"])["features"]
    legs = [f for f in features if f["properties"]["kind"] == "leg"]
    circles = [f for f in features if f["properties"]["kind"] == "acceptance"]
    points = [f for f in features if f["properties"]["kind"] == "waypoint"]
    assert len(legs) == route.legs_total and len(points) == route.legs_total + 1
    assert len(circles) == route.legs_total  # the first waypoint's circle is never tested (eq. 5)
    assert [leg["properties"]["speed_set_m_s"] for leg in legs] == list(route.leg_speeds_m_s)
    assert [leg["properties"]["active"] for leg in legs] == [k == 1 for k in range(route.legs_total)]
    assert [p["properties"]["name"] for p in points] == [f"WP{k}" for k in range(len(points))]
    # coordinates are [lon, lat] and land back on the waypoints; each circle has radius R_k
    for leg, k in zip(legs, range(route.legs_total)):
        (lon0, lat0), (lon1, lat1) = leg["geometry"]["coordinates"]
        assert frame.to_local(lat0, lon0) == pytest.approx(route.waypoints_m[k], abs=1e-6)
        assert frame.to_local(lat1, lon1) == pytest.approx(route.waypoints_m[k + 1], abs=1e-6)
    for circle, k in zip(circles, range(1, route.legs_total + 1)):
        ring = circle["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1]
        centre = np.array(route.waypoints_m[k])
        radii = [np.hypot(*(np.array(frame.to_local(lat, lon)) - centre)) for lon, lat in ring]
        assert radii == pytest.approx([route.acceptance_radii_m[k]] * len(ring), rel=1e-6)
        # RFC 7946: the exterior ring counter-clockwise (positive shoelace area in lon/lat)
        xy = np.array(ring)
        area = 0.5 * np.sum(xy[:-1, 0] * xy[1:, 1] - xy[1:, 0] * xy[:-1, 1])
        assert area > 0


def test_route_is_written_at_start_and_on_every_leg_change(default_runs):
    routes = [(t, json.loads(m["geojson"])) for _, t, m in read_messages(default_runs["lqg"], ["/route"])]
    active = [[f["properties"]["leg"] for f in r["features"]
               if f["properties"]["kind"] == "leg" and f["properties"]["active"]] for _, r in routes]
    # at the start none, then each leg, then none when the last waypoint is reached
    assert active == [[], [0], [1], [2], []]
    assert [t for t, _ in routes] == sorted(t for t, _ in routes)


def test_every_mavlink_type_has_a_valid_one_type_schema():
    for name in _BY_NAME:
        schema = message_schema(name)
        jsonschema.Draft202012Validator.check_schema(schema)
        assert not multi_typed_fields(schema), name


def test_mavlink_bodies_validate_against_their_schema():
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    mav = mavlink2.MAVLink(None)
    command = mavlink2.MAVLink_command_long_message(1, 1, 187, 0, float("nan"), 0.25, float("nan"),
                                                    float("nan"), float("nan"), float("nan"), 1.0)
    decoded = mav.decode(bytearray(command.pack(mav)))
    body = message_body(decoded.to_dict())
    assert "param1" not in body and body["param2"] == 0.25  # NaN (no value) is left out: not JSON
    jsonschema.validate(body, message_schema("COMMAND_LONG"))
    json.dumps(body, allow_nan=False)
    servo = mavlink2.MAVLink_servo_output_raw_message(123, 0, *([1500] * 8), *([0] * 8))
    body = message_body(mav.decode(bytearray(servo.pack(mav))).to_dict())
    jsonschema.validate(body, message_schema("SERVO_OUTPUT_RAW"))
    assert body["servo1_raw"] == 1500
    status = mavlink2.MAVLink_statustext_message(4, b"rudder jammed", 0, 0)
    jsonschema.validate(message_body(mav.decode(bytearray(status.pack(mav))).to_dict()),
                        message_schema("STATUSTEXT"))
    rtcm = mavlink2.MAVLink_gps_rtcm_data_message(0, 3, bytes(range(3)) + bytes(177))
    body = message_body({**mav.decode(bytearray(rtcm.pack(mav))).to_dict()})
    jsonschema.validate(body, message_schema("GPS_RTCM_DATA"))
    unknown = message_body({"mavpackettype": "UNKNOWN_999", "data": b"\x01\xff"})
    assert unknown == {"mavpackettype": "UNKNOWN_999", "data": "01ff"}
    jsonschema.validate(unknown, message_schema("UNKNOWN_999"))
    with pytest.raises(jsonschema.ValidationError):  # the schema is strict enough to fail
        jsonschema.validate({"mavpackettype": "SERVO_OUTPUT_RAW", "servo1_raw": 70000},
                            message_schema("SERVO_OUTPUT_RAW"))


def test_frame_transform_gives_the_frames_conversion_bit_for_bit():
    # frame_transform writes enu_position and enu_quaternion out: the same floats (and signs of zero)
    for psi_deg in [-180.0, -179.99, -90.0, -0.0, 0.0, 1e-12, 45.0, 89.999, 90.0, 180.0, 270.0,
                    359.99, 360.0, 725.5, -3.0e-9, 123.456789, -91.0]:
        body = frame_transform("base_link", 12.5, -3.25, psi_deg)
        x, y, z = enu_position(12.5, -3.25)
        assert body["translation"] == {"x": x, "y": y, "z": z}
        rotation = list(body["rotation"].values())
        expected = list(enu_quaternion(psi_deg))
        assert rotation == expected
        assert [math.copysign(1.0, v) for v in rotation] == [math.copysign(1.0, v) for v in expected]
