"""Alarms and track state in the ground station: STATUSTEXT (severity mapped, long texts chunked by
MAVLink 2's id/chunk_seq) and NAMED_VALUE_FLOAT at 1 Hz on the actuator link, received by MAVProxy
(a real ground station, in its own process) and read back from its telemetry log with pymavlink.

MAVProxy stands where ArduPilot's routing would: the gateway's link is its master, the stand-in
vehicle its --out, so commands and feedback pass through it and it logs everything the gateway sends.
"""
from __future__ import annotations

import dataclasses
import os
import shutil
import socket
import subprocess
import sys
import threading
from collections import Counter
from pathlib import Path

import pytest
from pymavlink import mavutil

from drivers.calibration import ActuatorCalibration
from drivers.mavlink_gcs import (
    MAX_CHUNKS,
    TEXT_BYTES,
    GroundStationOutbox,
    named_value_message,
    reassemble,
    severity_of_level,
    statustext_messages,
    text_chunks,
)
from drivers.mavlink_link import MavlinkActuatorLink, mavlink2
from hil.config.devices import devices_toml, load_devices
from hil.config.mission import load_mission
from hil.core.records import Record, event
from hil.log.mcaplog import read_messages
from hil.run.boat import BoatRun
from hil.run.groundstation import GroundStationFeed, is_alarm_event, statustext_of
from hil.run.standins import plan_from_devices
from support import SHORT_LEG_MISSION, free_port, run_beside, standins_running, wait_run_time, wait_until

pytestmark = pytest.mark.realtime

MAVPROXY = shutil.which("mavproxy.py", path=os.path.dirname(sys.executable)) or shutil.which("mavproxy.py")
needs_mavproxy = pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed")
GATEWAY = (255, mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER)
TRACK_NAMES = {"xtrack_m", "wp_dist_m", "leg", "fs_mode"}

MISSION = SHORT_LEG_MISSION


def decoded(messages) -> list:
    """The messages as a receiver decodes them from the wire (pymavlink's parser, MAVLink 2)."""
    sender = mavlink2.MAVLink(None, srcSystem=GATEWAY[0], srcComponent=GATEWAY[1])
    wire = b"".join(m.pack(sender) for m in messages)
    return mavlink2.MAVLink(None).parse_buffer(wire) or []


# --- STATUSTEXT and NAMED_VALUE_FLOAT as MAVLink 2 defines them ----------------------------------

@pytest.mark.parametrize("text, chunk_lengths", [
    ("dgps lost", [9]),
    ("x" * TEXT_BYTES, [TEXT_BYTES]),                        # fits exactly: one chunk, id 0
    ("x" * (TEXT_BYTES + 1), [TEXT_BYTES, 1]),
    ("y" * (2 * TEXT_BYTES), [TEXT_BYTES, TEXT_BYTES, 0]),   # ends on a boundary: an empty last chunk
    ("x" * 49 + "° off", [50, 5]),        # every chunk but the last is full: "°" straddles two
])
def test_texts_go_out_as_chunks_a_receiver_reassembles(text, chunk_lengths):
    chunks = text_chunks(text)
    assert [len(c) for c in chunks] == chunk_lengths
    text_id = 321 if len(chunks) > 1 else 0   # one chunk goes out with id 0
    assert reassemble([(text_id, i, c) for i, c in enumerate(chunks)]) == [text]
    messages = decoded(statustext_messages(mavlink2.MAVLink(None), 4, text, 321))
    assert all(m.severity == mavlink2.MAV_SEVERITY_WARNING for m in messages)
    if len(chunk_lengths) == 1:
        assert (messages[0].id, messages[0].chunk_seq) == (0, 0)
    else:
        assert [(m.id, m.chunk_seq) for m in messages] == [(321, i) for i in range(len(chunk_lengths))]
    if text.isascii():   # pymavlink decodes the field as ASCII (non-ASCII bytes become U+FFFD)
        assert "".join(m.text for m in messages) == text


def test_a_text_too_long_for_eight_chunks_is_cut_and_says_so():
    text = "overlong " * 100
    chunks = text_chunks(text)
    assert len(chunks) == MAX_CHUNKS and len(chunks[-1]) == TEXT_BYTES - 1
    (shown,) = reassemble([(9, i, c) for i, c in enumerate(chunks)])
    assert shown.endswith("...") and text.startswith(shown[:-3]) and len(shown) == MAX_CHUNKS * TEXT_BYTES - 1


