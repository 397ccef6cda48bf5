"""Issue 22 part 1: ``hil preflight DEVICES [MISSION]`` and the same checks before ``hil run``.

Against ``hil devices`` stand-ins (a subprocess serving the DGPS and the gyro on ptys behind
symlinks and a MAVLink vehicle on UDP, as a user runs them): every line ok; with one device
missing (a pty path that does not exist, a vehicle port nobody serves) a blocker naming it, exit
status 4, and ``hil run`` refuses to start (no log written). The judging itself is also checked
on lines made here (a fix of the wrong quality, outside the operating area, a slow clock).
"""
from __future__ import annotations

import json
import select
import signal
import socket
import subprocess
import sys
import time
from functools import reduce
from pathlib import Path

import pytest

from hil.config.devices import devices_toml, load_devices
from hil.config.mission import load_mission
from hil.run.preflight import BLOCKER, LISTEN_S, OK, WARNING, Heard, judge
from support import free_port

pytestmark = pytest.mark.realtime

EXIT_PREFLIGHT_BLOCKED = 4


def hil(*args: str, cwd: Path, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout_s)


@pytest.fixture(scope="module")
def standins(tmp_path_factory):
    """`hil devices` serving dgps and gyro ptys (symlinks in a temporary directory) and a vehicle
    on UDP; yields (directory, vehicle port); SIGTERM at the end."""
    where = tmp_path_factory.mktemp("standins")
    vehicle_port = free_port(socket.SOCK_DGRAM)
    served = where / "served.toml"
    served.write_text(devices_toml(f"{where}/dgps?baud=38400", f"{where}/gyro?baud=38400",
                                   f"udpout:127.0.0.1:{vehicle_port}"))
    process = subprocess.Popen([sys.executable, "-m", "hil.cli", "devices", "--devices", str(served),
                                "--json", "--duration", "600"], cwd=where, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        readable, _, _ = select.select([process.stdout], [], [], 60.0)
        assert readable, "the stand-ins gave no ready line"
        assert json.loads(process.stdout.readline())["ready"]
        yield where, vehicle_port
    finally:
        process.send_signal(signal.SIGTERM)
        process.communicate(timeout=30.0)


def gateway_devices(path: Path, dgps: str, gyro: str, actuators: str) -> Path:
    path.write_text(devices_toml(dgps, gyro, actuators))
    return path


def test_all_ok_against_the_stand_ins(standins, tmp_path):
    where, vehicle_port = standins
    devices = gateway_devices(tmp_path / "d.toml", f"{where}/dgps?baud=38400",
                              f"{where}/gyro?baud=38400", f"udpout:127.0.0.1:{vehicle_port}")
    done = hil("preflight", str(devices), "--logs-dir", str(tmp_path), "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    checks = json.loads(done.stdout)["checks"]
    assert [c for c in checks if c["level"] != OK] == []
    items = {check["item"] for check in checks}
    assert {"dgps port", "dgps GGA", "gyro port", "gyro THS", "fix", "heading", "vehicle heartbeat",
            "vehicle armed", "vehicle mode", "parameters", "signing", "feedback rate", "disk",
            "clock"} <= items
    # the table a person reads: one line per check and the count
    table = hil("preflight", str(devices), "--logs-dir", str(tmp_path), cwd=tmp_path)
    assert table.returncode == 0
    assert table.stdout.strip().splitlines()[-1].startswith("preflight: 0 blockers, 0 warnings")


def test_a_missing_pty_is_a_blocker_naming_it_and_hil_run_refuses(standins, tmp_path):
    where, vehicle_port = standins
    missing = tmp_path / "no-dgps-here"
    devices = gateway_devices(tmp_path / "d.toml", f"{missing}?baud=38400",
                              f"{where}/gyro?baud=38400", f"udpout:127.0.0.1:{vehicle_port}")
    started = time.monotonic()
    done = hil("preflight", str(devices), "--logs-dir", str(tmp_path), "--json", cwd=tmp_path)
    print(f"hil preflight with the dgps missing: {time.monotonic() - started:.1f} s wall, "
          f"{LISTEN_S:g} s of it listening")
    assert done.returncode == EXIT_PREFLIGHT_BLOCKED, done.stdout + done.stderr
    checks = {check["item"]: check for check in json.loads(done.stdout)["checks"]}
    assert checks["dgps port"]["level"] == BLOCKER
    assert str(missing) in checks["dgps port"]["reason"]
    assert "No such file" in checks["dgps port"]["reason"]
    assert checks["fix"]["level"] == BLOCKER
    assert checks["gyro port"]["level"] == OK and checks["vehicle heartbeat"]["level"] == OK
    assert LISTEN_S < 5.0   # the blocker is known once the listen is over: within 5 s

    mission = Path(load_mission().source_path)
    log = tmp_path / "run.mcap"
    run = hil("run", str(mission), "--devices", str(devices), "--log", str(log), "--duration", "30",
              cwd=tmp_path)
    assert run.returncode == EXIT_PREFLIGHT_BLOCKED, run.stderr
    assert "not starting" in run.stderr and "--no-preflight" in run.stderr
    assert any(line.startswith("dgps port") and "blocker" in line for line in run.stderr.splitlines())
    assert not log.exists()


def test_a_vehicle_nobody_serves_is_a_blocker(standins, tmp_path):
    where, _vehicle_port = standins
    devices = gateway_devices(tmp_path / "d.toml", f"{where}/dgps?baud=38400",
                              f"{where}/gyro?baud=38400",
                              f"udpout:127.0.0.1:{free_port(socket.SOCK_DGRAM)}")
    done = hil("preflight", str(devices), "--logs-dir", str(tmp_path), "--json", cwd=tmp_path)
    assert done.returncode == EXIT_PREFLIGHT_BLOCKED
    checks = {check["item"]: check for check in json.loads(done.stdout)["checks"]}
    assert checks["vehicle heartbeat"]["level"] == BLOCKER
    assert "no vehicle heartbeat" in checks["vehicle heartbeat"]["reason"]
    assert checks["fix"]["level"] == OK


# --- the judging, on lines made here ----------------------------------------------------------------

def sentence(body: str) -> bytes:
    checksum = reduce(lambda a, b: a ^ b, body.encode(), 0)
    return f"${body}*{checksum:02X}".encode()


def gga(utc: str, lat: str, lon: str, quality: int) -> bytes:
    return sentence(f"GPGGA,{utc},{lat},N,{lon},E,{quality},10,0.8,120.0,M,30.0,M,,")


def heard_with(dgps_lines: list[bytes], start_epoch_s: float) -> Heard:
    heard = Heard(listen_s=3.0, feedback_asked_hz=10.0, epoch_at_start_s=start_epoch_s)
    heard.events = [("info", "dgps.opened", "opened"), ("info", "gyro.opened", "opened")]
    heard.lines = {"dgps": [(0.5 * i, line) for i, line in enumerate(dgps_lines)],
                   "gyro": [(0.1 * i, sentence("HEHDT,90.0,T")) for i in range(30)]}
    return heard


def by_item(checks) -> dict:
    return {check.item: check for check in checks}


def test_fix_quality_area_and_clock_are_judged(tmp_path):
    mission = load_mission()
    devices = load_devices(gateway_devices(tmp_path / "d.toml", "/dev/null?baud=38400",
                                           "/dev/null?baud=38400", "udpout:127.0.0.1:9"))
    noon = 1_800_000_000.0 - 1_800_000_000.0 % 86400 + 12 * 3600   # 12:00:00 UTC of some day
    # the bundled origin (53.5960 N, 19.5630 E): quality 1 is not steered on
    lake = [gga(f"1200{i // 2:02d}.{5 * (i % 2)}0", "5335.760", "01933.780", 1) for i in range(6)]
    checks = by_item(judge(mission, devices, heard_with(lake, noon), tmp_path, 60.0))
    assert checks["fix"].level == BLOCKER and "quality 1" in checks["fix"].reason
    assert checks["dgps GGA"].level == OK and checks["dgps GGA"].reason == "2.0 Hz"
    assert checks["dgps RMC"].level == WARNING   # not needed, not heard
    assert checks["clock"].level == OK
    # 100 km away, quality 2: outside the operating area; the system clock 5 s fast
    far = [gga(f"1200{i // 2:02d}.{5 * (i % 2)}0", "5435.760", "01933.780", 2) for i in range(6)]
    checks = by_item(judge(mission, devices, heard_with(far, noon + 5.0), tmp_path, 60.0))
    assert checks["fix"].level == BLOCKER and "outside the mission's operating area" in checks["fix"].reason
    assert checks["clock"].level == WARNING and "+5.0 s" in checks["clock"].reason
    assert checks["heading"].level == OK
    assert checks["vehicle heartbeat"].level == BLOCKER   # nothing heard from a vehicle
