"""Devices files and the stand-in devices: strict reading, mirroring a devices file, the serial byte
budget, and `hil devices` as a subprocess serving real ptys, UDP and a MAVLink vehicle."""
from __future__ import annotations

import dataclasses
import json
import select
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from drivers.calibration import ActuatorCalibration, PwmChannel
from drivers.endpoint import parse_endpoint
from drivers.mavlink_link import MavlinkActuatorLink
from drivers.nmea import NmeaDecoder
from drivers.transport import LineReader
from hil.base.samples import PositionFix
from hil.config.devices import devices_toml, load_devices
from hil.config.mission import bundled_mission_path, load_mission
from hil.config.strict_toml import ConfigError
from hil.run.standins import (
    BITS_PER_BYTE_8N1,
    StandinDevices,
    check_budgets,
    default_plan,
    measured_bytes_per_second,
    mirror_mavlink_url,
    mirror_nmea,
    plan_from_devices,
)
from support import free_port, wait_until

EXAMPLE = Path(__file__).resolve().parents[1] / "hil" / "config" / "missions" / "boat.devices.example.toml"
GOOD = """
[dgps]
endpoint = "/dev/ttyUSB0?baud=38400"
[gyro]
endpoint = "udp://:10110"
[actuators]
endpoint = "udpout:127.0.0.1:14550"
"""


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --- reading devices files ------------------------------------------------------------------------

def test_example_devices_file_reads_as_documented():
    devices = load_devices(EXAMPLE)
    assert devices.dgps.endpoint.kind == "serial" and devices.dgps.endpoint.baud == 38400
    assert devices.gyro.endpoint.kind == "udp" and devices.gyro.endpoint.port == 10110
    assert devices.actuators.endpoint.startswith("/dev/serial/by-id/")
    assert devices.actuators.link_timeout_s == 2.0 and devices.actuators.target_system is None
    rover = ActuatorCalibration(rudder=PwmChannel(1, dead_zone_us=30),
                                throttle=PwmChannel(3, dead_zone_us=30),
                                rudder_output=PwmChannel(1), throttle_output=PwmChannel(3))
    assert devices.actuators.calibration == rover     # the example spells Rover's defaults
    assert devices.actuators.vehicle == "ardupilot-rover" and devices.actuators.check_parameters
    assert devices.gyro.endpoint.host == "127.0.0.1"  # loopback, not all interfaces
    assert devices.gyro.allowed_senders == ("127.0.0.1",)
    assert devices.loop.realtime_priority == 10
    assert "[actuators.calibration]" in devices.source_text


def test_defaults_and_a_written_devices_file_round_trip(tmp_path):
    devices = load_devices(write(tmp_path / "d.toml", GOOD))
    assert devices.dgps.protocol == "nmea0183" and devices.actuators.protocol == "mavlink2"
    # ardupilot-rover by default: Rover's RCn_DZ of 30 us on the command channels
    assert devices.actuators.calibration == ActuatorCalibration(
        rudder=PwmChannel(1, dead_zone_us=30), throttle=PwmChannel(3, dead_zone_us=30))
    again = load_devices(write(tmp_path / "w.toml", devices_toml(
        "/dev/ttyUSB0?baud=38400", "udp://:10110", "udpout:127.0.0.1:14550", realtime_priority=0)))
    assert (again.dgps, again.gyro, again.actuators) == (devices.dgps, devices.gyro,
                                                         devices.actuators)
    assert again.loop.realtime_priority == 0


