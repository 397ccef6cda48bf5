"""Lockstep with the firmware in the loop: ArduPilot Rover SITL is the clock, the mission's plant its
physics, the gateway's step (hil.run.tick, the one every way to run calls) steering through real
MAVLink as on the boat.

Usage::

    result = run_sitl_lockstep(mission, "logs/run.mcap")     # ARDUPILOT_SITL names the binary

Timing model. SITL sends a servo packet per physics frame (SIM_RATE_HZ of its time) and waits for
the reply (sim.sitl.physics): each frame steps the plant by one frame period with the rudder and
propeller the firmware's servo outputs command (SERVOn calibration, sim.sitl.outputs). After each
step (``on_frame``, on the physics thread, inside the frame: SITL waits) the simulated DGPS and gyro
are polled at the plant's truth at the first frame at or after each multiple of the mission's
plant_step_s and at each tick, as plain lockstep polls them after each of its plant steps
(hil.run.lockstep, same sensors, same seeds). At the first frame at or after each tick time
t_k = k / rate_hz of the plant's clock, the tick runs exactly as lockstep's: the sentences emitted
since the last tick, the firmware's newest SERVO_OUTPUT_RAW (the link's feedback, stamped on the
route's clock), the link's alarms handed to the alarm matrix, ``run_tick``; its command goes to
``MavlinkActuatorLink.send_command`` (RC_CHANNELS_OVERRIDE in MANUAL, sent at once by the link's
thread and resent every 0.2 s of SITL time). The firmware applies it at its next loop: a few frames
after the tick, as a real board would; its dead zone, override time-out, arming and failsafes act.

The start (hil.run.sitl_session): the plant lies at rest where the mission starts it while the
firmware boots, its EKF converges (about 41 s of SITL time) and it is armed in MANUAL; then the plant
is released with the mission's initial state and the route's clock starts at 0.

The log has plain lockstep's topics: the step's records (``/actuators/state`` is the firmware's servo
output feedback read through the SERVOn calibration: what the plant was commanded; when the firmware
steers by its own navigation it is logged beside the step, not handed to it, whose rudder command
it does not follow), ``/sim/truth``,
``/sim/truth/pose``, ``/loop`` each tick, the firmware's own EKF as ``/firmware/estimate`` (from
the GLOBAL_POSITION_INT and ATTITUDE it sends the link, hil.run.firmware_records), and on
``/events`` the link's and the session's events
(``mavlink.*``, ``sitl.*``) at the tick after they happened (at t = 0 for those of the start).
"""
from __future__ import annotations

import math
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any, Protocol

from hil.base.samples import ActuatorState
from hil.config.mission import Mission
from hil.core.records import Record, event, quantize_s
from hil.core.step import Gateway
from hil.log.logprocess import LogProcess
from hil.log.runmeta import run_metadata
from hil.run.arrivals import after
from hil.run.firmware_records import FirmwareEstimates
from hil.run.intake import Intake
from hil.run.link_alarms import observe_link_alarms
from hil.run.lockstep import (
    ActuatorWire,
    LogWriter,
    SentenceFilter,
    _open_log,
    _SimulatedWorld,
    truth_pose_record,
    truth_record,
)
from hil.run.result import RunResult
from hil.run.sitl_session import (
    DEFAULT_RATE_HZ,
    DEFAULT_SPEEDUP,
    FEEDBACK_RATE_HZ,
    FirmwareError,
    FirmwareSession,
)
from hil.run.tick import run_tick
from sim.sitl.physics import FrameRecord

WALL_MARGIN_S = 600.0
"""The run's wall-clock bound beyond its duration (as if SITL ran no faster than real time)."""

FEEDBACK_LATE_S = 1.5 / FEEDBACK_RATE_HZ
"""SERVO_OUTPUT_RAW older than this (SITL s) at a tick: the frame waits for the link to read the next."""
SYNC_WAIT_S = 0.25
"""Longest wall-clock hold of a frame for the link's thread (to send a command, read feedback)."""
SYNC_POLL_S = 0.0002

ControlMap = Callable[[FrameRecord, Record], Record]
"""For a controller that is the firmware's own (ardupilot-auto): the tick's /control record made
from what the plant received in the frame (the firmware's command, not the step's)."""


