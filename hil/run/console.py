"""The live status line of a real-time run and the terminal it is drawn on.

:class:`StatusLine` redraws :func:`format_status` of the run's latest :class:`Status` every
:data:`STATUS_PERIOD_S` on a thread of its own, so terminal writes never happen on the loop's
thread. The line always fits the terminal (``shutil.get_terminal_size`` of the stream, re-read at
every redraw): fields are dropped by priority (:data:`FIELD_PRIORITY`: failsafe mode and alarms
first, then leg, cross-track, speed, rudder, distance to go, time), and it is redrawn in place
(carriage return, clear to end of line), never wider than the terminal, so it never wraps into a
new line. Notices (:meth:`StatusLine.say`: the log path and live URL at start, every alarm raised
or cleared) are printed as lines of their own above it. With a terminal's input it puts the
terminal in cbreak mode for the run (keys arrive one by one, unechoed) and hands each key to the
run: :data:`ACKNOWLEDGE_KEY` acknowledges the alarms.
"""
from __future__ import annotations

import os
import select
import shutil
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import TextIO

from hil.core.records import LOG_LEVEL, Record
from hil.core.step import NORMAL, StepResult

STATUS_PERIOD_S = 0.5
"""How often the live status line is redrawn (s)."""
ACKNOWLEDGE_KEY = "a"
"""The key on the status line's terminal that acknowledges the alarms (SIGUSR1 on a headless run)."""
FIELD_PRIORITY = ("mode", "alarms", "waiting", "ack", "leg", "xte", "speed", "rudder", "to_go", "t",
                  "transition")
"""The status line's fields, most important first: on a narrow terminal the last ones go first.
They are shown in this order too, so what matters most is always at the left."""
FALLBACK_COLUMNS = 80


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
    waiting: str = ""   # "waiting for a usable fix: ..." until the first fix is used, else ""


def status_fields(status: Status) -> dict[str, str]:
    """Each field of the status line as text, by the names of FIELD_PRIORITY (empty: not shown)."""
    def number(value: float | None, spec: str, unit: str) -> str:
        return "--" if value is None else f"{value:{spec}}{unit}"

    actual = "" if status.rudder_deg is None else f" ({status.rudder_deg:+.1f}°)"
    return {
        "mode": "" if status.mode == NORMAL else status.mode.upper(),
        "alarms": f"ALARMS {', '.join(status.alarms)}" if status.alarms else "no alarms",
        "waiting": status.waiting,
        "ack": f"press {ACKNOWLEDGE_KEY} to acknowledge" if status.awaiting_ack else "",
        "leg": "leg --" if status.leg is None else f"leg {status.leg + 1}/{status.legs_total}",
        "xte": f"xte {number(status.cross_track_m, '+.2f', ' m')}",
        "speed": number(status.speed_m_s, ".2f", " m/s"),
        "rudder": f"rudder {status.rudder_cmd_deg:+.1f}°{actual}",
        "to_go": f"to go {number(status.distance_to_go_m, '.1f', ' m')}",
        "t": f"t {status.t_s:.1f} s",
        "transition": f"| {status.last_transition}" if status.last_transition else "",
    }


def format_status(status: Status, width: int | None = None) -> str:
    """One line of at most width characters (None: all of it): the fields of FIELD_PRIORITY, the
    most important ones that fit, in that order; a first field longer than the line is cut with
    an ellipsis."""
    texts = [text for text in (status_fields(status)[name] for name in FIELD_PRIORITY) if text]
    if width is None:
        return "  ".join(texts)
    line = ""
    for text in texts:
        candidate = f"{line}  {text}" if line else text
        if len(candidate) > width:
            break
        line = candidate
    if not line and texts:
        line = texts[0][:max(width - 1, 0)] + "…" if width > 0 else ""
    return line