@pytest.mark.parametrize("change, field, reason", [
    (("[gyro]", "baud = 38400\n[gyro]"), "dgps.baud", "unknown field"),
    (('endpoint = "/dev/ttyUSB0?baud=38400"', 'endpoint = "/dev/ttyUSB0?bauds=38400"'),
     "dgps.endpoint", "unknown option 'bauds'"),
    (('endpoint = "udp://:10110"', 'endpoint = "udpout://127.0.0.1:10110"'), "gyro.endpoint",
     "sends; the gateway listens"),
    (('endpoint = "udp://:10110"', 'endpoint = "udp://:10110"\nprotocol = "nmea2000"'),
     "gyro.protocol", "must be one of nmea0183"),
    (('endpoint = "udpout:127.0.0.1:14550"', 'endpoint = "udp://127.0.0.1:14550"'),
     "actuators.endpoint", "expected udpin:/udpout:/tcp:/tcpin:HOST:PORT"),
    (('"udpout:127.0.0.1:14550"', '"udpout:127.0.0.1:14550"\nlink_timeout_s = 0.5'),
     "actuators.link_timeout_s", "must be > 1.0"),
    (('"udpout:127.0.0.1:14550"', '"udpout:127.0.0.1:14550"\ntarget_system = 300'),
     "actuators.target_system", "1..255"),
    (('"udpout:127.0.0.1:14550"', '"udpout:127.0.0.1:14550"\n[actuators.calibration]\n'
                                  'method = "pwm"'), "actuators.calibration.method", "must be one of"),
    (('"udpout:127.0.0.1:14550"', '"udpout:127.0.0.1:14550"\n[actuators.calibration]\n'
                                  'rudder = { channel = 0 }'),
     "actuators.calibration.rudder", "channels are 1-based"),
    (('"udpout:127.0.0.1:14550"', '"udpout:127.0.0.1:14550"\n[actuators.calibration]\n'
                                  'throttle = { channel = 1 }'),
     "actuators.calibration", "rudder and throttle share channel 1"),
    (('"udpout:127.0.0.1:14550"', '"udpout:127.0.0.1:14550"\n[actuators.calibration]\n'
                                  'rudder = { channel = 1, trim_us = 2000 }'),
     "actuators.calibration.rudder", "trim 2000"),
    (('"udpout:127.0.0.1:14550"', '"udpout:127.0.0.1:14550"\n[actuators.calibration]\n'
                                  'rudder = { channel = 1, reversed = "yes" }'),
     "actuators.calibration.rudder.reversed", "must be true or false"),
    (("[actuators]", "[loop]\nrealtime_priority = 200\n[actuators]"), "loop.realtime_priority",
     "1..99"),
    (("[gyro]", "[compass]\nendpoint = \"x\"\n[gyro]"), "compass", "unknown field"),
])
def test_bad_devices_files_name_file_field_and_reason(tmp_path, change, field, reason):
    old, new = change
    assert old in GOOD
    path = write(tmp_path / "bad.toml", GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError) as caught:
        load_devices(path)
    assert caught.value.field == field, str(caught.value)
    assert reason in caught.value.reason
    assert str(caught.value).startswith(f"{path}: {field}: ") and "\n" not in str(caught.value)


def test_missing_device_and_broken_toml_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"gyro.endpoint: is required"):
        load_devices(write(tmp_path / "a.toml", GOOD.replace('[gyro]\nendpoint = "udp://:10110"', "")))
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_devices(write(tmp_path / "b.toml", "[dgps\n"))
    with pytest.raises(ConfigError, match="no such file"):
        load_devices(tmp_path / "none.toml")


# --- mirroring and the byte budget ---------------------------------------------------------------

def test_stand_ins_mirror_what_the_gateway_opens(tmp_path):
    pty = mirror_nmea(parse_endpoint(f"{tmp_path}/gps?baud=9600"), "dgps")
    assert (pty.kind, pty.link, pty.baud) == ("pty", f"{tmp_path}/gps", 9600)
    udp = mirror_nmea(parse_endpoint("udp://:10110"), "gyro")
    assert (udp.kind, udp.endpoint, udp.baud) == ("udpout", "udpout://127.0.0.1:10110", None)
    assert mirror_mavlink_url("udpout:127.0.0.1:14550") == "udpin:127.0.0.1:14550"
    assert mirror_mavlink_url("udpin:0.0.0.0:14550") == "udpout:127.0.0.1:14550"
    assert mirror_mavlink_url("tcp:127.0.0.1:5760") == "tcpin:127.0.0.1:5760"
    with pytest.raises(ValueError, match="serial line is not supported"):
        mirror_mavlink_url("/dev/ttyACM0?baud=115200")
    real = write(tmp_path / "ttyUSB9", "a real device, say")
    with pytest.raises(ConfigError, match="exists and is not a symlink"):
        mirror_nmea(parse_endpoint(f"{real}?baud=4800"), "dgps")
    with pytest.raises(ConfigError, match="cannot serve socket://"):
        mirror_nmea(parse_endpoint("socket://10.0.0.5:4001"), "dgps")
    devices = load_devices(write(tmp_path / "d.toml", GOOD))
    only_gyro = plan_from_devices(devices, only=("gyro",))
    assert [s.name for s in only_gyro.nmea] == ["gyro"] and only_gyro.vehicle_url is None
    with pytest.raises(ValueError, match="unknown device 'rudder'"):
        default_plan(only=("rudder",))


