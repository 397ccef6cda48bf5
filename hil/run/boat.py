"""The real-time run: the gateway step fed by real devices, on the boat or against the stand-ins.

Wiring (hil.run.lockstep's, with transports in place of the simulator)::

    LineReader threads ──(run-clock stamp, line)──► inbox ─┐
    MAVLink link thread ──latest_state()─────────────────┐ │  each tick, on the loop's thread:
                                                          ▼ ▼  intake → step → link.send_command
    RealtimeLoop (mission.rate_hz, absolute deadlines) ──────► records ─► AsyncLogWriter ─► MCAP

Run clock: t = monotonic − t₀ (s), quantized to whole ns (hil.core.records.quantize_s) everywhere it
enters the step, and mapped to epoch time by :func:`epoch_ns_at` (metadata ``run.epoch_ns``), so
replay (hil.replay.gateway) feeds the step bit-identical inputs.

Tick k at run time t_k (the clock read when the tick starts, after its deadline): every line
stamped in (t_{k−1}, t_k] is decoded by the intake (on this thread: the intake is not thread-safe)
and handed to ``Gateway.step(t_k, samples)`` with the newest actuator feedback stamped in that
interval, exactly the rule replay applies to the log. A line stamped later waits for the next tick.
A line whose stamp is not after t_{k−1} although it reached the inbox after tick k−1 drained it (a
race of microseconds between a reader thread and the loop) is re-stamped 1 ns after t_{k−1} and
counted (``restamped``), so the rule holds without exception. The step's command goes to
``MavlinkActuatorLink.send_command`` (which only stores it: no I/O on the loop's thread).

Ground station (hil.run.groundstation): every alarm raise and clear on /events also goes out on the
actuator link as STATUSTEXT, and the track state (cross-track, distance to waypoint, leg, failsafe
mode) as NAMED_VALUE_FLOAT at 1 Hz, for a ground station connected to the autopilot.

Logged: the step's records, ``/loop`` per tick (``latency_s`` = start − deadline, ``exec_s``,
``overrun``), ``/mavlink/in`` and ``/mavlink/out`` (every message) and ``/mavlink/in/<TYPE>``,
``/mavlink/out/<TYPE>`` (the same, per type: drivers/mavlink_schema.py), and on ``/events`` the
drivers' events (``dgps.lost``, ``dgps.reopened``, ``mavlink.link_lost`` ...), the run's own
(``gateway.start``, ``gateway.live``, ``gateway.scheduling``, ``gateway.stop``) and the alarms of
the first failsafes beyond the step's (which handles DGPS and heading loss from the sample times):

- ``failsafe.transport_lost`` / ``failsafe.transport_reopened``: a sensor's port, pty or socket
  failed; its reader reopens it with back-off while the loop goes on (the step's timeouts then
  decide between dead reckoning, holding heading and midships);
- the link's own alarms (drivers.mavlink_link: ``actuator.link_lost`` when no vehicle heartbeat
  came for the devices file's link_timeout_s, ``actuator.disarmed``, ``actuator.wrong_mode``,
  ``actuator.feedback_missing`` ...) are values the link holds; each tick hil.run.link_alarms hands
  them to the step's alarm matrix, which raises them under the same names
  (``alarm.actuator.disarmed``: stop; hil.core.alarms says which stop) and clears each when the
  link's clears. The link keeps sending and reopens its transport by itself;
- stop (SIGINT, SIGTERM, the duration, the last waypoint): rudder midships and propeller stop are
  commanded, the link repeats them until its feedback confirms them (at most 1 s), releases the
  RC overrides and closes, then the readers and the log are closed, so the log holds it all.

Live view (``live=(host, port)``): the log writer thread also hands every record to the live view's
process (hil/log/liveprocess.py), which serves it over the Foxglove WebSocket protocol.

Timing policy: after start-up the loop thread asks for SCHED_FIFO (devices file
``loop.realtime_priority``) and, when granted, puts the run's helper threads (readers, link, log
writer, status line) on SCHED_FIFO one priority below: otherwise a helper holding the GIL can be
preempted by another process while the loop waits for the GIL (a priority inversion). The
interpreter's thread switch interval is lowered from 5 ms to :data:`SWITCH_INTERVAL_S`, because a
helper thread holding the GIL (the log writer serializing JSON) otherwise delays the loop's wake-up
by up to the switch interval. Both are undone for the loop thread when the run ends.
"""
from __future__ import annotations