def terminal_width(stream: TextIO) -> int:
    """The columns of the terminal the stream writes to (its own size, else the environment's
    COLUMNS or the controlling terminal's, as shutil.get_terminal_size finds them)."""
    try:
        return os.get_terminal_size(stream.fileno()).columns or FALLBACK_COLUMNS
    except (AttributeError, OSError, ValueError):
        return shutil.get_terminal_size((FALLBACK_COLUMNS, 24)).columns or FALLBACK_COLUMNS


def waiting_text(t_s: float, sentences: Mapping[str, Mapping[str, Mapping[str, int]]],
                 refused_detail: Mapping[str, int]) -> str:
    """Progress while no fix has been used: "waiting for a usable fix: 3 s, dgps heard 12 lines,
    quality 1 (GPS) ×4". sentences: hil.run.intake.Intake.counts; refused_detail: the DGPS gate's
    refusals by reason (hil.core.plausibility GateState.detail)."""
    dgps = sentences.get("dgps", {})
    heard = sum(sum(counter.values()) for counter in dgps.values())
    text = f"waiting for a usable fix: {t_s:.0f} s, dgps heard {heard} lines"
    if refused_detail:
        reason, count = max(refused_detail.items(), key=lambda item: item[1])
        text += f", {reason} ×{count}"
    return text


def alarm_lines(records: Iterable[Record]) -> list[str]:
    """The terminal's line for each alarm raised or cleared and each failsafe transition among a
    tick's records: "  12.3 s  alarm.log.failed: writing the log failed: [Errno 28] ..."."""
    lines = []
    for record in records:
        if record.topic != "/events":
            continue
        name = record.message["name"]
        if (name.startswith(("alarm.", "failsafe."))
                and record.message.get("level", 0) > LOG_LEVEL["debug"]):
            lines.append(f"{record.t_s:8.1f} s  {name}: {record.message['message']}")
    return lines


def status_of(t_s: float, result: StepResult, legs_total: int, rudder_deg: float | None,
              alarms: tuple[str, ...], awaiting_ack: bool, previous: Status,
              waiting: str = "") -> Status:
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
                  last_transition=last_transition, waiting=waiting)


class StatusLine:
    """Redraws :func:`format_status` on a terminal every STATUS_PERIOD_S, on a thread of its own
    (terminal writes never happen on the loop's thread), fitted to the terminal's width at every
    redraw; :meth:`say` puts a notice on a line of its own above it. With ``keys`` (a terminal's
    input) and ``on_key``, each key pressed is handed to on_key (the terminal in cbreak mode
    meanwhile)."""

    def __init__(self, stream: TextIO, snapshot: Callable[[], Status], *,
                 keys: TextIO | None = None, on_key: Callable[[str], None] | None = None) -> None:
        self._stream = stream
        self._snapshot = snapshot
        self._keys = keys if on_key is not None else None
        self._on_key = on_key
        self._terminal_mode: list | None = None
        self._notices: deque[str] = deque()
        self._drawn = False  # a status line is on the screen (a notice first clears it)
        self._write_lock = threading.Lock()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name="status-line", daemon=True)

    def start(self) -> StatusLine:
        if self._keys is not None:
            self._terminal_mode = _cbreak(self._keys)
            if self._terminal_mode is None:
                self._keys = None
        self._thread.start()
        return self

    def say(self, text: str) -> None:
        """A notice on a line of its own above the status line (any thread; cheap: drawn by the
        status thread at its next redraw, or at once before it has started or after it stopped)."""
        self._notices.append(text)
        if not self._thread.is_alive():
            self._draw(status=False)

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

    def _draw(self, status: bool = True) -> None:
        """The waiting notices, each on its own line, then (status) the status line in place."""
        with self._write_lock:
            try:
                text = ""
                while self._notices:
                    text += "\r\x1b[K" + self._notices.popleft() + "\n"
                if status:
                    width = terminal_width(self._stream) - 1  # the last column would wrap on some
                    text += "\r\x1b[K" + format_status(self._snapshot(), width)
                elif self._drawn and text:
                    text += "\r\x1b[K"
                if text:
                    self._stream.write(text)
                    self._stream.flush()
                    self._drawn = status or self._drawn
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
