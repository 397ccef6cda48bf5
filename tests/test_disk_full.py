"""Issue 22 part 4: a full disk during a real-time run. Logging fails; the run says so at once as
an alarm (``log.failed``) on the terminal, goes on steering, ends with its summary and exit status
5 (no traceback), and what reached the disk is recovered by ``hil log recover``. The disk alarm
says how much is free with the precision that matters near empty (not "0 MB" at 0.43 MB).

The disk is a 3 MB tmpfs mounted for the test (root only: skipped with the reason otherwise),
filled to leave a few tens of kB, so a run of seconds fills it (a run logs ~25 MB/h).
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hil.run.health import disk_cause

pytestmark = pytest.mark.realtime

EXIT_LOG_FAILED = 5


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MB tmpfs at tmp_path/disk, unmounted afterwards."""
    mount_point = tmp_path / "disk"
    mount_point.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command here")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mount_point)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip()}")
    try:
        yield mount_point
    finally:
        subprocess.run(["umount", "-l", str(mount_point)], capture_output=True)


def fill(directory: Path, leave_bytes: int) -> Path:
    """A filler file leaving about leave_bytes free on directory's file system."""
    filler = directory / "filler"
    free = shutil.disk_usage(directory).free
    filler.write_bytes(b"\0" * max(free - leave_bytes, 0))
    return filler


def test_disk_alarm_says_how_much_is_free_near_empty(small_disk):
    fill(small_disk, 430_000)
    cause = disk_cause(small_disk, 200.0)
    assert re.fullmatch(r"0\.\d\d MB free on the log's disk \(limit 200 MB\)", cause), cause
    assert not cause.startswith("0 MB")


def test_a_full_disk_raises_log_failed_and_the_run_ends_with_its_summary(small_disk):
    filler = fill(small_disk, 60_000)
    log = small_disk / "run.mcap"
    done = subprocess.run([sys.executable, "-m", "hil.cli", "run", "--sim", "--duration", "20",
                           "--log", str(log), "--no-plots", "--no-preflight", "--json"],
                          capture_output=True, text=True, timeout=300)
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == EXIT_LOG_FAILED, (done.returncode, done.stderr)
    # the alarm, on the terminal while the run went on, and the way to recover at the end
    lines = done.stderr.splitlines()
    alarm = [line for line in lines if "alarm.log.failed:" in line]
    assert alarm and "No space left on device" in alarm[0], done.stderr
    assert any(f"hil log recover {log}" in line for line in lines), done.stderr
    # the summary: the loop went on to the end of the duration
    summary = json.loads(done.stdout)
    assert summary["stopped_by"] == "duration"
    assert summary["loop"]["ticks"] >= 150   # 20 s at 10 Hz, less the start
    assert "No space left on device" in summary["log_failure"]
    # what reached the disk is recovered, with the run's control records in it
    filler.unlink()
    recovered = small_disk / "recovered.mcap"
    done = subprocess.run([sys.executable, "-m", "hil.cli", "log", "recover", str(log), "--output",
                           str(recovered), "--json"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    from hil.log.mcaplog import read_messages
    assert any(topic == "/control" for topic, _t, _m in read_messages(recovered, ["/control"]))