import dataclasses
import os
import select
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from drivers.mavlink_link import MavlinkActuatorLink
from drivers.mavlink_schema import message_body
from drivers.transport import LineReader
from hil.config.devices import Devices
from hil.run.groundstation import GroundStationFeed
from hil.run.intake import Intake
from hil.run.link_alarms import observe_link_alarms
from hil.log.contract import DEVICE_RUN_TOPICS, MAVLINK_PREFIXES
from hil.log.live import LiveError, Tee
from hil.log.liveprocess import LiveProcess
from hil.log.mcaplog import McapLog
from hil.config.mission import Mission
from hil.run.health import OverrunStreak, RunHealth
from hil.run.realtime import AsyncLogWriter, RealtimeLoop, request_realtime_priority
from hil.core.records import Record, event, quantize_s
from hil.log.runmeta import run_metadata
from hil.base.samples import ActuatorState, Sample
from hil.core.step import NORMAL, Gateway, StepResult

SWITCH_INTERVAL_S = 0.0005
"""GIL switch interval during a run (s): a waiting loop thread gets the GIL within this."""
STATUS_PERIOD_S = 0.5
"""How often the live status line is redrawn (s)."""
ACKNOWLEDGE_KEY = "a"
"""The key on the status line's terminal that acknowledges the alarms (SIGUSR1 on a headless run)."""

_ONE_NS = 1e-9


LIVE_MAVLINK_TYPES = ("HEARTBEAT", "RC_CHANNELS_OVERRIDE", "COMMAND_LONG", "SET_ACTUATOR_CONTROL_TARGET",
                      "PARAM_REQUEST_READ", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS", "COMMAND_ACK",
                      "PARAM_VALUE", "STATUSTEXT")
"""MAVLink types the actuator link sends, and those ArduPilot Rover and the stand-in vehicle answer
with: their /mavlink/in/<TYPE> and /mavlink/out/<TYPE> channels are advertised to the live view from
the start. foxglove-sdk 0.30.3 refuses a viewer's subscription to a channel created while the viewer
is connected ("Unknown channel ID"), for good, once in a few runs; a type outside this list is
still served, created when it first arrives."""
LIVE_TOPICS = DEVICE_RUN_TOPICS + tuple(prefix + name for prefix in MAVLINK_PREFIXES
                                        for name in LIVE_MAVLINK_TYPES)


def epoch_ns_at(monotonic_s: float) -> int:
    """Epoch time (ns) of an instant on the monotonic clock: the run clock's t = 0 in the log."""
    return time.time_ns() - round((time.monotonic() - monotonic_s) * 1e9)


def after(t_s: float) -> float:
    """The first whole nanosecond after a quantized run-clock time."""
    return (round(t_s * 1e9) + 1) / 1e9


@dataclass(frozen=True)
class BoatRunResult:
    """How a real-time run went. Times on the run clock (s); counts since start."""
    log_path: Path
    run_seconds: float
    ticks: int
    overruns: int
    skipped_deadlines: int
    max_latency_s: float
    max_exec_s: float
    finished: bool
    legs_completed: int
    legs_total: int
    stopped_by: str
    dropped_records: int
    restamped: int
    rejected: dict[str, int]
    scheduling: str
    sentences: dict = field(default_factory=dict)      # hil.run.intake.Intake.summary()
    plausibility: dict = field(default_factory=dict)   # hil.core.plausibility.Plausibility.counts()
    no_fix_reason: str | None = None                   # set when the DGPS never gave a usable fix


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

    def start(self) -> "StatusLine":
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