def test_byte_budget_scales_with_the_rate_and_refuses_a_line_too_slow(tmp_path):
    mission = load_mission()
    rates = measured_bytes_per_second(mission)
    # GGA (~81 bytes) + RMC (~72) + GST (~57) per fix at 2 Hz; THS at 10 Hz, HDT at 1 Hz, ROT at 5 Hz
    assert 350 < rates["dgps"] < 480 and 250 < rates["gyro"] < 400
    faster = dataclasses.replace(mission, sim=dataclasses.replace(
        mission.sim, dgps=dataclasses.replace(mission.sim.dgps, rate_hz=5.0)))
    assert measured_bytes_per_second(faster)["dgps"] == pytest.approx(2.5 * rates["dgps"], rel=0.03)
    devices = load_devices(write(tmp_path / "d.toml", GOOD.replace("?baud=38400", "?baud=4800")))
    fits = check_budgets(mission, plan_from_devices(devices))
    assert fits["dgps"].fits and fits["dgps"].budget_bytes_per_s == 4800 / BITS_PER_BYTE_8N1
    assert fits["gyro"].budget_bytes_per_s is None   # UDP: no serial line to fill
    with pytest.raises(ConfigError) as caught:
        check_budgets(faster, plan_from_devices(devices))
    assert caught.value.field == "dgps.endpoint"
    assert "4800 baud carries 480" in caught.value.reason


