"""Helpers the end-to-end tests share: `hil` in a subprocess, bounded waits (never fixed sleeps) and
free loopback ports."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
"""The source tree these tests belong to."""
CLI_TIMEOUT_S = 600.0
"""How long (s) one `hil` command may take before the test fails (a loaded 2-core machine)."""


def hil_env(**extra: str) -> dict[str, str]:
    """A clean environment for a `hil` subprocess: this tree's code first (not whichever copy the
    venv has installed), matplotlib without a display, and nothing else of the shell that runs the
    tests (HOME kept, for matplotlib's cache); extra adds or overrides variables."""
    env = {"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}
    if "HOME" in os.environ:
        env["HOME"] = os.environ["HOME"]
    env.update(extra)
    return env


def hil(*args: str, cwd: Path = ROOT, timeout_s: float = CLI_TIMEOUT_S,
        env: dict[str, str] | None = None, **kwargs) -> subprocess.CompletedProcess:
    """`python -m hil.cli ARGS` run to its end in cwd: its exit status and its stdout and stderr as
    text. kwargs go to subprocess.run (input=..., say)."""
    return subprocess.run([sys.executable, "-m", "hil.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout_s, env=env or hil_env(), **kwargs)


def hil_popen(*args: str, cwd: Path = ROOT, env: dict[str, str] | None = None,
              **kwargs) -> subprocess.Popen:
    """`python -m hil.cli ARGS` started in cwd and left running (stdout and stderr pipes of text,
    stdin closed, unless kwargs say otherwise): for the long-running commands a test acts on."""
    options = dict(stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                   text=True)
    options.update(kwargs)
    return subprocess.Popen([sys.executable, "-m", "hil.cli", *args], cwd=cwd, env=env or hil_env(),
                            **options)


def wait_until(predicate: Callable[[], object], what: str, timeout_s: float = 30.0,
               poll_s: float = 0.01) -> None:
    """Poll until predicate() is true, every poll_s; fail naming what was awaited after timeout_s
    (a bound for a loaded 2-core machine, not a timing assertion)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(poll_s)


def wait_run_time(boat, seconds: float, what: str, timeout_s: float = 60.0) -> None:
    """Wait until a real-time run (hil.run.boat.BoatRun) has sailed `seconds` more on its own clock
    (its status line's t_s): progress of the run itself, however slowly a loaded machine ticks."""
    start_s = boat.status().t_s
    wait_until(lambda: boat.status().t_s >= start_s + seconds, what, timeout_s)


@contextmanager
def standins_running(mission, plan) -> Iterator:
    """hil.run.standins.StandinDevices of plan started, their plant sailing in a thread of its own;
    on the way out they are closed and the plant's thread is joined."""
    from hil.run.standins import StandinDevices

    standins = StandinDevices(mission, plan)
    standins.start()
    plant = threading.Thread(target=standins.run, kwargs={"manage_gc": False}, daemon=True)
    plant.start()
    try:
        yield standins
    finally:
        standins.close()
        plant.join(5.0)


def run_beside(boat, operator: Callable[[], None], duration_s: float, join_s: float = 30.0):
    """boat.run(duration_s=...) while operator() acts on the run from a thread of its own (given
    join_s to finish once the run has ended); the run's result."""
    thread = threading.Thread(target=operator, daemon=True)
    thread.start()
    try:
        return boat.run(duration_s=duration_s)
    finally:
        thread.join(join_s)


def free_port(kind: int) -> int:
    """A port on 127.0.0.1 that was free a moment ago (kind: socket.SOCK_DGRAM or SOCK_STREAM)."""
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]

# A 60 m leg north at 0.8 m/s, the boat starting 3 m to starboard of it (cross-track +3 m): the
# end-to-end tests' mission (boat, ground station, viewers), short enough to sail in real time.
SHORT_LEG_MISSION = """
[mission]
name = "short-leg"
origin_lat_deg = 53.5960
origin_lon_deg = 19.5630
rate_hz = 10.0
max_duration_s = 120.0

[route]
leg_speeds_m_s = [0.8]

[[route.waypoint]]
north_m = 0.0
east_m = 0.0
acceptance_radius_m = 10.0

[[route.waypoint]]
north_m = 60.0
east_m = 0.0
acceptance_radius_m = 10.0

[sim]
seed = 7

[sim.initial]
north_m = 0.0
east_m = 3.0
psi_deg = 0.0
u_m_s = 0.8
"""


class LinkRecorder:
    """The on_message / on_event / on_command callbacks of a MAVLink link or stand-in, recorded
    with their arrival times (monotonic) and safe across the link's threads."""

    def __init__(self, initial_command: tuple[float, float] | None = None) -> None:
        """initial_command: what last_command() gives before any (a vehicle at trim: (0.0, 0.0))."""
        self.lock = threading.Lock()
        self.messages: list[tuple[str, float, dict]] = []
        self.events: list[tuple[float, str, str, str]] = []   # (arrival s, level, name, message)
        self.commands: list[tuple[float, float]] = [] if initial_command is None else [initial_command]

    def on_message(self, direction: str, t_s: float, fields: dict) -> None:
        with self.lock:
            self.messages.append((direction, t_s, fields))

    def on_event(self, level: str, name: str, message: str) -> None:
        with self.lock:
            self.events.append((time.monotonic(), level, name, message))

    def on_command(self, rudder_deg: float, propeller: float) -> None:
        with self.lock:
            self.commands.append((rudder_deg, propeller))

    def event_names(self) -> list[str]:
        with self.lock:
            return [name for _, _, name, _ in self.events]

    def event_text(self, name: str) -> str:
        """The message of the first event of this name."""
        with self.lock:
            return next(text for _, _, n, text in self.events if n == name)

    def first(self, name: str) -> float | None:
        """When the first event of this name arrived (monotonic s), None before."""
        with self.lock:
            return next((t for t, _, n, _ in self.events if n == name), None)

    def of_type(self, direction: str, mtype: str) -> list[tuple[float, dict]]:
        with self.lock:
            return [(t, f) for d, t, f in self.messages
                    if d == direction and f["mavpackettype"] == mtype]

    def out(self, mtype: str) -> list[dict]:
        return [fields for _, fields in self.of_type("out", mtype)]

    def last_command(self) -> tuple[float, float] | None:
        with self.lock:
            return self.commands[-1] if self.commands else None