def test_a_text_that_is_not_valid_unicode_still_goes_out():
    """A lone surrogate (what surrogateescape makes of a bad byte) must not stop the link's thread."""
    (chunk,) = text_chunks("dgps: bad byte \udcff")
    assert chunk == b"dgps: bad byte ?"


def test_severity_follows_the_event_level():
    assert {level: mavlink2.enums["MAV_SEVERITY"][severity_of_level(level)].name
            for level in ("debug", "info", "warning", "error", "fatal")} == {
        "debug": "MAV_SEVERITY_DEBUG", "info": "MAV_SEVERITY_INFO", "warning": "MAV_SEVERITY_WARNING",
        "error": "MAV_SEVERITY_ERROR", "fatal": "MAV_SEVERITY_CRITICAL"}


def test_named_values_carry_names_of_at_most_ten_characters():
    (message,) = decoded([named_value_message(mavlink2.MAVLink(None), 12_345, "wp_dist_m", 187.25)])
    assert (message.name, message.value, message.time_boot_ms) == ("wp_dist_m", 187.25, 12_345)
    with pytest.raises(ValueError, match="1-10 ASCII"):
        named_value_message(mavlink2.MAVLink(None), 0, "cross_track_m", 1.0)
    with pytest.raises(ValueError, match="1-10 ASCII"):
        GroundStationOutbox().put_values({"ψ_deg": 1.0})


def test_the_outbox_is_bounded_and_counts_what_it_drops():
    outbox = GroundStationOutbox(max_items=3)
    for i in range(5):
        outbox.put_text("info", f"text {i}")
    messages = outbox.messages(mavlink2.MAVLink(None), 0)
    assert [m.text for m in messages] == ["text 2", "text 3", "text 4"]
    assert outbox.dropped == 2 and outbox.messages(mavlink2.MAVLink(None), 0) == []


def test_the_feed_sends_raises_and_clears_and_the_track_at_1_hz():
    link = MavlinkActuatorLink("udpout:127.0.0.1:9", ActuatorCalibration(), lambda *a: None,
                               lambda *a: None)  # never started: what it queues is inspected
    feed = GroundStationFeed(link)
    records = [event(1.0, "warning", "failsafe.dgps_lost", "no valid DGPS fix: dead reckoning"),
               event(1.0, "info", "guidance.leg", "leg 2 of 3"),
               event(2.0, "info", "failsafe.cleared", "position and heading valid again"),
               event(2.0, "info", "alarm.rudder_stuck", "cleared"),
               event(2.5, "error", "mavlink.io_error", "reset by peer"),
               event(3.0, "info", "gateway.stop", "stopped"),
               Record("/guidance", 3.0, {"level": 5, "name": "failsafe.x"})]
    assert [is_alarm_event(r) for r in records] == [True, False, True, True, True, False, False]
    feed.events(records)
    for t_s in (0.0, 0.4, 0.99, 1.0, 1.5, 2.2, 3.1, 3.5, 9.0, 9.5, 10.1):   # a stall from 3.5 to 9
        feed.track(t_s, leg=1, cross_track_m=-2.5, distance_to_waypoint_m=120.0, mode="dead_reckoning")
    messages = decoded(link.ground_station.messages(link_mav(), 4_000))
    assert texts_of(messages) == [(4, "failsafe.dgps_lost: no valid DGPS fix: dead reckoning"),
                                  (6, "failsafe.cleared: position and heading valid again"),
                                  (6, "alarm.rudder_stuck: cleared"), (3, "mavlink.io_error: reset by peer")]
    values = [(m.name, m.value) for m in messages if m.get_type() == "NAMED_VALUE_FLOAT"]
    assert Counter(name for name, _ in values) == {name: 6 for name in TRACK_NAMES}  # 0, 1, 2.2, 3.1, 9, 10.1
    assert set(values) == {("leg", 2.0), ("fs_mode", 1.0), ("xtrack_m", -2.5), ("wp_dist_m", 120.0)}


def link_mav() -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=GATEWAY[0], srcComponent=GATEWAY[1])


# --- MAVProxy as the ground station -----------------------------------------------------------

