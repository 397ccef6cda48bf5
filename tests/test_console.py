"""Issue 22 part 2: the console of ``hil run``.

The status line fits the terminal (fields dropped by priority, alarms and mode first), is redrawn
in place and so never wraps into new lines; every alarm raised or cleared is a line of its own
above it; the log path is printed at start; progress is shown while waiting for the first fix.

The end-to-end tests run ``hil run --sim`` in a detached tmux session 80 columns wide (tall, so
nothing scrolls away) and read the screen with ``capture-pane``: skipped with the reason when tmux
is not installed (a Debian package: ``apt-get install -y tmux``).
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from hil.core.records import event
from hil.run.console import Status, alarm_lines, format_status, waiting_text
from support import wait_until

COLUMNS = 80
STATUS_MARK = "xte "   # a field of every status line at 80 columns (and of nothing else)


def busy_status(**changes) -> Status:
    values = dict(t_s=1234.5, leg=1, legs_total=3, distance_to_go_m=187.3, cross_track_m=-3.21,
                  rudder_cmd_deg=12.5, rudder_deg=11.9, speed_m_s=0.81,
                  alarms=("heading.frozen", "actuator.feedback_stale"), mode="midships",
                  awaiting_ack=True, last_transition="1200.0 s heading frozen: rudder midships")
    values.update(changes)
    return Status(**values)


@pytest.mark.parametrize("width", [20, 40, 60, 79, 100, 140, 400])
def test_status_line_fits_and_keeps_the_most_important_fields(width):
    line = format_status(busy_status(), width)
    assert 0 < len(line) <= width
    assert "\n" not in line
    assert line.startswith("MIDSHIPS")                      # the mode first, whatever the width
    if width >= 60:
        assert "ALARMS heading.frozen, actuator.feedback_stale" in line
    full = format_status(busy_status())
    fields = [field for field in full.split("  ") if field]
    kept = [field for field in fields if field in line]
    # what is shown is a prefix of the fields in priority order: nothing less important kept while
    # something more important went
    assert kept == fields[:len(kept)]


def test_status_line_of_a_quiet_run_at_80_columns():
    line = format_status(busy_status(alarms=(), mode="normal", awaiting_ack=False,
                                     last_transition=""), COLUMNS - 1)
    assert line.startswith("no alarms  leg 2/3  xte -3.21 m  0.81 m/s  rudder +12.5°")
    assert len(line) <= COLUMNS - 1


def test_waiting_for_a_fix_and_alarm_lines():
    counts = {"dgps": {"used": {"GPGGA": 3}, "rejected": {"GPGGA: no fix": 9}, "unused": {}}}
    text = waiting_text(3.2, counts, {"quality 1 (GPS)": 3})
    assert text == "waiting for a usable fix: 3 s, dgps heard 12 lines, quality 1 (GPS) ×3"
    records = [event(12.3, "error", "alarm.log.failed", "writing the log failed: [Errno 28]"),
               event(12.3, "debug", "log.failed", "observed"),             # the observation
               event(13.0, "info", "gateway.start", "not an alarm"),
               event(14.0, "info", "alarm.log.failed.cleared", "cleared after 1.7 s")]
    assert alarm_lines(records) == [
        "    12.3 s  alarm.log.failed: writing the log failed: [Errno 28]",
        "    14.0 s  alarm.log.failed.cleared: cleared after 1.7 s"]


# --- in tmux ------------------------------------------------------------------------------------

class Tmux:
    """A detached tmux session of COLUMNS × 200 running one command."""

    def __init__(self, command: str, cwd: Path) -> None:
        self.name = f"hil-console-{uuid.uuid4().hex[:8]}"
        subprocess.run(["tmux", "new-session", "-d", "-s", self.name, "-x", str(COLUMNS), "-y", "200",
                        "-c", str(cwd), f"{command}; echo EXIT=$?; sleep 600"], check=True)

    def screen(self) -> list[str]:
        """The pane's lines down to the last one used."""
        done = subprocess.run(["tmux", "capture-pane", "-p", "-t", self.name], capture_output=True,
                              text=True)
        lines = done.stdout.rstrip("\n").split("\n")
        while lines and not lines[-1].strip():
            lines.pop()
        return lines

    def status_lines(self) -> list[str]:
        return [line for line in self.screen() if STATUS_MARK in line]

    def keys(self, *keys: str) -> None:
        subprocess.run(["tmux", "send-keys", "-t", self.name, *keys], check=True)

    def close(self) -> None:
        subprocess.run(["tmux", "kill-session", "-t", self.name], capture_output=True)


@pytest.fixture
def tmux_run(tmp_path):
    if shutil.which("tmux") is None:
        pytest.skip("tmux is not installed (apt-get install -y tmux)")
    sessions = []

    def start(*args: str) -> Tmux:
        command = " ".join([sys.executable, "-m", "hil.cli", "run", "--sim", "--no-plots",
                            "--log", str(tmp_path / "run.mcap"), *args])
        session = Tmux(command, tmp_path)
        sessions.append(session)
        return session

    yield start
    for session in sessions:
        session.close()


@pytest.mark.realtime
def test_one_status_line_in_80_columns_for_20_s(tmux_run):
    session = tmux_run("--duration", "60")
    wait_until(lambda: session.status_lines(), "the status line", timeout_s=90.0)
    wait_until(lambda: any(line.startswith("log: ") for line in session.screen()),
               "the log path printed at start", timeout_s=5.0)
    height = len(session.screen())
    widths = set()
    end = time.monotonic() + 20.0
    while time.monotonic() < end:   # every look for 20 s: one status line, the screen's height the same
        screen = session.screen()
        statuses = [line for line in screen if STATUS_MARK in line]
        assert len(statuses) == 1, screen[-5:]
        assert len(screen) == height, screen[-5:]
        assert screen[-1] == statuses[0]
        widths.add(len(statuses[0]))
        time.sleep(0.5)   # the pace of looking, not a wait for an outcome
    assert max(widths) < COLUMNS
    session.keys("C-c")
    wait_until(lambda: any(line.startswith("EXIT=") for line in session.screen()), "the run's end")
    assert not any(line.startswith("alarm") or "ALARMS" in line for line in session.screen())


@pytest.mark.realtime
def test_alarms_are_lines_above_the_one_status_line(tmux_run, tmp_path):
    faults = tmp_path / "faults.toml"
    faults.write_text('[[fault]]\nkind = "gyro_dropout"\nstart_s = 8.0\nduration_s = 3.0\n')
    session = tmux_run("--duration", "25", "--faults", str(faults))

    def alarm_shown():
        return [line for line in session.screen() if "alarm.heading.missing:" in line]
    wait_until(alarm_shown, "the heading alarm printed as a line", timeout_s=120.0)
    wait_until(lambda: any("alarm.heading.missing.cleared" in line for line in session.screen()),
               "its clearing printed as a line", timeout_s=60.0)
    screen = session.screen()
    assert len([line for line in screen if STATUS_MARK in line]) == 1, screen[-8:]
    wait_until(lambda: any(line.startswith("EXIT=") for line in session.screen()), "the run's end",
               timeout_s=120.0)
    summary = "\n".join(session.screen())
    assert "alarms and failsafe actions:" in summary   # the summary lists them, as hil sim's does
