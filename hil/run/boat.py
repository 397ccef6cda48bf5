"""The real-time run: the gateway step fed by real devices, on the boat or against the stand-ins.

Wiring (hil.run.lockstep's, with transports in place of the simulator; drawn in docs/hil.md): the
readers' lines and the link's feedback reach the loop's thread through hil.run.arrivals; each tick
runs hil.run.tick.run_tick there and hands the records to the log writer thread (hil.run.runlog).

Run clock: t = monotonic − t₀ (s), quantized to whole ns (hil.core.records.quantize_s) everywhere it
enters the step, and mapped to epoch time by :func:`epoch_ns_at` (metadata ``run.epoch_ns``), so
replay (hil.replay.gateway) feeds the step bit-identical inputs.

Tick k runs at t_k, the clock read when it starts (after its deadline), with what was stamped in
(t_{k−1}, t_k]; its command goes to ``MavlinkActuatorLink.send_command`` (no I/O on this thread).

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

Resources (the log, its writer thread and live view, the readers, the link, the health watch,
the status line) are opened on an ExitStack that closes them in the stop order above on every way
out of :meth:`BoatRun.run`, a constructor's error included. Scheduling is hil.run.scheduling's, the
status line hil.run.console's, signals hil.run.signals'.
"""
from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any, TextIO

from drivers.mavlink_link import MavlinkActuatorLink
from drivers.mavlink_schema import message_body
from drivers.transport import LineReader
from hil.base.alarm_names import Alarm
from hil.config.devices import Devices
from hil.config.mission import Mission
from hil.core.records import Record, event, quantize_s
from hil.core.step import Gateway, StepResult
from hil.log.runmeta import run_metadata
from hil.run.arrivals import Arrivals
from hil.run.console import ACKNOWLEDGE_KEY, Status, StatusLine, alarm_lines, status_of, waiting_text
from hil.run.groundstation import GroundStationFeed
from hil.run.health import OverrunStreak, RunHealth
from hil.run.intake import Intake
from hil.run.link_alarms import observe_link_alarms
from hil.run.realtime import AsyncLogWriter, LoopStats, RealtimeLoop
from hil.run.result import RunResult
from hil.run.runlog import open_run_log
from hil.run.scheduling import realtime_scheduling
from hil.run.tick import run_tick


def epoch_ns_at(monotonic_s: float) -> int:
    """Epoch time (ns) of an instant on the monotonic clock: the run clock's t = 0 in the log."""
    return time.time_ns() - round((time.monotonic() - monotonic_s) * 1e9)