class MavProxy:
    """MAVProxy, headless, its master listening on a UDP port, logging a tlog; optional --out."""

    def __init__(self, workdir: Path, master_port: int, out_port: int | None = None) -> None:
        self.tlog = workdir / "gcs.tlog"
        args = [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{master_port}", "--daemon",
                "--non-interactive", "--default-modules=", "--source-system=254",
                f"--state-basedir={workdir}", f"--logfile={self.tlog.name}",
                "--cmd=set flushlogs True"]   # the tlog written as it goes: waits can read it
        if out_port is not None:
            args.append(f"--out=udpout:127.0.0.1:{out_port}")
        self.lines: list[str] = []
        self.process = subprocess.Popen(args, cwd=workdir, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True,
                                        env=dict(os.environ, PYTHONUNBUFFERED="1"))
        threading.Thread(target=self._pump, daemon=True).start()
        wait_until(lambda: any("Telemetry log" in line for line in self.lines), "MAVProxy to open its log")

    def _pump(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    def shown(self) -> list[str]:
        """The status texts MAVProxy showed its operator ("AP: ..." lines)."""
        return [line[4:] for line in list(self.lines) if line.startswith("AP: ")]

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(10.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(5.0)

    def received(self, source: tuple[int, int] = GATEWAY) -> list:
        """STATUSTEXT and NAMED_VALUE_FLOAT from source, read back from MAVProxy's tlog."""
        log = mavutil.mavlink_connection(str(self.tlog), dialect="ardupilotmega")
        out = []
        while (msg := log.recv_match(type=["STATUSTEXT", "NAMED_VALUE_FLOAT"])) is not None:
            if (msg.get_srcSystem(), msg.get_srcComponent()) == source:
                out.append(msg)
        log.close()
        return out


def texts_of(messages) -> list[tuple[int, str]]:
    """(severity, text) of the reassembled STATUSTEXTs, in order."""
    statustexts = [m for m in messages if m.get_type() == "STATUSTEXT"]
    joined = reassemble([(m.id, m.chunk_seq, m.text.encode("utf-8")) for m in statustexts])
    severities = [m.severity for m in statustexts if m.id == 0 or m.chunk_seq == 0]  # chunks are
    # sent one text after the other, so texts complete in the order they start
    return list(zip(severities, joined))


@needs_mavproxy
def test_mavproxy_shows_the_texts_and_logs_the_values_of_the_link(tmp_path):
    port = free_port(socket.SOCK_DGRAM)
    gcs = MavProxy(tmp_path, port)
    link = MavlinkActuatorLink(f"udpout:127.0.0.1:{port}", ActuatorCalibration(), lambda *a: None,
                               lambda *a: None)
    long_text = ("failsafe.transport_lost: dgps transport lost, reopening: /dev/ttyUSB0: "
                 "[Errno 5] Input/output error")
    boundary_text = "z" * (2 * TEXT_BYTES)
    try:
        link.start()
        link.send_statustext("error", long_text)
        link.send_statustext("info", "failsafe.transport_reopened: dgps open again")
        link.send_statustext("warning", boundary_text)
        for k in range(3):
            link.send_named_values({"xtrack_m": 1.25 * k, "leg": 2.0})
        wait_until(lambda: len(gcs.shown()) >= 3, "MAVProxy to show three texts")
        wait_until(lambda: len(gcs.received()) >= 6 + 6,   # 6 STATUSTEXT chunks, 6 values
                   "MAVProxy's log writer to catch up with what it showed")
    finally:
        link.stop()
        gcs.stop()
    assert gcs.shown() == [long_text, "failsafe.transport_reopened: dgps open again", boundary_text]
    received = gcs.received()
    chunked = [(m.id, m.chunk_seq, m.severity) for m in received
               if m.get_type() == "STATUSTEXT" and m.id != 0]
    assert chunked == [(1, 0, 3), (1, 1, 3), (2, 0, 4), (2, 1, 4), (2, 2, 4)]
    assert texts_of(received) == [(3, long_text), (6, "failsafe.transport_reopened: dgps open again"),
                                  (4, boundary_text)]
    values = [(m.name, m.value) for m in received if m.get_type() == "NAMED_VALUE_FLOAT"]
    assert values == [("xtrack_m", 0.0), ("leg", 2.0), ("xtrack_m", 1.25), ("leg", 2.0),
                      ("xtrack_m", 2.5), ("leg", 2.0)]


@needs_mavproxy
def test_every_alarm_of_a_run_reaches_mavproxy_behind_the_autopilot_link(tmp_path):
    """A real-time run against the stand-ins with MAVProxy routing between the gateway and the
    vehicle; the DGPS pty is unplugged until the run dead-reckons (the 3 s DGPS timeout passed),
    so the run raises and clears both the transport alarm and the step's dead-reckoning failsafe;
    the run is stopped two seconds after it is back on track control."""
    gateway_port, vehicle_port = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    (tmp_path / "m.toml").write_text(MISSION)
    mission = load_mission(tmp_path / "m.toml")
    (tmp_path / "devices.toml").write_text(devices_toml(
        f"{tmp_path / 'dgps'}?baud=38400", f"{tmp_path / 'gyro'}?baud=38400",
        f"udpout:127.0.0.1:{gateway_port}", realtime_priority=0))
    devices = load_devices(tmp_path / "devices.toml")
    plan = dataclasses.replace(plan_from_devices(devices), vehicle_url=f"udpin:127.0.0.1:{vehicle_port}")
    gcs = MavProxy(tmp_path, gateway_port, out_port=vehicle_port)
    try:
        with standins_running(mission, plan) as standins:
            boat = BoatRun(mission, devices, tmp_path / "run.mcap", mode="test")

            def unplug_and_replug() -> None:
                wait_until(lambda: boat.status().leg is not None, "the gateway estimating",
                           timeout_s=30.0)
                try:
                    standins.unplug("dgps")
                    wait_until(lambda: boat.status().mode == "dead_reckoning", "dead reckoning")
                    standins.replug("dgps")
                    wait_until(lambda: boat.status().mode == "normal", "track control again")
                    wait_run_time(boat, 2.0, "two seconds of track control (fs_mode 0 sent)")
                finally:
                    boat.stop("test done")

            result = run_beside(boat, unplug_and_replug, 90.0)
        sent_values = sum(1 for _, _, m in read_messages(result.log_path, ["/mavlink/out"])
                          if m["mavpackettype"] == "NAMED_VALUE_FLOAT")
        wait_until(lambda: sum(m.get_type() == "NAMED_VALUE_FLOAT" for m in gcs.received())
                   >= sent_values, "the last datagrams through MAVProxy into its log")
    finally:
        gcs.stop()

    records = [Record("/events", t * 1e-9, m) for _, t, m in read_messages(result.log_path, ["/events"])]
    # what the run says while its link is closing (e.g. mavlink.stop_unconfirmed) may not make it out
    stopped_s = next(r.t_s for r in records if r.message["name"] == "gateway.stop")
    alarms = [r for r in records if is_alarm_event(r) and r.t_s <= stopped_s]
    names = [r.message["name"] for r in alarms]
    for name in ("failsafe.transport_lost", "failsafe.transport_reopened", "alarm.position.no_fix",
                 "alarm.position.no_fix.cleared", "failsafe.dead_reckoning", "failsafe.normal"):
        assert name in names, names
    received = gcs.received()
    expected = Counter((severity_of_level(level), text) for level, text in map(statustext_of, alarms))
    assert Counter(texts_of(received)) == expected      # every raise and clear, nothing else
    assert {"failsafe.transport_lost", "alarm.position.no_fix"} <= {
        line.split(":")[0] for line in gcs.shown()}      # and MAVProxy showed them to its operator

    values = [m for m in received if m.get_type() == "NAMED_VALUE_FLOAT"]
    by_name = {name: [m.value for m in values if m.name == name] for name in TRACK_NAMES}
    sent = [m for _, _, m in read_messages(result.log_path, ["/mavlink/out"])
            if m["mavpackettype"] == "NAMED_VALUE_FLOAT"]
    assert len(values) == len(sent)                      # everything the gateway sent arrived
    run_s = result.run_seconds
    assert run_s - 2 <= len(by_name["fs_mode"]) <= run_s + 1   # 1 Hz over the run
    assert 1.0 in by_name["fs_mode"] and by_name["fs_mode"][-1] == 0.0   # dead reckoning, then normal
    assert set(by_name["leg"]) <= {0.0, 1.0} and by_name["leg"][-1] == 1.0
    assert all(abs(x) < 20.0 for x in by_name["xtrack_m"]) and len(by_name["xtrack_m"]) >= run_s / 2
    assert all(0.0 < d < 80.0 for d in by_name["wp_dist_m"])