class FrameTicks:
    """``on_frame`` of the physics: sensors each frame, the gateway's tick at each tick time (module
    docstring). ``done`` is set when the route is finished, the duration is over, or a tick failed
    (``error``). ``event`` takes the link's and the session's events from any thread."""

    def __init__(self, mission: Mission, world: _SimulatedWorld, log: Any, duration_s: float, *,
                 actuator_wire: ActuatorWire | None = None, steer: bool = True,
                 control_map: ControlMap | None = None,
                 progress: Callable[[float], None] | None = None) -> None:
        self.mission, self.world, self.log = mission, world, log
        self.gateway, self.intake = Gateway(mission), Intake()
        self.firmware = FirmwareEstimates(mission.frame)   # the session's on_message feeds it
        self.session: FirmwareSession | None = None
        self.duration_s, self.dt_s = duration_s, 1.0 / mission.rate_hz
        self.wire, self.steer, self.control_map, self.progress = actuator_wire, steer, control_map, progress
        self.tick = 0
        self.t_tick = 0.0
        self.finished = False
        self.done = threading.Event()
        self.error: BaseException | None = None
        self._events: deque[tuple[str, str, str]] = deque()
        self._link_state: ActuatorState | None = None
        self._poll_s = mission.sim.plant_step_s   # the sensors polled as often as plain lockstep's
        self._next_poll_s = 0.0
        self._last_tick_s = -1.0

    def event(self, level: str, name: str, message: str) -> None:
        """An event of the link or the session (any thread): logged with the next tick."""
        self._events.append((level, name, message))

    def __call__(self, record: FrameRecord) -> None:
        if self.done.is_set():
            return
        try:
            truth = record.truth
            t_tick = quantize_s(self.tick * self.dt_s)
            tick_due = truth.t_s >= t_tick - 1e-9
            if tick_due or truth.t_s >= self._next_poll_s - 1e-9:
                self.world.sample(truth)
                self._next_poll_s = (math.floor(truth.t_s / self._poll_s + 1e-6) + 1) * self._poll_s
            if tick_due:
                self._tick(t_tick, record)
        except BaseException as error:  # noqa: BLE001 - handed to the run's thread, which raises it
            self.error = error
            self.done.set()

    def _feedback(self, t_tick: float) -> ActuatorState | None:
        """The link's newest feedback if new, on the route's clock within (last tick, t_tick]."""
        link = self.session.link
        health = link.health()
        if health.feedback_age_s is not None and health.feedback_age_s > FEEDBACK_LATE_S:
            sent = link.counts["feedback_in"]
            _wait_briefly(lambda: link.counts["feedback_in"] > sent)
        state = link.latest_state()
        if state is None or state is self._link_state:
            return None
        self._link_state = state
        t_s = min(max(quantize_s(self.session.route_time_s(state.t_s)), after(self._last_tick_s)), t_tick)
        feedback = ActuatorState(t_s, state.rudder_deg, state.propeller)
        return feedback if self.wire is None else self.wire.feedback(feedback)

    def _tick(self, t_tick: float, record: FrameRecord) -> None:
        """One tick as lockstep's (hil.run.lockstep._ticks), its command to the firmware."""
        arrivals: list[Any] = self.world.arrivals(t_tick)
        feedback = self._feedback(t_tick)
        feedback_record = None
        if feedback is not None and self.steer:
            arrivals.append(feedback)
        elif feedback is not None:  # the firmware steers: its outputs are logged, not the step's
            feedback_record = Record("/actuators/state", feedback.t_s, {
                "rudder_deg": feedback.rudder_deg, "propeller": feedback.propeller})
        observe_link_alarms(self.gateway.observe, self.session.link.active_alarms())
        records = [event(t_tick, *self._events.popleft()) for _ in range(len(self._events))]
        exec_start = time.perf_counter()
        result, tick_records = run_tick(self.gateway, self.intake, t_tick, arrivals)
        exec_s = time.perf_counter() - exec_start
        command = result.command if self.wire is None else self.wire.command(t_tick, result.command)
        if command is not None and self.steer:
            self._send(command.rudder_cmd_deg, command.propeller_cmd)
        if self.control_map is not None:
            tick_records = [self.control_map(record, r) if r.topic == "/control" else r
                            for r in tick_records]
        truth = record.truth
        if feedback_record is not None:
            records.append(feedback_record)
        firmware_record = self.firmware.record(t_tick, self._last_tick_s, self.session.route_time_s)
        if firmware_record is not None:
            records.append(firmware_record)
        records += tick_records
        records += [truth_record(truth, t_tick), truth_pose_record(truth, t_tick),
                    Record("/loop", t_tick, {"tick": self.tick, "latency_s": 0.0, "exec_s": exec_s,
                                             "overrun": False})]
        self.log.write_records(records)
        if self.progress is not None:
            self.progress(t_tick)
        self._last_tick_s, self.t_tick = t_tick, t_tick
        if result.finished or t_tick >= self.duration_s - 1e-9:
            self.finished = result.finished
            self.done.set()
        self.tick += 1


    def _send(self, rudder_cmd_deg: float, propeller_cmd: float) -> None:
        """The command to the link, and the frame held until the link's thread has sent it."""
        counts = self.session.link.counts
        before = counts["commands_applied"] + counts["commands_not_applied"]
        self.session.link.send_command(rudder_cmd_deg, propeller_cmd)
        _wait_briefly(lambda: counts["commands_applied"] + counts["commands_not_applied"] > before)


