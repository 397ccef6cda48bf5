"""The alarms' inputs on the real-time side (hil/run/health.py, hil/run/boat.py): the overrun streak,
the log writer and the disk; acknowledgement by a key on a real pseudo-terminal and by SIGUSR1; and
`hil run --sim --faults` end to end (the stand-ins inject, the gateway raises). Nothing here asserts
how fast anything ran, only what happened."""
from __future__ import annotations

import json
import os
import pty
import signal
import subprocess
import sys

import pytest

from hil.core.alarms import FailsafeSettings
from hil.core.records import Record
from hil.log.mcaplog import McapLog
from hil.report.run_report import load_run
from hil.run.console import Status, StatusLine, format_status
from hil.run.health import OverrunStreak, RunHealth, WriterWatch, disk_cause
from hil.run.realtime import AsyncLogWriter
from hil.run.signals import acknowledge_on_signal
from support import wait_until

pytestmark = pytest.mark.realtime


def test_overrun_streak_counts_consecutive_overruns_only():
    streak = OverrunStreak(3)
    assert [streak.tick(x) for x in (True, True, False, True, True)] == [None] * 5
    assert streak.tick(True) == "3 loop overruns in a row (limit 3)"
    assert streak.tick(False) is None


def test_disk_nearly_full_against_the_real_file_system(tmp_path):
    assert disk_cause(tmp_path, 0.0) is None
    cause = disk_cause(tmp_path, 1e12)  # a million terabytes: no disk here has that free
    assert cause is not None and "MB free on the log's disk" in cause


def test_a_full_writer_queue_is_reported_as_dropping(tmp_path):
    writer = AsyncLogWriter(McapLog(tmp_path / "w.mcap"), max_records=1)
    watch = WriterWatch(writer, stall_s=2.0)
    for k in range(5000):
        writer.put(Record("/x", k * 1e-3, {"k": k, "text": "x" * 200}))
    assert writer.dropped > 0
    cause = watch.cause(10.0)
    assert cause is not None and "dropped" in cause
    wait_until(lambda: writer.backlog == 0, "the writer's backlog drained")
    assert watch.cause(12.5) is None  # no new drops for stall_s, nothing waiting
    writer.close()
    assert writer.written + writer.dropped == 5000


def test_run_health_publishes_the_causes_from_its_thread(tmp_path):
    writer = AsyncLogWriter(McapLog(tmp_path / "h.mcap"))
    health = RunHealth(writer, tmp_path / "h.mcap", FailsafeSettings(disk_min_free_mb=1e12)).start()
    try:
        wait_until(lambda: health.causes["disk.nearly_full"] is not None, "the disk alarm")
        assert health.causes["log.writer"] is None
    finally:
        health.stop()
        writer.close()


def test_the_acknowledge_key_on_a_real_terminal_reaches_the_run():
    master, slave = pty.openpty()
    keys = os.fdopen(slave, "r")
    pressed: list[str] = []
    out_read, out_write = os.pipe()
    stream = os.fdopen(out_write, "w")
    line = StatusLine(stream, lambda: Status(mode="midships", alarms=("heading.missing",),
                                             awaiting_ack=True), keys=keys, on_key=pressed.append)
    line.start()
    try:
        os.write(master, b"a")
        wait_until(lambda: pressed == ["a"], "the key read")
    finally:
        line.stop()
        keys.close()
        stream.close()
        os.close(master)
    drawn = os.read(out_read, 65536).decode()
    os.close(out_read)
    assert "MIDSHIPS  ALARMS heading.missing" in drawn and "press a to acknowledge" in drawn


def test_sigusr1_acknowledges():
    acknowledged: list[str] = []
    previous = signal.getsignal(signal.SIGUSR1)
    with acknowledge_on_signal(acknowledged.append):
        os.kill(os.getpid(), signal.SIGUSR1)
        wait_until(lambda: acknowledged == ["SIGUSR1"], "the signal handled")
    assert signal.getsignal(signal.SIGUSR1) is previous


def test_status_line_shows_the_last_transition():
    text = format_status(Status(mode="stop", alarms=("actuator.link_lost",),
                                last_transition="17.3 s normal -> stop: rudder midships, propeller stop"))
    assert text.startswith("STOP  ALARMS actuator.link_lost")
    assert text.endswith("  | 17.3 s normal -> stop: rudder midships, propeller stop")


def test_hil_run_sim_with_faults_raises_the_alarms_in_real_time(tmp_path):
    faults = tmp_path / "f.toml"
    faults.write_text('[[fault]]\nkind = "gyro_dropout"\nstart_s = 6.0\nduration_s = 3.0\n\n'
                      '[[fault]]\nkind = "actuator_link_down"\nstart_s = 11.0\nduration_s = 3.0\n')
    log = tmp_path / "rt.mcap"
    out = subprocess.run([sys.executable, "-m", "hil.cli", "run", "--sim", "--faults", str(faults),
                          "--duration", "18", "--json", "--no-plots", "--log", str(log)],
                         capture_output=True, text=True, timeout=150)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    names = [a["name"] for a in summary["alarms"]]
    for name in ("alarm.heading.missing", "failsafe.midships", "alarm.actuator.link_lost",
                 "failsafe.stop", "alarm.actuator.link_lost.cleared"):
        assert name in names, names
    assert names.index("alarm.heading.missing") < names.index("alarm.actuator.link_lost")
    assert summary["standins"]["vehicle"]["cut"] > 0  # the vehicle dropped the commands of the cut
    run = load_run(log)
    # the stand-ins' clock started before the gateway's: the fault's end is the alarm's clearing
    t_midships = next(t for t, name, _ in run.events if name == "failsafe.midships")
    t_back = next(t for t, name, _ in run.events if name == "alarm.heading.missing.cleared")
    control = run.topic("/control")
    after = control["rudder_cmd_deg"][(control["t_s"] > t_midships + 2.0) & (control["t_s"] < t_back)]
    assert len(after) > 0 and all(after == 0.0)