class BoatRun:
    """One mission sailed in real time with the devices of a devices file (see the module docstring).

    ``status``: a text stream to draw the live status line on (None: no status line).
    ``metadata``: extra MCAP metadata records merged into hil.log.runmeta's.
    ``keys``: a terminal's input; with a status line, the key ACKNOWLEDGE_KEY acknowledges alarms.
    """

    def __init__(self, mission: Mission, devices: Devices, log_path: str | Path, *,
                 mode: str = "boat", status: TextIO | None = None,
                 metadata: dict[str, dict[str, str]] | None = None,
                 clock: Callable[[], float] = time.monotonic, keys: TextIO | None = None,
                 live: tuple[str, int] | None = None) -> None:
        """live: (host, port) to serve the log's channels on over the Foxglove WebSocket protocol."""
        self.live = live
        self.live_port: int | None = None
        self.mission = mission
        self.devices = devices
        self.log_path = Path(log_path)
        self.mode = mode
        self._status_stream = status
        self._extra_metadata = metadata or {}
        self._clock = clock
        self._t0 = clock()
        self._gateway = Gateway(mission)
        self._intake = Intake(devices.roles)
        self._readers: list[LineReader] = []
        self._inbox: deque[tuple[str, float, bytes]] = deque()
        self._pending: list[tuple[str, float, bytes]] = []
        self._last_tick_s = -1.0
        self._tick_s = 0.0
        self._last_state: ActuatorState | None = None
        self._loop: RealtimeLoop | None = None
        self._stop_reason: str | None = None
        self._alarms: dict[str, str] = {}
        self._alarm_lock = threading.Lock()
        self._status = Status(legs_total=mission.route.legs_total)
        self._writer: AsyncLogWriter | None = None
        self._ground: GroundStationFeed | None = None  # alarms and track state to the GCS, once linked
        self._health: RunHealth | None = None
        self._overruns = OverrunStreak(mission.failsafe.overrun_streak)
        self._overrun_cause: str | None = None
        self._ack_request: str | None = None
        self._last_transition = ""
        self._keys = keys  # the terminal whose key ACKNOWLEDGE_KEY acknowledges (with a status line)
        self.restamped = 0
        self.finished = False
        self._sentences: dict = {}
        self._no_fix_reason: str | None = None

    # -- clock, events, alarms (any thread) ----------------------------------------------------
    def run_clock(self) -> float:
        """Seconds since the run was made, on the monotonic clock."""
        return self._clock() - self._t0

    def _log_event(self, level: str, name: str, message: str) -> None:
        if self._writer is not None:
            record = event(quantize_s(self.run_clock()), level, name, message)
            self._writer.put(record)
            if self._ground is not None:
                self._ground.events((record,))

    def _on_driver_event(self, level: str, name: str, message: str) -> None:
        device, _, kind = name.partition(".")
        self._log_event(level, name, message)
        if device == "mavlink":
            return  # the link's alarms, its loss included, are values (hil.run.link_alarms)
        if kind == "lost":
            self._raise_alarm(device, "failsafe.transport_lost",
                              f"{device} transport lost, reopening: {message}")
        elif kind == "reopened":
            self._clear_alarm(device, "failsafe.transport_reopened", f"{device}: {message}")
        elif kind == "open_failed":
            self._raise_alarm(device, "failsafe.transport_lost", f"{device} not open: {message}")
        elif kind == "opened":
            self._clear_alarm(device, "failsafe.transport_reopened", f"{device}: {message}")

    def _raise_alarm(self, device: str, name: str, message: str) -> None:
        with self._alarm_lock:
            if device in self._alarms:
                return
            self._alarms[device] = name
        self._log_event("error", name, message)

    def _clear_alarm(self, device: str, name: str, message: str) -> None:
        with self._alarm_lock:
            if self._alarms.pop(device, None) is None:
                return
        self._log_event("info", name, message)

    @property
    def link_health(self):
        """The actuator link's drivers.mavlink_link.LinkHealth (None before the run starts)."""
        link = getattr(self, "_link", None)
        return None if link is None else link.health()

    @property
    def alarms(self) -> tuple[str, ...]:
        """Devices whose transport is lost now (dgps, gyro: failsafe.transport_lost); the actuator
        link's alarms, its loss included, are the step's (hil.run.link_alarms)."""
        with self._alarm_lock:
            return tuple(sorted(self._alarms))

    def status(self) -> Status:
        return self._status

    def acknowledge(self, who: str = "operator") -> None:
        """The operator acknowledges the alarms (any thread or a signal handler): handed to the
        step at the next tick."""
        self._ack_request = who

    def _on_key(self, key: str) -> None:
        if key.lower() == ACKNOWLEDGE_KEY:
            self.acknowledge(f"key {ACKNOWLEDGE_KEY!r} on the status line")

    def _feed_alarms(self, t_tick: float) -> None:
        """What the run observes outside the step, handed to its alarm matrix."""
        gateway = self._gateway
        if self._ack_request is not None:
            who, self._ack_request = self._ack_request, None
            gateway.acknowledge(t_tick, who)
        gateway.observe("loop.overrun_streak", self._overrun_cause)
        if self._health is not None:
            for name, cause in self._health.causes.items():
                gateway.observe(name, cause)
        observe_link_alarms(gateway.observe, self._link.active_alarms())

    # -- driver callbacks (their threads: quick, thread-safe) ----------------------------------
    def _line_sink(self, source: str) -> Callable[[float, bytes], None]:
        inbox = self._inbox

        def on_line(t_s: float, line: bytes) -> None:
            inbox.append((source, quantize_s(t_s), line))  # deque.append is atomic
        return on_line

    def _on_mavlink(self, direction: str, t_s: float, fields: dict[str, Any]) -> None:
        if self._writer is not None:
            # the same body on the one topic of every type and on the type's own (its schema's form)
            body, t_s = message_body(fields), quantize_s(t_s)
            self._writer.put(Record(f"/mavlink/{direction}", t_s, body))
            self._writer.put(Record(f"/mavlink/{direction}/{body['mavpackettype']}", t_s, body))

    # -- the tick (the loop's thread) ----------------------------------------------------------
    def _take_lines(self, t_tick: float, samples: list[Sample]) -> None:
        floor = self._last_tick_s
        inbox, fresh = self._inbox, []
        while inbox:
            source, t_s, line = inbox.popleft()
            if t_s <= floor:
                t_s = after(floor)
                self.restamped += 1
            fresh.append((source, t_s, line))
        waiting = []
        for source, t_s, line in self._pending + fresh:
            if t_s > t_tick:
                waiting.append((source, t_s, line))
                continue
            sample, records = self._intake.receive(source, t_s, line)
            self._writer.put_all(records)
            if sample is not None:
                samples.append(sample)
        self._pending = waiting

    def _take_feedback(self, t_tick: float, samples: list[Sample]) -> None:
        state = self._link.latest_state()
        if state is None or state is self._last_state:
            return
        t_s = quantize_s(state.t_s)
        if t_s <= self._last_tick_s:
            t_s = after(self._last_tick_s)
            self.restamped += 1
        if t_s <= t_tick:
            samples.append(ActuatorState(t_s, state.rudder_deg, state.propeller))
            self._last_state = state

    def _tick(self, _k: int, _deadline_s: float) -> None:
        t_tick = quantize_s(self.run_clock())
        samples: list[Sample] = []
        self._take_lines(t_tick, samples)
        self._take_feedback(t_tick, samples)
        self._feed_alarms(t_tick)
        result = self._gateway.step(t_tick, samples)
        self._link.send_command(result.command.rudder_cmd_deg, result.command.propeller_cmd)
        self._writer.put_all(result.records)
        self._writer.put_all(self._intake.after_tick(t_tick, self._gateway.plausibility,
                                                     self._framing))
        self._last_tick_s = self._tick_s = t_tick
        self._status = status = self._status_of(t_tick, result)
        self._ground.events(result.records)
        self._ground.track(t_tick, status.leg, status.cross_track_m, status.distance_to_go_m, status.mode)
        if result.finished and not self.finished:
            self.finished = True
            self.stop("finished")

    def _framing(self) -> dict[str, dict[str, int]]:
        """The line readers' dropped-byte counts, by source (for /diagnostics)."""
        return {reader.name: dataclasses.asdict(reader.stats) for reader in self._readers}

    def _status_of(self, t_tick: float, result: StepResult) -> Status:
        guidance = result.guidance
        speed = None
        for record in result.records:
            if record.topic == "/estimate":
                speed = record.message["u_m_s"]
            elif record.topic == "/events" and record.message["name"].startswith("failsafe."):
                self._last_transition = f"{record.t_s:.1f} s {record.message['message']}"
        state = self._last_state
        return Status(t_s=t_tick, leg=None if guidance is None else guidance.leg,
                      legs_total=self.mission.route.legs_total,
                      distance_to_go_m=None if guidance is None else guidance.distance_to_waypoint_m,
                      cross_track_m=None if guidance is None else guidance.cross_track_m,
                      rudder_cmd_deg=result.command.rudder_cmd_deg,
                      rudder_deg=None if state is None else state.rudder_deg,
                      speed_m_s=speed, mode=result.mode,
                      alarms=self.alarms + self._gateway.alarms.names,
                      awaiting_ack=self._gateway.alarms.awaiting_ack,
                      last_transition=self._last_transition)

    def _on_tick_stats(self, k: int, _deadline_s: float, latency_s: float, exec_s: float,
                       overrun: bool) -> None:
        self._overrun_cause = self._overruns.tick(overrun)
        self._writer.put(Record("/loop", self._tick_s, {"tick": k, "latency_s": latency_s,
                                                        "exec_s": exec_s, "overrun": overrun}))

    # -- the run -------------------------------------------------------------------------------
    def stop(self, reason: str = "stop") -> None:
        """End the run at the next tick (any thread, or a signal handler)."""
        if self._stop_reason is None:
            self._stop_reason = reason
        if self._loop is not None:
            self._loop.stop()

    def run(self, duration_s: float | None = None) -> BoatRunResult:
        """Sail until stop(), the last waypoint or duration_s (s); always closes the log properly."""
        epoch_ns = epoch_ns_at(self._t0)
        metadata = run_metadata(self.mission, self.mode, epoch_ns)
        metadata["devices"] = {"source_path": self.devices.source_path,
                               "toml": self.devices.source_text}
        metadata.update(self._extra_metadata)
        durability = self.devices.log
        log: McapLog | Tee = McapLog(self.log_path, metadata, epoch_ns=epoch_ns,
                                     chunk_s=durability.chunk_s,
                                     reorder_window_s=durability.reorder_window_s,
                                     fsync_period_s=durability.fsync_period_s)
        if self.live is not None:  # served by the writer thread, never the loop's (hil/log/live.py)
            try:
                server = LiveProcess(*self.live, epoch_ns=epoch_ns, topics=LIVE_TOPICS)
            except LiveError:
                log.close()
                raise
            self.live_port = server.port
            log = Tee(log, server)
        self._writer = AsyncLogWriter(log, max_records=self.devices.loop.log_queue_records)
        self._log_event("info", "gateway.start",
                        f"mission {self.mission.name} at {self.mission.rate_hz:g} Hz, {self.mode}: "
                        f"dgps {self.devices.dgps.endpoint}, gyro {self.devices.gyro.endpoint}, "
                        f"actuators {self.devices.actuators.endpoint}")
        if self.live_port is not None:
            self._log_event("info", "gateway.live", f"live view (Foxglove WebSocket) on "
                                                    f"ws://{self.live[0]}:{self.live_port}")
        readers = self._readers = [
            LineReader(device.endpoint, device.name, self._line_sink(device.name),
                       self._on_driver_event, clock=self.run_clock,
                       allowed_senders=device.allowed_senders)
            for device in self.devices.nmea]
        actuators = self.devices.actuators
        self._link = MavlinkActuatorLink(actuators.endpoint, actuators.calibration, self._on_mavlink,
                                         self._on_driver_event, clock=self.run_clock,
                                         **actuators.link_options())
        self._ground = GroundStationFeed(self._link)
        status_line = (StatusLine(self._status_stream, self.status, keys=self._keys,
                                  on_key=self._on_key)
                       if self._status_stream is not None else None)
        self._health = RunHealth(self._writer, self.log_path, self.mission.failsafe,
                                 clock=self.run_clock)
        stats = None
        previous_switch = sys.getswitchinterval()
        try:
            for reader in readers:
                reader.start()
            self._link.start()
            self._health.start()
            if status_line is not None:
                status_line.start()
            self._loop = RealtimeLoop(self.mission.rate_hz, self._tick, self._on_tick_stats,
                                      clock=self._clock)
            scheduling = self._ask_scheduling()
            sys.setswitchinterval(SWITCH_INTERVAL_S)
            if self._stop_reason is None:
                stats = self._loop.run(duration_s)
        finally:
            sys.setswitchinterval(previous_switch)
            _back_to_sched_other()
            self._shut_down(readers, status_line)
        return BoatRunResult(
            log_path=self.log_path, run_seconds=self._tick_s, ticks=stats.ticks if stats else 0,
            overruns=stats.overruns if stats else 0,
            skipped_deadlines=stats.skipped_deadlines if stats else 0,
            max_latency_s=stats.max_latency_s if stats else 0.0,
            max_exec_s=stats.max_exec_s if stats else 0.0, finished=self.finished,
            legs_completed=self._gateway.legs_completed, legs_total=self.mission.route.legs_total,
            stopped_by=self._stop_reason or "duration", dropped_records=self._writer.dropped,
            restamped=self.restamped, rejected=dict(self._intake.rejected), scheduling=scheduling,
            sentences=self._sentences, plausibility=self._gateway.plausibility.counts(),
            no_fix_reason=self._no_fix_reason)

    def _ask_scheduling(self) -> str:
        priority = self.devices.loop.realtime_priority
        text = (request_realtime_priority(priority) if priority > 0
                else "SCHED_FIFO not asked for (loop.realtime_priority = 0)")
        if priority > 0 and os.sched_getscheduler(0) == os.SCHED_FIFO:
            helpers = _helpers_to_fifo(max(1, priority - 1))
            text += f"; {helpers} helper threads at SCHED_FIFO priority {max(1, priority - 1)}"
        self._log_event("info", "gateway.scheduling", f"{text}; GIL switch interval "
                                                      f"{SWITCH_INTERVAL_S * 1e3:g} ms")
        return text

    def _shut_down(self, readers: list[LineReader], status_line: StatusLine | None) -> None:
        reason = self._stop_reason or "duration"
        self._link.send_command(0.0, 0.0)
        self._log_event("info", "gateway.stop", f"stopped ({reason}): rudder midships, "
                                                "propeller stop commanded")
        self._link.stop()          # midships/stop until confirmed (≤ 1 s), release, close
        for reader in readers:
            reader.stop()
        # stamped now, not at the last tick: the link's stop took up to a second since, and a record
        # that far back would land outside the log's reorder window
        records, self._no_fix_reason = self._intake.finish(quantize_s(self.run_clock()),
                                                           self._gateway.plausibility,
                                                           self._framing())
        self._writer.put_all(records)
        self._sentences = self._intake.summary(self._framing())
        if status_line is not None:
            status_line.stop()
        if self._health is not None:
            self._health.stop()
        self._writer.close()
        if self._writer.error is not None:
            raise OSError(f"{self.log_path}: writing the log failed: {self._writer.error}")


