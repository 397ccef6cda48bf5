"""`hil nmea check` and the no-usable-fix exit as a user runs them: real subprocesses (this tree
on PYTHONPATH), JSON on the last line, one-line errors with status 2."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil.config.mission import bundled_mission_path
from support import hil

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "data" / "nmea-corpus"
KEYS = {"lines", "sentences", "by_type", "samples", "not_used", "fix_bounds", "heading_bounds"}


def test_check_json_has_the_keys_of_the_issue(tmp_path):
    done = hil("nmea", "check", str(CORPUS / "saab-r4.nmea"), "--json", cwd=tmp_path)
    assert done.returncode == 0 and done.stderr == ""
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(report) == KEYS
    assert set(report["sentences"]) == {"valid", "bad_checksum", "no_checksum", "non_nmea"}
    assert set(report["samples"]) == {"fix", "course", "sigma", "heading", "rate_of_turn"}
    assert set(report["fix_bounds"]) == {"lat_min_deg", "lat_max_deg", "lon_min_deg", "lon_max_deg"}
    assert set(report["heading_bounds"]) == {"min_deg", "max_deg"}
    assert report["by_type"]["GPGGA"] == 12


def test_check_port_roles_and_devices_file(tmp_path):
    capture = str(CORPUS / "skytraq-PX1172RH_DS.nmea")
    as_gyro = json.loads(hil("nmea", "check", capture, "--port", "gyro", "--json",
                             cwd=tmp_path).stdout)
    assert as_gyro["samples"]["fix"] == 0 and as_gyro["not_used"]["wrong port"] == 18
    devices = tmp_path / "compass.toml"
    devices.write_text('[dgps]\nendpoint = "udp://:10110"\nsentences = ["GST"]\n'
                       '[gyro]\nendpoint = "udp://:10111"\n'
                       'sentences = ["GGA", "RMC", "HDT", "THS", "ROT"]\n'
                       '[actuators]\nendpoint = "udpout:127.0.0.1:14550"\n')
    compass = json.loads(hil("nmea", "check", capture, "--port", "gyro", "--devices", str(devices),
                             "--json", cwd=tmp_path).stdout)
    assert compass["samples"]["fix"] == 9 and "wrong port" not in compass["not_used"]
    text = hil("nmea", "check", capture, "--port", "gyro", cwd=tmp_path)
    assert text.returncode == 0 and "verdict: usable as heading sensor" in text.stdout


@pytest.mark.parametrize("args, fragment", [
    (("nmea", "check", "nowhere.nmea"), "nowhere.nmea: no such file"),
    (("nmea", "check", "."), "is a directory"),
    (("nmea", "check", "CAPTURE", "--port", "gyro", "--devices", "nowhere.toml"),
     "nowhere.toml: no such file"),
    (("nmea", "check", "CAPTURE", "--port", "gyro", "--devices", "."), "is a directory"),
    (("nmea", "check", "CAPTURE", "--port", "gyro", "--devices", "CAPTURE"), "not valid TOML"),
    (("nmea", "check", "CAPTURE", "--devices", "DEVICES"), "--devices needs --port"),
    (("nmea", "check", "CAPTURE", "--port", "rudder"), "--port"),
    (("nmea",), "nmea"),
])
def test_bad_input_gets_one_line_and_status_2(tmp_path, args, fragment):
    capture = tmp_path / "capture.nmea"
    capture.write_bytes((CORPUS / "saab-r4.nmea").read_bytes())
    devices = tmp_path / "devices.toml"
    devices.write_text('[dgps]\nendpoint = "udp://:1"\n[gyro]\nendpoint = "udp://:2"\n'
                       '[actuators]\nendpoint = "udpout:127.0.0.1:14550"\n')
    args = tuple(str(capture) if a == "CAPTURE" else str(devices) if a == "DEVICES" else a
                 for a in args)
    done = hil(*args, cwd=tmp_path)
    assert done.returncode == 2, done
    assert fragment in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def test_unreadable_devices_sentences_named(tmp_path):
    devices = tmp_path / "devices.toml"
    devices.write_text('[dgps]\nendpoint = "udp://:1"\nsentences = ["GPGGA"]\n[gyro]\n'
                       'endpoint = "udp://:2"\n[actuators]\nendpoint = "udpout:127.0.0.1:14550"\n')
    done = hil("nmea", "check", str(CORPUS / "saab-r4.nmea"), "--port", "dgps", "--devices",
               str(devices), cwd=tmp_path)
    assert done.returncode == 2 and "dgps.sentences" in done.stderr and "no talker ID" in done.stderr


def test_a_sim_without_a_usable_fix_exits_3_and_report_says_what_is_missing(tmp_path):
    mission = tmp_path / "demo-mode.toml"
    mission.write_text(bundled_mission_path().read_text() + "\n[sim.dgps]\nquality = 8\n")
    done = hil("sim", str(mission), "--duration", "65", "--no-plots", "--log", "run.mcap",
               cwd=tmp_path)
    assert done.returncode == 3, done.stderr
    last = done.stdout.strip().splitlines()[-1]
    assert last.startswith("no usable DGPS fix in 65 s: ") and "quality 8 (simulator)" in last
    as_json = hil("report", "run.mcap", "--json", cwd=tmp_path)
    assert as_json.returncode == 3 and as_json.stderr == ""
    summary = json.loads(as_json.stdout)
    assert summary["indices"] is None and "quality 8 (simulator)" in summary["missing"]
    text = hil("report", "run.mcap", cwd=tmp_path)
    assert "no quality indices: no usable DGPS fix in 65 s" in text.stdout
    assert "a log of a gateway run is needed" not in text.stdout + text.stderr