class BoatRun:
    """One mission sailed in real time with the devices of a devices file (see the module docstring).

    ``status``: a text stream to draw the live status line on (None: no status line).
    ``metadata``: extra MCAP metadata records merged into hil.log.runmeta's.
    ``keys``: a terminal's input; with a status line, the key ACKNOWLEDGE_KEY acknowledges alarms.
    ``notices``: where the run's notices go without a status line (the log path and live URL at
    start, each alarm raised or cleared), one a line; with a status line they go above it.
    """

    def __init__(self, mission: Mission, devices: Devices, log_path: str | Path, *,
                 mode: str = "boat", status: TextIO | None = None,
                 metadata: dict[str, dict[str, str]] | None = None,
                 clock: Callable[[], float] = time.monotonic, keys: TextIO | None = None,
                 live: tuple[str, int] | None = None, notices: TextIO | None = None) -> None:
        """live: (host, port) to serve the log's channels on over the Foxglove WebSocket protocol."""
        self.live = live
        self.live_port: int | None = None
        self.mission = mission
        self.devices = devices
        self.log_path = Path(log_path)
        self.mode = mode
        self._status_stream = status
        self._notice_stream = notices
        self._status_line: StatusLine | None = None
        self._log_failure: str | None = None
        self._extra_metadata = metadata or {}
        self._clock = clock
        self._t0 = clock()
        self._gateway = Gateway(mission)
        self._intake = Intake(devices.roles)
        self._arrivals = Arrivals()
        self._readers: list[LineReader] = []
        self._link: MavlinkActuatorLink | None = None
        self._tick_s = 0.0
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
        self._keys = keys  # the terminal whose key ACKNOWLEDGE_KEY acknowledges (with a status line)
        self.finished = False
        self._sentences: dict = {}
        self._no_fix_reason: str | None = None

    # -- clock, events, alarms (any thread) ----------------------------------------------------
    def run_clock(self) -> float:
        """Seconds since the run was made, on the monotonic clock."""
        return self._clock() - self._t0

    @property
    def restamped(self) -> int:
        """Lines and feedback re-stamped into the tick after the one they missed (hil.run.arrivals)."""
        return self._arrivals.restamped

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
        self._say(f"{self.run_clock():8.1f} s  {name}: {message}")

    def _clear_alarm(self, device: str, name: str, message: str) -> None:
        with self._alarm_lock:
            if self._alarms.pop(device, None) is None:
                return
        self._log_event("info", name, message)
        self._say(f"{self.run_clock():8.1f} s  {name}: {message}")

    def _say(self, text: str) -> None:
        """A notice for the operator: above the status line, or a line on the notice stream."""
        if self._status_line is not None:
            self._status_line.say(text)
        elif self._notice_stream is not None:
            try:
                print(text, file=self._notice_stream, flush=True)
            except (OSError, ValueError):  # the terminal went away
                self._notice_stream = None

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
        failure = self._writer.failure
        gateway.observe(Alarm.LOG_FAILED, None if failure is None else
                        f"{failure} ({self.log_path}); steering goes on, the log may be "
                        "incomplete (hil log recover)")
        if self._health is not None:
            for name, cause in self._health.causes.items():
                gateway.observe(name, cause)
        observe_link_alarms(gateway.observe, self._link.active_alarms())

    # -- driver callbacks (their threads: quick, thread-safe) ----------------------------------
    def _on_mavlink(self, direction: str, t_s: float, fields: dict[str, Any]) -> None:
        if self._writer is not None:
            # the same body on the one topic of every type and on the type's own (its schema's form)
            body, t_s = message_body(fields), quantize_s(t_s)
            self._writer.put(Record(f"/mavlink/{direction}", t_s, body))
            self._writer.put(Record(f"/mavlink/{direction}/{body['mavpackettype']}", t_s, body))

    # -- the tick (the loop's thread) ----------------------------------------------------------
    def _tick(self, _k: int, _deadline_s: float) -> None:
        t_tick = quantize_s(self.run_clock())
        arrivals = self._arrivals.take(t_tick, self._link.latest_state())
        self._feed_alarms(t_tick)
        result, records = run_tick(self._gateway, self._intake, t_tick, arrivals,
                                   framing=self._framing)
        self._link.send_command(result.command.rudder_cmd_deg, result.command.propeller_cmd)
        self._writer.put_all(records)
        self._tick_s = t_tick
        self._status = status = self._status_of(t_tick, result)
        for line in alarm_lines(result.records):
            self._say(line)
        self._ground.events(result.records)
        self._ground.track(t_tick, status.leg, status.cross_track_m, status.distance_to_go_m, status.mode)
        if result.finished and not self.finished:
            self.finished = True
            self.stop("finished")

    def _framing(self) -> dict[str, dict[str, int]]:
        """The line readers' dropped-byte counts, by source (for /diagnostics)."""
        return {reader.name: dataclasses.asdict(reader.stats) for reader in self._readers}

    def _status_of(self, t_tick: float, result: StepResult) -> Status:
        state, matrix = self._arrivals.last_state, self._gateway.alarms
        dgps = self._gateway.plausibility.dgps
        waiting = "" if dgps.used else waiting_text(t_tick, self._intake.counts, dgps.detail)
        return status_of(t_tick, result, self.mission.route.legs_total,
                         None if state is None else state.rudder_deg,
                         self.alarms + matrix.names,
                         matrix.awaiting_ack, self._status, waiting)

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

    def run(self, duration_s: float | None = None) -> RunResult:
        """Sail until stop(), the last waypoint or duration_s (s); always closes the log properly,
        and everything else the run opened, on every way out (see the module docstring)."""
        wall_start = time.perf_counter()
        stats: LoopStats | None = None
        scheduling = ""
        with ExitStack() as stack:
            self._open_log(stack)
            self._open_devices(stack)
            self._loop = RealtimeLoop(self.mission.rate_hz, self._tick, self._on_tick_stats,
                                      clock=self._clock)
            scheduling = stack.enter_context(
                realtime_scheduling(self.devices.loop.realtime_priority, self._log_event))
            self._announce()
            if self._stop_reason is None:
                stats = self._loop.run(duration_s)
        stats = stats or LoopStats()
        return RunResult(
            log_path=self.log_path, run_seconds=self._tick_s,
            wall_seconds=time.perf_counter() - wall_start, ticks=stats.ticks,
            finished=self.finished, legs_completed=self._gateway.legs_completed,
            legs_total=self.mission.route.legs_total, stopped_by=self._stop_reason or "duration",
            rejected=dict(self._intake.rejected), sentences=self._sentences,
            plausibility=self._gateway.plausibility.counts(), no_fix_reason=self._no_fix_reason,
            overruns=stats.overruns, skipped_deadlines=stats.skipped_deadlines,
            max_latency_s=stats.max_latency_s, max_exec_s=stats.max_exec_s,
            dropped_records=self._writer.dropped, restamped=self.restamped, scheduling=scheduling,
            log_failure=self._log_failure)

    def _announce(self) -> None:
        """Where the log goes and where to watch it live, before the first tick."""
        self._say(f"log: {self.log_path}")
        if self.live_port is not None:
            self._say(f"live view (Foxglove WebSocket): ws://{self.live[0]}:{self.live_port}")

    def _open_log(self, stack: ExitStack) -> None:
        """The log, the live view beside it and the writer thread, closed last by the stack."""
        epoch_ns = epoch_ns_at(self._t0)
        metadata = run_metadata(self.mission, self.mode, epoch_ns)
        metadata["devices"] = {"source_path": self.devices.source_path,
                               "toml": self.devices.source_text}
        metadata.update(self._extra_metadata)
        self._writer, self.live_port = open_run_log(self.log_path, metadata, epoch_ns,
                                                    self.devices, self.live)
        stack.callback(self._close_writer)
        self._log_event("info", "gateway.start",
                        f"mission {self.mission.name} at {self.mission.rate_hz:g} Hz, {self.mode}: "
                        f"dgps {self.devices.dgps.endpoint}, gyro {self.devices.gyro.endpoint}, "
                        f"actuators {self.devices.actuators.endpoint}")
        if self.live_port is not None:
            self._log_event("info", "gateway.live", f"live view (Foxglove WebSocket) on "
                                                    f"ws://{self.live[0]}:{self.live_port}")

    def _open_devices(self, stack: ExitStack) -> None:
        """The health watch, status line, readers and link, built and started in that order and
        stopped by the stack in the reverse: the link first (midships and stop confirmed), the log
        writer last, so the log holds it all."""
        self._health = RunHealth(self._writer, self.log_path, self.mission.failsafe,
                                 clock=self.run_clock)
        stack.callback(self._health.stop)
        if self._status_stream is not None:
            status_line = StatusLine(self._status_stream, self.status, keys=self._keys,
                                     on_key=self._on_key)
            self._status_line = status_line
            stack.callback(status_line.stop)
        stack.callback(self._finish_records)
        for device in self.devices.nmea:
            reader = LineReader(device.endpoint, device.name, self._arrivals.line_sink(device.name),
                                self._on_driver_event, clock=self.run_clock,
                                allowed_senders=device.allowed_senders)
            self._readers.append(reader)
            stack.callback(reader.stop)
        actuators = self.devices.actuators
        self._link = MavlinkActuatorLink(actuators.endpoint, actuators.calibration, self._on_mavlink,
                                         self._on_driver_event, clock=self.run_clock,
                                         **actuators.link_options())
        stack.callback(self._stop_link)
        self._ground = GroundStationFeed(self._link)
        for reader in self._readers:
            reader.start()
        self._link.start()
        self._health.start()
        if self._status_stream is not None:
            status_line.start()

    def _stop_link(self) -> None:
        reason = self._stop_reason or "duration"
        self._link.send_command(0.0, 0.0)
        self._log_event("info", "gateway.stop", f"stopped ({reason}): rudder midships, "
                                                "propeller stop commanded")
        self._link.stop()          # midships/stop until confirmed (≤ 1 s), release, close

    def _finish_records(self) -> None:
        # stamped now, not at the last tick: the link's stop took up to a second since, and a record
        # that far back would land outside the log's reorder window
        records, self._no_fix_reason = self._intake.finish(quantize_s(self.run_clock()),
                                                           self._gateway.plausibility,
                                                           self._framing())
        self._writer.put_all(records)
        self._sentences = self._intake.summary(self._framing())

    def _close_writer(self) -> None:
        """Close the log; a failure (now or during the run) is the result's ``log_failure``, said
        on the terminal, never raised: the run still ends with its summary."""
        self._writer.close()
        writer = self._writer
        if writer.failure is not None:
            self._log_failure = (f"writing {self.log_path} failed ({writer.failures} failed writes, "
                                 f"first: {writer.failure})")
            self._say(f"hil: {self._log_failure}; recover what reached the disk with "
                      f"`hil log recover {self.log_path}`")