def test_hil_devices_refuses_a_stream_over_budget_in_one_line(tmp_path):
    text = bundled_mission_path().read_text() + "\n[sim.dgps]\nrate_hz = 5.0\n"
    mission = write(tmp_path / "fast.toml", text)
    devices = write(tmp_path / "d.toml", GOOD.replace("/dev/ttyUSB0?baud=38400",
                                                      f"{tmp_path}/gps?baud=4800"))
    done = subprocess.run([sys.executable, "-m", "hil.cli", "devices", str(mission), "--devices",
                           str(devices), "--duration", "1"], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{devices}: dgps.endpoint: the dgps stream needs" in lines[0]
    assert not (tmp_path / "gps").exists()


# --- the stand-ins running ----------------------------------------------------------------------

@pytest.mark.realtime
def test_hil_devices_serves_nmea_on_a_pty_and_udp_and_a_mavlink_vehicle(tmp_path):
    """`hil devices` as a user runs it: the DGPS on a pty behind a symlink, the gyro as UDP
    datagrams, the vehicle on UDP; read with the gateway's own drivers; then SIGTERM."""
    gyro_port, vehicle_port = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    devices = write(tmp_path / "d.toml", devices_toml(
        f"{tmp_path}/dgps?baud=38400", f"udp://127.0.0.1:{gyro_port}",
        f"udpout:127.0.0.1:{vehicle_port}"))
    process = subprocess.Popen([sys.executable, "-m", "hil.cli", "devices", "--devices",
                                str(devices), "--json", "--duration", "60"], cwd=tmp_path,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[tuple[str, float, bytes]] = []
    lock = threading.Lock()

    def sink(source):
        def on_line(t_s, line):
            with lock:
                lines.append((source, t_s, line))
        return on_line

    readers, link = [], None
    try:
        readable, _, _ = select.select([process.stdout], [], [], 30.0)
        assert readable, "no ready line"
        ready = json.loads(process.stdout.readline())
        assert ready["ready"] and ready["served"]["dgps"]["link"] == f"{tmp_path}/dgps"
        assert ready["served"]["dgps"]["path"].startswith("/dev/pts/")
        assert ready["served"]["gyro"]["endpoint"] == f"udpout://127.0.0.1:{gyro_port}"
        assert ready["served"]["actuators"]["endpoint"] == f"udpin:127.0.0.1:{vehicle_port}"
        readers = [LineReader(f"{tmp_path}/dgps?baud=38400", "dgps", sink("dgps"), lambda *a: None),
                   LineReader(f"udp://127.0.0.1:{gyro_port}", "gyro", sink("gyro"), lambda *a: None)]
        for reader in readers:
            reader.start()
        link = MavlinkActuatorLink(f"udpout:127.0.0.1:{vehicle_port}", ActuatorCalibration(),
                                   lambda *a: None, lambda *a: None).start()

        def enough():
            link.send_command(10.0, 318.0)
            with lock:
                return (sum(s == "dgps" and line[3:6] == b"GGA" for s, _, line in lines) >= 5
                        and sum(s == "gyro" for s, _, _ in lines) >= 20)
        wait_until(lambda: enough() and link.link_up and link.latest_state() is not None,
                   "five fixes, twenty gyro sentences and the vehicle's feedback", 30.0)
        assert link.latest_state().propeller > 0.0   # the stand-in's propeller spins
    finally:
        if link is not None:
            link.stop()
        for reader in readers:
            reader.stop()
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=30.0)
    assert process.returncode == 0, err
    decoder = NmeaDecoder()
    with lock:
        decoded = [(s, decoder.decode(line, t)) for s, t, line in lines]
    assert all(d.error is None for _, d in decoded), [d for _, d in decoded if d.error][:3]
    fixes = [d.sample for s, d in decoded if isinstance(d.sample, PositionFix)]
    # the receiver's own clock: one fix every 0.5 s exactly (2 Hz), whatever the arrival jitter
    steps = {round(b.utc_s - a.utc_s, 2) for a, b in zip(fixes, fixes[1:])}
    assert steps == {0.5}
    summary = json.loads(out.strip().splitlines()[-1])["summary"]
    assert summary["commands"] > 0 and summary["vehicle"]["heartbeats_in"] >= 1
    assert summary["streams"]["dgps"]["dropped_bytes"] == 0
    assert not (tmp_path / "dgps").exists()   # the symlink goes with the device


@pytest.mark.realtime
def test_measured_budget_matches_what_the_stand_ins_write(tmp_path):
    """The budget estimate is the stream itself: in-process stand-ins writing to a UDP port nobody
    reads and a pty for 4 s write bytes at the estimated rate (pty counts are exact bytes)."""
    mission = load_mission()
    plan = plan_from_devices(load_devices(write(tmp_path / "d.toml", devices_toml(
        f"{tmp_path}/dgps?baud=38400", f"udp://127.0.0.1:{free_port(socket.SOCK_DGRAM)}",
        f"udpout:127.0.0.1:{free_port(socket.SOCK_DGRAM)}"))), only=("dgps", "gyro"))
    standins = StandinDevices(mission, plan)
    standins.start()
    standins.run(duration_s=4.0, manage_gc=False)
    summary = standins.close()
    for name in ("dgps", "gyro"):
        stream = summary["streams"][name]
        assert stream["written_bytes"] + stream["dropped_bytes"] == pytest.approx(
            standins.budgets[name].bytes_per_s * summary["plant_seconds"], rel=0.2)


def test_port_roles_default_and_configured(tmp_path):
    """Issue 9: which sentence types each NMEA port provides (devices file 'sentences')."""
    path = tmp_path / "d.toml"
    path.write_text(GOOD)
    assert load_devices(path).roles == {"dgps": ("GGA", "RMC", "GST"), "gyro": ("HDT", "THS", "ROT")}
    compass = GOOD.replace('[gyro]\nendpoint = "udp://:10110"',
                           '[gyro]\nendpoint = "udp://:10110"\nsentences = ["GGA", "THS"]').replace(
        '[dgps]\nendpoint = "/dev/ttyUSB0?baud=38400"',
        '[dgps]\nendpoint = "/dev/ttyUSB0?baud=38400"\nsentences = ["GST"]')
    path.write_text(compass)
    assert load_devices(path).roles == {"dgps": ("GST",), "gyro": ("GGA", "THS")}
    assert load_devices(EXAMPLE).roles == {"dgps": ("GGA", "RMC", "GST"),
                                           "gyro": ("HDT", "THS", "ROT")}


@pytest.mark.parametrize("dgps, gyro, fragment", [
    ('["GGA", "VTG"]', None, "dgps.sentences: 'VTG' is not a sentence type the gateway uses"),
    ('["GPGGA"]', None, "no talker ID"),
    ('"GGA"', None, "must be an array"),
    ('["GGA", "GGA"]', None, "lists a type twice"),
    (None, '["HDT", "GGA"]', "gyro.sentences: GGA is also a dgps sentence"),
])
def test_bad_port_roles_named(tmp_path, dgps, gyro, fragment):
    text = GOOD
    if dgps:
        text = text.replace('endpoint = "/dev/ttyUSB0?baud=38400"',
                            f'endpoint = "/dev/ttyUSB0?baud=38400"\nsentences = {dgps}')
    if gyro:
        text = text.replace('endpoint = "udp://:10110"', f'endpoint = "udp://:10110"\nsentences = {gyro}')
    path = tmp_path / "d.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=fragment.replace(".", r"\.").replace("(", r"\(")):
        load_devices(path)
