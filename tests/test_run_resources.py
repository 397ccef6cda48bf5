"""Every resource a run opens is closed on every way out, a constructor's error included (issue 20
part 3): the log writer's thread or child process, the live view's process, the readers, the link,
the health watch and the status line are gone after the error, and the log is complete."""
from __future__ import annotations

import dataclasses
import io
import os
import socket
import threading
from pathlib import Path

import pytest

from hil.config.devices import devices_toml, load_devices
from hil.config.mission import load_mission
from hil.log.loginfo import check_complete
from hil.log.mcaplog import LogError, read_messages
from hil.run.boat import BoatRun
from hil.run.lockstep import run_lockstep
from support import free_port, wait_until

pytestmark = pytest.mark.realtime   # the boat's real-time run, its threads and ports


def log_children() -> list[str]:
    """The command lines of this process's children that are log or live-view processes."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:  # ended while we looked
            continue
        parent_pid = int(stat.rpartition(")")[2].split()[1])
        if parent_pid == os.getpid() and ("hil.log.logprocess" in command
                                          or "hil.log.liveprocess" in command):
            found.append(command)
    return found


def port_free(kind: int, port: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as probe:
        if kind == socket.SOCK_STREAM:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def assert_all_closed(threads_before: set[threading.Thread], ports: dict[int, int]) -> None:
    """No thread the run started is alive, no log or live child is left, every port is free."""
    wait_until(lambda: not (set(threading.enumerate()) - threads_before),
               "the run's threads to end")
    assert not log_children()
    for port, kind in ports.items():
        assert port_free(kind, port), port


def events(path: Path) -> list[str]:
    return [message["name"] for _, _, message in read_messages(check_complete(path), ["/events"])]


@pytest.fixture
def devices_file(tmp_path):
    """A devices file on free loopback ports, the link signed with a key file beside it; the ports
    (port: socket kind) the run opens."""
    ports = {free_port(socket.SOCK_DGRAM): socket.SOCK_DGRAM for _ in range(3)}
    dgps, gyro, actuators = ports
    key = tmp_path / "link.key"
    key.write_text("a passphrase for the link\n")
    text = devices_toml(f"udp://127.0.0.1:{dgps}", f"udp://127.0.0.1:{gyro}",
                        f"udpout:127.0.0.1:{actuators}", realtime_priority=0)
    text = text.replace('protocol = "mavlink2"\n',
                        f'protocol = "mavlink2"\nsigning_key_file = "{key.name}"\n', 1)
    path = tmp_path / "devices.toml"
    path.write_text(text)
    live_port = free_port(socket.SOCK_STREAM)
    return path, key, {dgps: socket.SOCK_DGRAM, gyro: socket.SOCK_DGRAM, live_port: socket.SOCK_STREAM}


def test_a_link_that_cannot_be_built_after_the_log_writer_started_leaves_nothing_open(
        devices_file, tmp_path):
    path, key, ports = devices_file
    devices = load_devices(path)
    key.unlink()  # gone between loading the devices file and the run: the link cannot be built
    live_port = next(port for port, kind in ports.items() if kind == socket.SOCK_STREAM)
    before = set(threading.enumerate())
    log = tmp_path / "run.mcap"
    boat = BoatRun(load_mission(), devices, log, status=io.StringIO(),
                   live=("127.0.0.1", live_port))
    with pytest.raises(FileNotFoundError):
        boat.run(duration_s=5.0)
    assert boat.live_port == live_port  # the live view had been serving
    assert_all_closed(before, ports)
    names = events(log)
    assert "gateway.start" in names and "gateway.live" in names


def test_a_loop_that_cannot_be_built_after_every_device_started_stops_them_all(
        devices_file, tmp_path):
    path, _key, ports = devices_file
    mission = dataclasses.replace(load_mission(), rate_hz=2000.0)  # beyond RealtimeLoop's 1000 Hz
    live_port = next(port for port, kind in ports.items() if kind == socket.SOCK_STREAM)
    before = set(threading.enumerate())
    log = tmp_path / "run.mcap"
    boat = BoatRun(mission, load_devices(path), log, status=io.StringIO(),
                   live=("127.0.0.1", live_port))
    with pytest.raises(ValueError, match="loop rate"):
        boat.run(duration_s=5.0)
    assert_all_closed(before, ports)
    names = events(log)
    assert names[0] == "gateway.start" and "gateway.stop" in names  # the link's stop was logged


def test_a_lockstep_log_that_cannot_be_opened_closes_the_live_view(tmp_path):
    live_port = free_port(socket.SOCK_STREAM)
    (tmp_path / "a-file").write_text("not a directory")
    with pytest.raises(LogError, match="cannot write the log"):
        run_lockstep(load_mission(), tmp_path / "a-file" / "run.mcap", duration_s=5.0,
                     live=("127.0.0.1", live_port))
    assert_all_closed(set(threading.enumerate()), {live_port: socket.SOCK_STREAM})


def test_a_lockstep_run_failing_mid_run_closes_its_log_and_live_view(tmp_path):
    live_port = free_port(socket.SOCK_STREAM)
    heard = []

    def failing_wire(sentence):
        heard.append(sentence)
        if len(heard) > 200:
            raise RuntimeError("the wire broke")
        return [sentence]

    log = tmp_path / "run.mcap"
    with pytest.raises(RuntimeError, match="the wire broke"):
        run_lockstep(load_mission(), log, duration_s=60.0, sentence_filter=failing_wire,
                     live=("127.0.0.1", live_port))
    assert_all_closed(set(threading.enumerate()), {live_port: socket.SOCK_STREAM})
    assert len(list(read_messages(check_complete(log), ["/control"]))) > 10


def test_the_log_writer_serving_a_live_view_flushes_the_file_when_idle(tmp_path):
    from hil.core.records import Record
    from hil.log.live import Tee
    from hil.log.liveprocess import LiveProcess
    from hil.log.mcaplog import McapLog
    from hil.run.realtime import AsyncLogWriter

    path = tmp_path / "idle.mcap"
    log = McapLog(path, epoch_ns=1_700_000_000_000_000_000)
    writer = AsyncLogWriter(Tee(log, LiveProcess("127.0.0.1", 0)))
    try:
        size_s = path.stat().st_size
        writer.put(Record("/events", 0.0, {"name": "idle", "message": "then nothing"}))
        # the writer thread flushes the held message and chunk once nothing comes (IDLE_FLUSH_S)
        wait_until(lambda: path.stat().st_size > size_s, "the idle writer to flush the file")
    finally:
        writer.close()
    assert writer.error is None
    assert [message["name"] for _, _, message in read_messages(path, ["/events"])] == ["idle"]