def _helpers_to_fifo(priority: int) -> int:
    """Put this process's other threads on SCHED_FIFO just below the loop; return how many.

    Why: the loop needs the GIL to run, and a SCHED_OTHER thread holding it (the log writer, a
    reader) can be preempted by any other process for a whole time slice while the loop waits:
    a priority inversion through the GIL, measured at up to 57 ms of lateness with a CPU hog on
    the other core. On SCHED_FIFO those threads finish their short work at once; they block on
    I/O or a queue the rest of the time, so they cannot monopolize a core.
    """
    count = 0
    for thread in threading.enumerate():
        if thread is threading.current_thread() or thread.native_id is None:
            continue
        try:
            os.sched_setscheduler(thread.native_id, os.SCHED_FIFO, os.sched_param(priority))
            count += 1
        except OSError:  # a thread that has just ended, or no permission: stays SCHED_OTHER
            pass
    return count


def _back_to_sched_other() -> None:
    if hasattr(os, "sched_setscheduler"):
        try:
            if os.sched_getscheduler(0) != os.SCHED_OTHER:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


@contextmanager
def acknowledge_on_signal(acknowledge: Callable[[str], None],
                          signum: int = signal.SIGUSR1) -> Iterator[None]:
    """While inside, SIGUSR1 acknowledges the alarms (a headless run: ``kill -USR1 PID``)."""
    previous = signal.signal(signum, lambda number, _frame: acknowledge(signal.Signals(number).name))
    try:
        yield
    finally:
        signal.signal(signum, previous)


@contextmanager
def stop_on_signals(stop: Callable[[str], None],
                    signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """While inside, SIGINT/SIGTERM call stop("SIGINT"/"SIGTERM") instead of ending the process
    (handlers can only be set on the main thread)."""
    def handler(signum: int, _frame: object) -> None:
        stop(signal.Signals(signum).name)

    previous = {signum: signal.signal(signum, handler) for signum in signals}
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)
