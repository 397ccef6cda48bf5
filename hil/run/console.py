"""The live status line of a real-time run and the terminal it is drawn on.

:class:`StatusLine` redraws :func:`format_status` of the run's latest :class:`Status` every
:data:`STATUS_PERIOD_S` on a thread of its own, so terminal writes never happen on the loop's
thread. With a terminal's input it puts the terminal in cbreak mode for the run (keys arrive one by
one, unechoed) and hands each key to the run: :data:`ACKNOWLEDGE_KEY` acknowledges the alarms.
"""
from __future__ import annotations

import os
import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TextIO

from hil.core.step import NORMAL, StepResult

STATUS_PERIOD_S = 0.5
"""How often the live status line is redrawn (s)."""
ACKNOWLEDGE_KEY = "a"
"""The key on the status line's terminal that acknowledges the alarms (SIGUSR1 on a headless run)."""


@dataclass
class Status:
    """What the live status line shows, refreshed every tick (read by the status thread)."""
    t_s: float = 0.0
    leg: int | None = None
    legs_total: int = 0
    distance_to_go_m: float | None = None
    cross_track_m: float | None = None
    rudder_cmd_deg: float = 0.0
    rudder_deg: float | None = None
    speed_m_s: float | None = None
    mode: str = NORMAL
    alarms: tuple[str, ...] = field(default_factory=tuple)
    awaiting_ack: bool = False
    last_transition: str = ""


def format_status(status: Status) -> str:
    """One line: leg, distance to go, cross-track, rudder, speed, alarms."""
    def number(value: float | None, spec: str, unit: str) -> str:
        return "--" if value is None else f"{value:{spec}}{unit}"

    leg = "--" if status.leg is None else f"{status.leg + 1}/{status.legs_total}"
    actual = "" if status.rudder_deg is None else f" (actual {status.rudder_deg:+.1f}°)"
    alarms = list(status.alarms) + ([status.mode] if status.mode != NORMAL else [])
    line = (f"t {status.t_s:7.1f} s  leg {leg}  to go {number(status.distance_to_go_m, '.1f', ' m')}"
            f"  xte {number(status.cross_track_m, '+.2f', ' m')}"
            f"  rudder {status.rudder_cmd_deg:+.1f}°{actual}"
            f"  speed {number(status.speed_m_s, '.2f', ' m/s')}"
            f"  alarms: {', '.join(alarms) if alarms else 'none'}")
    if status.last_transition:
        line += f"  | {status.last_transition}"
    if status.awaiting_ack:
        line += f"  | press {ACKNOWLEDGE_KEY} to acknowledge"
    return line


def status_of(t_s: float, result: StepResult, legs_total: int, rudder_deg: float | None,
              alarms: tuple[str, ...], awaiting_ack: bool, previous: Status) -> Status:
    """The status after the step at t_s (s): its guidance, command, mode and estimated speed, the
    measured rudder (deg, None without feedback), the alarms shown, and the last failsafe
    transition (kept from the previous status until a new one comes)."""
    guidance = result.guidance
    speed = None
    last_transition = previous.last_transition
    for record in result.records:
        if record.topic == "/estimate":
            speed = record.message["u_m_s"]
        elif record.topic == "/events" and record.message["name"].startswith("failsafe."):
            last_transition = f"{record.t_s:.1f} s {record.message['message']}"
    return Status(t_s=t_s, leg=None if guidance is None else guidance.leg, legs_total=legs_total,
                  distance_to_go_m=None if guidance is None else guidance.distance_to_waypoint_m,
                  cross_track_m=None if guidance is None else guidance.cross_track_m,
                  rudder_cmd_deg=result.command.rudder_cmd_deg, rudder_deg=rudder_deg,
                  speed_m_s=speed, mode=result.mode, alarms=alarms, awaiting_ack=awaiting_ack,
                  last_transition=last_transition)


class StatusLine:
    """Redraws :func:`format_status` on a terminal every STATUS_PERIOD_S, on a thread of its own
    (terminal writes never happen on the loop's thread). With ``keys`` (a terminal's input) and
    ``on_key``, each key pressed is handed to on_key (the terminal in cbreak mode meanwhile)."""

    def __init__(self, stream: TextIO, snapshot: Callable[[], Status], *,
                 keys: TextIO | None = None, on_key: Callable[[str], None] | None = None) -> None:
        self._stream = stream
        self._snapshot = snapshot
        self._keys = keys if on_key is not None else None
        self._on_key = on_key
        self._terminal_mode: list | None = None
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name="status-line", daemon=True)

    def start(self) -> StatusLine:
        if self._keys is not None:
            self._terminal_mode = _cbreak(self._keys)
            if self._terminal_mode is None:
                self._keys = None
        self._thread.start()
        return self

    def _run(self) -> None:
        if self._keys is None:
            while not self._stopping.wait(STATUS_PERIOD_S):
                self._draw()
            return
        next_draw_s = time.monotonic() + STATUS_PERIOD_S
        while not self._stopping.is_set():
            try:
                readable, _, _ = select.select([self._keys], [], [],
                                               max(0.0, next_draw_s - time.monotonic()))
                if readable:
                    key = os.read(self._keys.fileno(), 1).decode("ascii", errors="replace")
                    if key:
                        self._on_key(key)
            except (OSError, ValueError):  # the terminal went away: keep drawing, stop reading
                self._keys = None
                self._run()
                return
            if time.monotonic() >= next_draw_s:
                self._draw()
                next_draw_s = time.monotonic() + STATUS_PERIOD_S

    def _draw(self) -> None:
        try:
            self._stream.write("\r\x1b[K" + format_status(self._snapshot()))
            self._stream.flush()
        except (OSError, ValueError):  # the terminal went away: nothing to show it on
            self._stopping.set()

    def stop(self) -> None:
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join(1.0)
            self._draw()
        if self._terminal_mode is not None:
            _restore_terminal(self._terminal_mode)
            self._terminal_mode = None
            try:
                self._stream.write("\n")
                self._stream.flush()
            except (OSError, ValueError):
                pass


def _cbreak(keys: TextIO) -> list | None:
    """Put a terminal in cbreak mode (keys arrive one by one, unechoed); return how to restore it,
    or None when it is not a terminal."""
    try:
        import termios
        import tty

        if not keys.isatty():
            return None
        saved = termios.tcgetattr(keys.fileno())
        tty.setcbreak(keys.fileno())
        return [keys.fileno(), saved]
    except (ImportError, OSError, ValueError):
        return None


def _restore_terminal(mode: list) -> None:
    import termios

    try:
        termios.tcsetattr(mode[0], termios.TCSADRAIN, mode[1])
    except (OSError, ValueError):
        pass