def _wait_briefly(condition: Callable[[], bool], bound_s: float = SYNC_WAIT_S) -> bool:
    """Poll condition for at most bound_s of wall time (the frame, and so SITL, waits meanwhile)."""
    deadline = time.perf_counter() + bound_s
    while not condition():
        if time.perf_counter() > deadline:
            return False
        time.sleep(SYNC_POLL_S)
    return True


def run_sitl_lockstep(mission: Mission, log_path: str | Path, duration_s: float | None = None,
                      progress: Callable[[float], None] | None = None, *,
                      sentence_filter: SentenceFilter | None = None,
                      metadata: dict[str, dict[str, str]] | None = None,
                      log_writer: LogWriter = LogProcess, actuator_wire: ActuatorWire | None = None,
                      speedup: float = DEFAULT_SPEEDUP, rate_hz: int | None = DEFAULT_RATE_HZ,
                      private_network: bool = True, navigation: Navigation | None = None) -> RunResult:
    """Sail the mission with the firmware in the loop (module docstring) until it finishes or
    duration_s (default: the mission's max_duration_s) of the route's clock; arguments as
    hil.run.lockstep.run_lockstep's; ``navigation``: the firmware steers by its own (the gateway's
    step estimates and guides, its command is not sent). FirmwareNotFound without
    ``ARDUPILOT_SITL``; FirmwareError (one line) if the firmware fails."""
    duration_s = mission.max_duration_s if duration_s is None else duration_s
    epoch_ns = round(mission.sim.start_utc.timestamp() * 1e9)
    meta = run_metadata(mission, "sim-ardupilot", epoch_ns, metadata)
    meta["run"]["seed"] = str(mission.sim.seed)
    meta["sitl"] = {"speedup": repr(speedup), "sim_rate_hz": repr(rate_hz),
                    "mode": "MANUAL" if navigation is None else "AUTO"}
    wall_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hil-sitl-") as scratch, ExitStack() as stack:
        log = _open_log(stack, log_writer, Path(log_path), meta, epoch_ns, None)
        ticks = FrameTicks(mission, _SimulatedWorld(mission, sentence_filter), log, duration_s,
                           actuator_wire=actuator_wire, progress=progress, steer=navigation is None,
                           control_map=None if navigation is None else navigation.control)
        session = FirmwareSession(mission, Path(scratch), on_frame=ticks, on_event=ticks.event,
                                  on_message=ticks.firmware.observe,
                                  speedup=speedup, rate_hz=rate_hz, private_network=private_network,
                                  manual=navigation is None)
        sail_with_firmware(ticks, session, navigation)
        final_records, no_fix_reason = ticks.intake.finish(ticks.t_tick, ticks.gateway.plausibility)
        log.write_records(final_records)
    gateway = ticks.gateway
    return RunResult(log_path=Path(log_path), run_seconds=ticks.t_tick,
                     wall_seconds=time.perf_counter() - wall_start, ticks=ticks.tick,
                     finished=ticks.finished, legs_completed=gateway.legs_completed,
                     legs_total=mission.route.legs_total,
                     stopped_by="finished" if ticks.finished else "duration",
                     rejected=dict(ticks.intake.rejected), sentences=ticks.intake.summary(),
                     plausibility=gateway.plausibility.counts(), no_fix_reason=no_fix_reason)


class Navigation(Protocol):
    """The firmware's own navigation (hil.run.sitl_auto): what is done before the plant is released
    (the route uploaded, armed) and after (AUTO engaged), and the tick's /control from the frame."""

    def before_release(self, session: FirmwareSession) -> None: ...

    def after_release(self, session: FirmwareSession) -> None: ...

    def control(self, record: FrameRecord, control: Record) -> Record: ...


def sail_with_firmware(ticks: FrameTicks, session: FirmwareSession,
                       navigation: Navigation | None = None) -> None:
    """Start the session, wait for the firmware's start, sail until ``ticks.done``, close the
    session (the link's stop, ardurover, the physics) and log the events of its end at the last
    tick's time. Raises a tick's error or FirmwareError."""
    ticks.session = session
    try:
        with session:
            try:
                if navigation is not None:
                    session.wait_for(session.ready, "the firmware's EKF")
                    navigation.before_release(session)
                session.wait_ready()
                if navigation is not None:
                    navigation.after_release(session)
                session.wait_for(ticks.done.is_set, "end of the route",
                                 ticks.duration_s + WALL_MARGIN_S)
            finally:
                ticks.done.set()  # no tick while the link stops (Ctrl-C, a failure included)
    finally:  # the physics thread has ended: the events are this thread's to write
        t_end = ticks.t_tick
        ticks.log.write_records([event(t_end, *ticks._events.popleft())
                                 for _ in range(len(ticks._events))])
    if ticks.error is not None:
        raise FirmwareError(f"the gateway's tick failed in the firmware's frame: {ticks.error!r}") \
            from ticks.error
