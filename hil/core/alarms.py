"""The alarm matrix: every fault its own alarm, several at once, and the one action they call for.

Each alarm is raised and cleared by its own condition, independently of the others, and each raise
and clear is an ``/events`` record with its cause. The action is the most conservative one any
active alarm calls for, in this order (each includes what the ones before it do)::

    normal  <  dead_reckoning  <  hold_heading  <  midships  <  stop

- ``dead_reckoning``: fixes are not trusted (missing, degraded, refused): the filter predicts
  without them and track control steers on the prediction;
- ``hold_heading``: dead reckoning has lasted ``dead_reckoning_max_s``: steer the heading the boat
  had, no cross-track feedback;
- ``midships``: no trustworthy heading: rudder midships, propeller at f(``slow_speed_m_s``);
- ``stop``: the actuators are lost, do not follow, or the vehicle will not take the commands
  (disarmed, in a mode that ignores them): rudder midships, propeller stop.

Alarm-only alarms (cross-track, course difference, loop overruns, log writer, disk, a refused
command, a second vehicle on the actuator link) change no action:
the operator is told, the boat keeps going. Back to ``normal`` only when every alarm with an action
has cleared and, when ``acknowledge`` is set, the operator has acknowledged since the last raise
(:meth:`AlarmMatrix.acknowledge`: the key `a` on the status line of `hil run`, or SIGUSR1 on a headless
run, both in hil/run/boat.py).
Until then the action reached is held.

Every limit is a field of :class:`FailsafeSettings` (the mission's ``[failsafe]``); each default's
reason is in its docstring. Reference: IMO MSC.74(69) Annex 2 and IEC 62065 (track control
systems) for which alarms exist; their times are for full-size ships, so those about the ship's
dynamics are divided by √24 ≈ 4.90 (Froude scaling of the 1:24 model), lengths by 24, and those
about sensor rates are kept.

No I/O and no clock: every input carries its time on the run's clock, so lockstep, the real-time
loop and replay raise the same alarms at the same ticks. Every alarm and action has one name
(hil.base.alarm_names: ``Alarm``, ``Action``, string enums), the same from the actuator link to
``/events``, the status line, the ground station and the report. Conditions observed outside the
core (:data:`EXTERNAL_ALARMS`: loop overruns, the log writer, the disk, and the actuator link's own
alarms, hil.base.alarm_names.LINK_ALARMS: heartbeat lost, feedback missing or stale, vehicle
disarmed, in the wrong mode, a command refused, a second vehicle) come in through
:meth:`AlarmMatrix.observe`. Each observation's appearing and going is logged at the tick it takes
effect as an ``/events`` record at level debug under the alarm's own name with the field
``observed`` (:func:`observation_event`: true and the cause as message, then false): replay
(hil.replay.gateway) feeds them back at those ticks, so a replayed run raises and clears the
observed alarms at the run's ticks.

The actuator link's ``feedback_stale`` and ``feedback_missing`` are alarms only: the step judges
the feedback itself from the ActuatorState sample times (no feedback for ``actuator_timeout_s``:
``actuator.link_lost``) and values (``actuator.not_following``), and those stop the boat.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

from hil.base.alarm_names import LINK_ALARMS, Action, Alarm
from hil.base.fix_quality import (
    DEFAULT_FIX_QUALITIES,
    DEFAULT_HEADING_MODES,
    GGA_QUALITIES,
    Acceptance,
    acceptance_problems,
    quality_text,
)
from hil.base.ranges import Range
from hil.core.records import Record, event
from hil.core.verdict import Reason, Verdict

# The ranges a [failsafe] file may give (hil.config.strict_toml checks them when it is read)
_TIME = Range(0.0, 3600.0, "a limit of the model's dynamics or sensors, up to an hour",
              exclusive_minimum=True)
_ANGLE = Range(0.0, 180.0, "an angle limit", exclusive_minimum=True)
_RATE = Range(0.0, 360.0, "a turn rate", exclusive_minimum=True)
_DISTANCE = Range(0.0, 10_000.0, "a distance off the track on a lake", exclusive_minimum=True)
_COUNT = Range(1, 1000, "a count of samples or ticks")

NORMAL, DEAD_RECKONING, HOLD_HEADING, MIDSHIPS, STOP = Action
ACTIONS = tuple(Action)
"""The actions, least to most conservative (hil.base.alarm_names.Action)."""

ACTION_TEXT = {
    NORMAL: "track control",
    DEAD_RECKONING: "dead reckoning (fixes not used)",
    HOLD_HEADING: "holding heading",
    MIDSHIPS: "rudder midships, propeller slow",
    STOP: "rudder midships, propeller stop",
}


@dataclass(frozen=True)
class AlarmKind:
    """An alarm's identity: its action (None: alarm only) and its /events level when raised."""
    name: Alarm
    action: Action | None
    level: str
    text: str


ALARMS = {kind.name: kind for kind in (
    AlarmKind(Alarm.POSITION_NO_FIX, DEAD_RECKONING, "warning", "no position fix"),
    AlarmKind(Alarm.POSITION_DEGRADED, DEAD_RECKONING, "warning", "fix quality below DGPS"),
    AlarmKind(Alarm.POSITION_REFUSED, DEAD_RECKONING, "warning", "fixes refused"),
    AlarmKind(Alarm.HEADING_MISSING, MIDSHIPS, "error", "no heading"),
    AlarmKind(Alarm.HEADING_FROZEN, MIDSHIPS, "error", "heading frozen while turning"),
    AlarmKind(Alarm.HEADING_INVALID, MIDSHIPS, "error", "heading reported invalid"),
    AlarmKind(Alarm.ACTUATOR_LINK_LOST, STOP, "error", "actuator link lost"),
    AlarmKind(Alarm.ACTUATOR_NOT_FOLLOWING, STOP, "error", "rudder not following its command"),
    # The vehicle will not take the commands: a disarmed Rover holds its throttle output at trim
    # whatever it is sent, and in a mode other than the one the command method needs (MANUAL for RC
    # overrides) it ignores them or steers itself. Stop, not alarm only: the gateway's commands
    # then agree with what the vehicle does (no speed controller winding up against a dead
    # propeller, no not_following hidden behind it), the operator or the autopilot who disarmed
    # or switched mode is not fought, and when the vehicle takes commands again its outputs leave
    # midships/stop at the steering gear's rate, not jump to a stale track command.
    AlarmKind(Alarm.ACTUATOR_DISARMED, STOP, "error", "vehicle disarmed"),
    AlarmKind(Alarm.ACTUATOR_WRONG_MODE, STOP, "error", "vehicle in a mode that ignores the commands"),
    # A refused COMMAND_LONG (a set-mode or arm request, the feedback-rate request, a
    # DO_SET_ACTUATOR) is a warning: each of its consequences has its own alarm with an action
    # (wrong_mode, disarmed, link_lost on missing feedback, not_following on a refused actuator
    # command), so stopping on the refusal itself would double them.
    AlarmKind(Alarm.ACTUATOR_COMMAND_REFUSED, None, "warning", "a command refused by the vehicle"),
    # Another vehicle's heartbeats, or our vehicle's ids from another address: the link has pinned
    # its vehicle and believes only it (its heartbeats, feedback and acks), and commands go to its
    # ids (on UDP its address) only, so the step's own checks still judge the vehicle that is
    # controlled. Alarm only: stopping would let any stray heartbeat on a shared radio or network
    # (another boat, a forgotten SITL) halt the trial for the rest of the run (the link holds the
    # alarm for the run); the operator is told, at level error, and decides.
    AlarmKind(Alarm.ACTUATOR_SECOND_VEHICLE, None, "error", "a second vehicle on the actuator link"),
    # The link's feedback slower than half the rate asked for, or older than its feedback_timeout_s:
    # warnings, as command_refused, for their consequence has its own alarm with an action (no
    # feedback for actuator_timeout_s: link_lost, stop).
    AlarmKind(Alarm.ACTUATOR_FEEDBACK_MISSING, None, "warning", "actuator feedback below half its rate"),
    AlarmKind(Alarm.ACTUATOR_FEEDBACK_STALE, None, "warning", "actuator feedback stale"),
    AlarmKind(Alarm.TRACK_CROSS_TRACK, None, "warning", "cross-track limit exceeded"),
    AlarmKind(Alarm.TRACK_COURSE_DIFFERENCE, None, "warning", "course difference limit exceeded"),
    AlarmKind(Alarm.LOOP_OVERRUN_STREAK, None, "warning", "control loop overrunning"),
    AlarmKind(Alarm.LOG_WRITER, None, "warning", "log writer stalled or dropping"),
    # Writing the log failed (disk full, an I/O error): the boat is still steered, but what happens
    # from now on may not be recorded; the operator decides whether the trial goes on.
    AlarmKind(Alarm.LOG_FAILED, None, "error", "writing the log failed"),
    AlarmKind(Alarm.DISK_NEARLY_FULL, None, "warning", "disk nearly full"),
)}
"""Every alarm the gateway raises, by name."""

# Module-level names of the alarms update(), actuator_feedback() and track() test every tick: a
# global is read in a third of the time of an enum member
NO_FIX, MISSING = Alarm.POSITION_NO_FIX, Alarm.HEADING_MISSING
LINK_LOST, NOT_FOLLOWING = Alarm.ACTUATOR_LINK_LOST, Alarm.ACTUATOR_NOT_FOLLOWING
CROSS_TRACK, COURSE_DIFFERENCE = Alarm.TRACK_CROSS_TRACK, Alarm.TRACK_COURSE_DIFFERENCE
_VALUE, _JUMP, _MODE, _FROZEN = Reason.VALUE, Reason.JUMP, Reason.MODE, Reason.FROZEN

POSITION_ALARMS = (Alarm.POSITION_NO_FIX, Alarm.POSITION_DEGRADED, Alarm.POSITION_REFUSED)
EXTERNAL_ALARMS = (Alarm.LOOP_OVERRUN_STREAK, Alarm.LOG_WRITER, Alarm.LOG_FAILED,
                   Alarm.DISK_NEARLY_FULL) + LINK_ALARMS
"""Alarms whose condition is observed outside the core (hil/run) and fed by observe(): the run's
(loop, log writer, disk) and the actuator link's own (hil.base.alarm_names.LINK_ALARMS)."""
OBSERVED_ONLY = tuple(name for name in EXTERNAL_ALARMS if name != LINK_LOST)
"""External alarms raised and cleared by their observation alone (link_lost also by the feedback
timeout)."""
OBSERVED_FIELD = "observed"
"""The field that makes an /events record an observation (:func:`observation_event`): true when the
condition named by the record's ``name`` appeared (``message``: its cause), false when it went."""

ACKNOWLEDGED_EVENT = "failsafe.acknowledged"
EVENT_NAMESPACES = ("alarm.", "failsafe.")
"""Prefixes of the matrix's /events names: ``alarm.<name>`` and ``alarm.<name>.cleared`` for each
alarm, ``failsafe.<action>`` (and ``failsafe.awaiting_ack``, ``failsafe.acknowledged``) for the
actions; what the ground station and the run report read as alarm events."""


def observation_event(t_s: float, alarm: Alarm, cause: str | None) -> Record:
    """The /events record (level debug) of an observation appearing (cause its text) or going (None),
    under the alarm's one name, marked by :data:`OBSERVED_FIELD`."""
    record = event(t_s, "debug", str(alarm), "gone" if cause is None else cause)
    record.message[OBSERVED_FIELD] = cause is not None
    return record


def observation_of(message: dict) -> tuple[Alarm, str | None] | None:
    """An /events record's message read back as the observation it logged: (alarm, cause), cause
    None when it went; None for any other record (a foreign or damaged one included)."""
    observed = message.get(OBSERVED_FIELD)
    if not isinstance(observed, bool) or message.get("name") not in EXTERNAL_ALARMS:
        return None
    return Alarm(message["name"]), (str(message.get("message", "")) if observed else None)


def acknowledged_by(name: str, message: str) -> str | None:
    """Who acknowledged, read back from a ``failsafe.acknowledged`` event (None for other events)."""
    if name != ACKNOWLEDGED_EVENT:
        return None
    return message.split(" acknowledged: ", 1)[0]


@dataclass(frozen=True)
class FailsafeSettings:
    """Every alarm limit (the mission's ``[failsafe]``; s, m, deg, m/s). Defaults and why:

    - ``dgps_timeout_s`` 1.5: no fix at all for three intervals of the 2 Hz DGPS (sensor rate, not
      scaled): one or two late fixes are normal, three are an outage.
    - ``fix_qualities`` "245": GGA qualities that steer (DGPS, RTK fixed, RTK float: the defaults
      of hil.base.fix_quality, reasons in docs/nmea.md). The gates (hil.core.plausibility) refuse
      the others; one of the receiver's own positions (1 GPS, 3 PPS, 6 dead reckoning) raises
      ``position.degraded``, one that is not of the boat (7 manual, 8 simulator)
      ``position.refused``.
    - ``fix_clear_count`` 2: consecutive good fixes that clear a position alarm (1 s at 2 Hz): one
      good fix between bad ones is not a recovery.
    - ``refused_fixes_limit`` 2: consecutive refused fixes that raise ``position.refused`` (one
      outlier refused is the gate doing its job, two in a row is a sensor problem).
    - ``dead_reckoning_max_s`` 30: IEC 62065 lets track control go on dead reckoning for a limited
      time; about 2.5 min full scale, ÷ √24 = 30 s (the filter's drift measured < 10 m in it).
    - ``heading_timeout_s`` 0.3: three missed samples of the 10 Hz gyro (sensor rate); with the
      0.1 s tick the alarm comes at most 0.4 s after the last heading (the issue's bound: 0.5 s).
    - ``heading_modes`` "A": THS modes that steer (autonomous; hil.base.fix_quality, docs/nmea.md);
      the gates refuse E (estimated), M (manual), S (simulator), which raise ``heading.invalid``
      as V (invalid) does. HDT carries no mode and is accepted.
    - ``frozen_heading_s`` 1.0 and ``frozen_rate_deg_s`` 0.2 (judged by the gates,
      hil.core.plausibility.FrozenHeading): identical headings for 1 s (ten
      samples) while the rate of turn says at least 0.2 °/s, i.e. 0.2° of expected change, twenty
      steps of the 0.01° field (sensor resolution and rate: not scaled); the model's waypoint turns
      run at 0.2-0.45 °/s, its full-rudder turn at about 0.6 °/s.
    - ``actuator_timeout_s`` 0.5: no actuator feedback (10 Hz) for five intervals, the stand-in
      vehicle's own watchdog time.
    - ``rudder_tolerance_deg`` 5.0 and ``rudder_mismatch_s`` 1.0: the rudder further than 5° from
      where a gear following the command at ``steering_rate_deg_s`` would be, for 1 s (full scale
      about 5 s, ÷ √24); 5° covers feedback calibration and 0.4 s of link lag at full rate.
    - ``steering_rate_deg_s`` 11.4: the rudder command's rate on every transition, the steering gear's
      (SOLAS 2.32 °/s × √24), so the command never steps and never lags the gear.
    - ``cross_track_limit_m`` 10 and ``cross_track_s`` 2.0: IEC 62065's off-track limit is the
      operator's; 240 m (0.13 NM) full scale ÷ 24 (lengths scale with the model), above the track
      pilot's overshoot after the turns of silm-3leg; LQG overshoots to 15.6 m there, so the
      bundled lake missions set 18 m in their [failsafe]; raised when the error has stayed above it for
      2 s (10 s full scale ÷ √24) without closing at 0.05 m/s, so the 15-22 m at a leg switch (the
      turn starts at the acceptance radius) that the controller is already closing raises nothing;
      cleared below 80 % of the limit.
    - ``course_difference_limit_deg`` 45 and ``course_difference_s`` 12: heading more than 45° off the
      track course for 12 s (1 min full scale ÷ √24) without closing at 0.1 °/s; a waypoint turn
      closes the difference and raises nothing; cleared below 80 % of the limit.
    - ``overrun_streak`` 5: consecutive loop overruns (0.5 s of late ticks, sensor-rate scale).
    - ``log_stall_s`` 2.0: the log writer has not written for 2 s while records wait, or dropped any.
    - ``disk_min_free_mb`` 200: less free space than about 20 minutes of full logging (~8 MB per
      30 min measured, with margin for the truth log and plots).
    - ``slow_speed_m_s`` 0.3: propeller at f(0.3 m/s) in ``midships``: steerage way without a heading.
    - ``acknowledge`` false: when true, back to track control only after the operator acknowledges.
    """
    dgps_timeout_s: Annotated[float, _TIME] = 1.5
    fix_qualities: str = DEFAULT_FIX_QUALITIES
    fix_clear_count: Annotated[int, _COUNT] = 2
    refused_fixes_limit: Annotated[int, _COUNT] = 2
    dead_reckoning_max_s: Annotated[float, _TIME] = 30.0
    heading_timeout_s: Annotated[float, _TIME] = 0.3
    heading_modes: str = DEFAULT_HEADING_MODES
    frozen_heading_s: Annotated[float, _TIME] = 1.0
    frozen_rate_deg_s: Annotated[float, Range(0.0, 360.0, "a turn rate")] = 0.2
    actuator_timeout_s: Annotated[float, _TIME] = 0.5
    rudder_tolerance_deg: Annotated[float, _ANGLE] = 5.0
    rudder_mismatch_s: Annotated[float, _TIME] = 1.0
    steering_rate_deg_s: Annotated[float, _RATE] = 11.4
    cross_track_limit_m: Annotated[float, _DISTANCE] = 10.0
    cross_track_s: Annotated[float, _TIME] = 2.0
    course_difference_limit_deg: Annotated[float, _ANGLE] = 45.0
    course_difference_s: Annotated[float, _TIME] = 12.0
    overrun_streak: Annotated[int, _COUNT] = 5
    log_stall_s: Annotated[float, _TIME] = 2.0
    disk_min_free_mb: Annotated[float, Range(0.0, 1e7, "free space in MB")] = 200.0
    slow_speed_m_s: Annotated[float, Range(0.0, 3.0, "a model speed")] = 0.3
    acknowledge: bool = False

    def problems(self) -> list[str]:
        """'field: reason' for each value out of range (empty when all are usable)."""
        found = []
        for name in ("dgps_timeout_s", "dead_reckoning_max_s", "heading_timeout_s", "frozen_heading_s",
                     "actuator_timeout_s", "rudder_tolerance_deg", "rudder_mismatch_s",
                     "steering_rate_deg_s", "cross_track_limit_m", "cross_track_s",
                     "course_difference_limit_deg", "course_difference_s", "log_stall_s"):
            if not getattr(self, name) > 0.0:
                found.append(f"{name}: must be > 0, got {getattr(self, name)}")
        for name in ("frozen_rate_deg_s", "disk_min_free_mb", "slow_speed_m_s"):
            if not getattr(self, name) >= 0.0:
                found.append(f"{name}: must be >= 0, got {getattr(self, name)}")
        for name in ("fix_clear_count", "refused_fixes_limit", "overrun_streak"):
            if getattr(self, name) < 1:
                found.append(f"{name}: must be >= 1, got {getattr(self, name)}")
        return found + acceptance_problems(self.fix_qualities, self.heading_modes)

    def acceptance(self) -> Acceptance:
        """The GGA qualities and THS modes that steer (checked by problems() when the mission is
        read; ValueError here for settings that were not)."""
        return Acceptance.of(self.fix_qualities, self.heading_modes)


_NEVER_S = -math.inf
"""The time of what has not happened yet (a module name: update() compares with it every tick)."""
_EPSILON_S = 1e-6
"""Times on the run clock are whole nanoseconds in floats: a timeout of exactly 0.5 s is not passed
at 0.5 s plus a rounding error."""

CROSS_TRACK_CLOSING_M_S = 0.05
"""A cross-track error shrinking at least this fast (m/s) is being corrected: no alarm (a leg switch
at the 30 m acceptance radius starts the boat 15-22 m off the new leg, closing at about 0.4 m/s)."""
COURSE_CLOSING_DEG_S = 0.1
"""A course difference shrinking at least this fast (°/s) is a turn in progress: no alarm (the
model's full-rudder turn is about 0.6 °/s at 0.8 m/s)."""


class NotClosing:
    """A magnitude above a limit that has not shrunk by closing_per_s for hold_s.

    Judged over windows of hold_s from the first tick above the limit: at the end of a window the
    magnitude must be at least closing_per_s · hold_s below where the window began, else the limit
    is exceeded; a window that closed enough starts the next. Windows, not a derivative, so sensor
    noise cannot reset the timer."""

    def __init__(self, limit: float, hold_s: float, closing_per_s: float) -> None:
        self.limit, self.hold_s, self.closing_per_s = limit, hold_s, closing_per_s
        self._since: tuple[float, float] | None = None   # (window start s, magnitude then)

    def exceeded(self, t_s: float, magnitude: float) -> bool:
        if magnitude <= self.limit:
            self._since = None
            return False
        if self._since is None:
            self._since = (t_s, magnitude)
        start_s, start_value = self._since
        elapsed_s = t_s - start_s
        if elapsed_s < self.hold_s - 1e-9:
            return False
        if magnitude <= start_value - self.closing_per_s * elapsed_s:
            self._since = (t_s, magnitude)   # closing: judge the next window
            return False
        return True


def bounded_rudder(previous_deg: float, target_deg: float, rate_deg_s: float, dt_s: float) -> float:
    """The rudder command one tick on: towards target_deg by at most rate_deg_s · dt_s (no step)."""
    step_deg = rate_deg_s * dt_s
    return previous_deg + max(-step_deg, min(step_deg, target_deg - previous_deg))


class AlarmMatrix:
    """The alarms' conditions, fed sample by sample; :meth:`update` once per tick gives the events.

    Inputs (all with their time on the run's clock, s): :meth:`fix` and :meth:`heading` (a sample
    and the gates' verdict on it, hil.core.verdict: the matrix never judges a sample itself),
    :meth:`no_fix_reported`, :meth:`heading_invalid`, :meth:`actuator_feedback`, :meth:`command`
    (the rudder command sent), :meth:`track` (cross-track and course difference), :meth:`observe`
    (conditions seen outside the core), :meth:`acknowledge`.
    """

    def __init__(self, settings: FailsafeSettings) -> None:
        self.settings = settings
        # the timeouts update() compares with every tick, each with its _EPSILON_S added once
        self._fix_timeout_s = settings.dgps_timeout_s + _EPSILON_S
        self._heading_timeout_s = settings.heading_timeout_s + _EPSILON_S
        self._feedback_timeout_s = settings.actuator_timeout_s + _EPSILON_S
        # name -> (raised at, cause); an Alarm and its string are the same key
        self.active: dict[str, tuple[float, str]] = {}
        self.action = NORMAL
        self.awaiting_ack = False
        self._pending: list[Record] = []
        self._unacknowledged: set[str] = set()
        # position
        self._last_fix_s = -math.inf            # last fix of any quality
        self._fixes_in_row = 0                  # clear no_fix
        self._good_quality_in_row = 0           # clear degraded
        self._used_in_row = 0                   # clear refused
        self._refused_in_row = 0
        # heading
        self._last_heading_rx_s = -math.inf     # last heading sentence of any kind
        # actuators
        self._last_feedback_s = -math.inf
        self._expected_rudder_deg: float | None = None
        self._commanded_rudder_deg: float | None = None
        self._mismatch_since_s: float | None = None
        # track
        self._cross_track = NotClosing(settings.cross_track_limit_m, settings.cross_track_s,
                                       CROSS_TRACK_CLOSING_M_S)
        self._course = NotClosing(settings.course_difference_limit_deg, settings.course_difference_s,
                                  COURSE_CLOSING_DEG_S)
        self._external: dict[Alarm, str | None] = {}
        self._observed: set[str] = set()   # the observations present at the last update

    # -- raising and clearing ------------------------------------------------------------------
    def _set(self, t_s: float, name: str, active: bool, cause: str = "") -> None:
        if active and name not in self.active:
            kind = ALARMS[name]
            self.active[name] = (t_s, cause)
            if kind.action is not None:
                self._unacknowledged.add(name)
            self._pending.append(event(t_s, kind.level, f"alarm.{name}", f"{kind.text}: {cause}"))
        elif not active and name in self.active:
            kind = ALARMS[name]
            raised_s, _ = self.active.pop(name)
            self._pending.append(event(t_s, "info", f"alarm.{name}.cleared",
                                       f"{kind.text} cleared after {t_s - raised_s:.2f} s"
                                       + (f": {cause}" if cause else "")))

    # -- position ------------------------------------------------------------------------------
    def fix(self, t_s: float, quality: int, verdict: Verdict) -> None:
        """A fix of this GGA quality arrived and the gates judged it (verdict). One of a quality
        that does not steer still counts as a fix (the receiver is there); one refused for its
        value, area or jump does not (it is no fix of the boat)."""
        if not verdict.usable and verdict.reason is not Reason.QUALITY:
            self._fix_refused(t_s, f"plausibility: {verdict.reason}")
            return
        n = self.settings.fix_clear_count
        self._last_fix_s = t_s
        self._fixes_in_row += 1
        if self._fixes_in_row >= n and "position.no_fix" in self.active:
            self._set(t_s, "position.no_fix", False, f"{self._fixes_in_row} fixes in a row")
        if verdict.usable:
            self._good_quality_in_row += 1
            if self._good_quality_in_row >= n and "position.degraded" in self.active:
                self._set(t_s, "position.degraded", False,
                          f"{self._good_quality_in_row} fixes of quality {self.settings.fix_qualities}")
            self._fix_used(t_s)
            return
        self._good_quality_in_row = 0
        known = GGA_QUALITIES.get(quality)
        if known is not None and known.of_the_boat:
            self._set(t_s, "position.degraded", True, f"{quality_text(quality)}, fixes not used")
        else:
            self._fix_refused(t_s, f"{quality_text(quality)} is not a position of the boat")

    def _fix_refused(self, t_s: float, reason: str) -> None:
        """A fix the filter went without."""
        self._used_in_row = 0
        self._refused_in_row += 1
        if self._refused_in_row >= self.settings.refused_fixes_limit:
            self._set(t_s, "position.refused", True,
                      f"{self._refused_in_row} fixes in a row refused, last: {reason}")

    def _fix_used(self, t_s: float) -> None:
        """A fix went into the filter."""
        self._refused_in_row = 0
        self._used_in_row += 1
        if self._used_in_row >= self.settings.fix_clear_count and "position.refused" in self.active:
            self._set(t_s, "position.refused", False, f"{self._used_in_row} fixes in a row used")

    def no_fix_reported(self, t_s: float) -> None:
        """The receiver itself says it has no fix (GGA quality 0, RMC status V)."""
        self._fixes_in_row = 0
        self._set(t_s, "position.no_fix", True, "the receiver reports no fix")

    # -- heading -------------------------------------------------------------------------------
    def heading(self, t_s: float, verdict: Verdict) -> None:
        """A heading arrived (HDT or THS) and the gates judged it (verdict). One refused for its
        value or a jump is not heard at all (the heading goes missing by its timeout)."""
        reason = verdict.reason
        if reason is None:  # usable: the heading is there (every heading)
            self._last_heading_rx_s = t_s
            if not self.active:
                return  # no alarm to clear
        elif reason is _VALUE or reason is _JUMP:
            return
        elif reason is _MODE:
            self.heading_invalid(t_s, verdict.text)
            return
        self._last_heading_rx_s = t_s
        # _set of an alarm to False that is not active does nothing: not called (every heading)
        active = self.active
        if reason is _FROZEN:
            self._set(t_s, "heading.frozen", True, verdict.text)
        elif "heading.frozen" in active:
            self._set(t_s, "heading.frozen", False, "the heading changes again")
        if "heading.missing" in active:
            self._set(t_s, "heading.missing", False, "headings again")
        if verdict.usable and "heading.invalid" in active:
            self._set(t_s, "heading.invalid", False, "valid headings again")

    def heading_invalid(self, t_s: float, cause: str = "THS mode V") -> None:
        """The gyro itself says its heading is not valid."""
        self._last_heading_rx_s = t_s
        self._set(t_s, "heading.invalid", True, cause)

    # -- actuators -----------------------------------------------------------------------------
    def actuator_feedback(self, t_s: float, rudder_deg: float) -> None:
        """The actual rudder angle arrived: compared with a gear that follows the command."""
        s = self.settings
        if self._expected_rudder_deg is None or self._commanded_rudder_deg is None:
            self._expected_rudder_deg = rudder_deg
        else:  # bounded_rudder written out, min and max too (hil/core/controllers.py: clamps written out)
            dt_s = t_s - self._last_feedback_s
            step_deg = s.steering_rate_deg_s * (dt_s if dt_s > 0.0 else 0.0)
            previous_deg = self._expected_rudder_deg
            move_deg = self._commanded_rudder_deg - previous_deg
            move_deg = move_deg if move_deg < step_deg else step_deg
            self._expected_rudder_deg = previous_deg + (move_deg if move_deg > -step_deg else -step_deg)
        self._last_feedback_s = t_s
        error_deg = rudder_deg - self._expected_rudder_deg
        if abs(error_deg) > s.rudder_tolerance_deg:
            if self._mismatch_since_s is None:
                self._mismatch_since_s = t_s
            if t_s - self._mismatch_since_s >= s.rudder_mismatch_s - 1e-9:
                self._set(t_s, NOT_FOLLOWING, True,
                          f"rudder {rudder_deg:+.1f}° where {self._expected_rudder_deg:+.1f}° was "
                          f"expected for {t_s - self._mismatch_since_s:.1f} s")
        else:
            self._mismatch_since_s = None
            if NOT_FOLLOWING in self.active:
                self._set(t_s, NOT_FOLLOWING, False, "the rudder follows again")

    def command(self, rudder_cmd_deg: float) -> None:
        """The rudder command sent this tick (what the gear should now follow)."""
        self._commanded_rudder_deg = rudder_cmd_deg

    # -- track ---------------------------------------------------------------------------------
    def track(self, t_s: float, cross_track_m: float, course_difference_deg: float) -> None:
        """Cross-track error (m) and track course minus heading (deg), once per tick."""
        s = self.settings
        active = self.active
        if self._cross_track.exceeded(t_s, abs(cross_track_m)):
            self._set(t_s, CROSS_TRACK, True,
                      f"{cross_track_m:+.1f} m off track (limit {s.cross_track_limit_m:g} m), "
                      f"not closing for {s.cross_track_s:g} s")
        elif CROSS_TRACK in active and abs(cross_track_m) < 0.8 * s.cross_track_limit_m:
            self._set(t_s, CROSS_TRACK, False, f"{cross_track_m:+.1f} m off track")
        if self._course.exceeded(t_s, abs(course_difference_deg)):
            self._set(t_s, COURSE_DIFFERENCE, True,
                      f"heading {course_difference_deg:+.1f}° off the track course (limit "
                      f"{s.course_difference_limit_deg:g}°), not closing for {s.course_difference_s:g} s")
        elif (COURSE_DIFFERENCE in active
              and abs(course_difference_deg) < 0.8 * s.course_difference_limit_deg):
            self._set(t_s, COURSE_DIFFERENCE, False,
                      f"{course_difference_deg:+.1f}° off the track course")

    # -- from outside the core -----------------------------------------------------------------
    def observe(self, name: Alarm | str, cause: str | None) -> None:
        """A condition seen outside the core: cause text while it holds, None when it is gone.
        Takes effect at the next update(), which logs its appearing and going
        (:func:`observation_event`) so replay can feed it back."""
        if name not in EXTERNAL_ALARMS:
            raise ValueError(f"{name!r} is not an alarm observed outside the core")
        self._external[Alarm(name)] = cause

    def acknowledge(self, t_s: float, who: str = "operator") -> None:
        """The operator has seen the alarms: allows the return to track control once all clear."""
        names = sorted(self._unacknowledged | set(self.active))
        self._unacknowledged.clear()
        self._pending.append(event(t_s, "info", ACKNOWLEDGED_EVENT,
                                   f"{who} acknowledged: {', '.join(names) if names else 'no alarms'}"))

    # -- the tick ------------------------------------------------------------------------------
    def update(self, t_s: float) -> tuple[Action, list[Record]]:
        """Evaluate the timeouts at tick t_s; return the action and the events since the last tick."""
        if self._external or self._observed:  # nothing was ever observed in most runs
            self._log_observations(t_s)
        if self._last_fix_s == _NEVER_S:  # timeouts count from the first tick (the step waits
            self._last_fix_s = t_s         # for a first fix and heading before it asks)
        if self._last_heading_rx_s == _NEVER_S:
            self._last_heading_rx_s = t_s
        if t_s - self._last_fix_s > self._fix_timeout_s:
            self._fixes_in_row = 0
            self._set(t_s, NO_FIX, True, f"no fix for {t_s - self._last_fix_s:.2f} s")
        if t_s - self._last_heading_rx_s > self._heading_timeout_s:
            self._set(t_s, MISSING, True,
                      f"no heading for {t_s - self._last_heading_rx_s:.2f} s")
        stale = (self._last_feedback_s > _NEVER_S
                 and t_s - self._last_feedback_s > self._feedback_timeout_s)
        external, active = self._external, self.active
        link_cause = external.get(LINK_LOST) if external else None
        if stale or link_cause is not None:
            self._set(t_s, LINK_LOST, True,
                      link_cause if link_cause is not None else
                      f"no actuator feedback for {t_s - self._last_feedback_s:.2f} s")
        elif LINK_LOST in active:
            self._set(t_s, LINK_LOST, False, "feedback again")
        if external or active:  # else no observed alarm to raise or clear
            for name in OBSERVED_ONLY:
                cause = external.get(name)
                if (cause is not None) != (name in active):
                    self._set(t_s, name, cause is not None, cause or "")
        if active or self.action != NORMAL or self.awaiting_ack:
            self._choose_action(t_s)
        records, self._pending = self._pending, []
        return self.action, records

    def _log_observations(self, t_s: float) -> None:
        """An /events record for each observation that appeared or went since the last update."""
        if not self._external and not self._observed:
            return  # nothing was ever observed (every tick of most runs)
        for name in EXTERNAL_ALARMS:
            cause = self._external.get(name)
            if (cause is not None) == (name in self._observed):
                continue
            if cause is not None:
                self._observed.add(name)
            else:
                self._observed.discard(name)
            self._pending.append(observation_event(t_s, name, cause))

    def _called_for(self, t_s: float) -> tuple[Action, str]:
        """The most conservative action the active alarms call for, and the alarm that calls for it."""
        wanted, because = NORMAL, ""
        for name, (_raised_s, cause) in self.active.items():
            action = ALARMS[name].action
            if action is None:
                continue
            if name in POSITION_ALARMS:
                dr_since_s = min(self.active[n][0] for n in POSITION_ALARMS if n in self.active)
                if t_s - dr_since_s > self.settings.dead_reckoning_max_s:
                    action = HOLD_HEADING
                    cause = f"dead reckoning for {t_s - dr_since_s:.1f} s"
            if ACTIONS.index(action) > ACTIONS.index(wanted):
                wanted, because = action, f"{name}: {cause}"
        return wanted, because

    def _choose_action(self, t_s: float) -> None:
        wanted, because = self._called_for(t_s)
        if (wanted == NORMAL and self.action != NORMAL and self.settings.acknowledge
                and self._unacknowledged):
            if not self.awaiting_ack:
                self.awaiting_ack = True
                self._pending.append(event(
                    t_s, "warning", "failsafe.awaiting_ack",
                    f"every cause cleared; {ACTION_TEXT[self.action]} until the operator acknowledges "
                    f"({', '.join(sorted(self._unacknowledged))})"))
            return
        self.awaiting_ack = False
        if wanted == self.action:
            return
        text = (f"{self.action} -> {wanted}: {ACTION_TEXT[wanted]}"
                + (f" ({because})" if because else " (every cause cleared)"))
        level = "info" if wanted == NORMAL else ("error" if ACTIONS.index(wanted) >= 3 else "warning")
        self._pending.append(event(t_s, level, f"failsafe.{wanted}", text))
        self.action = wanted

    def take_events(self) -> list[Record]:
        """The events raised since the last update() or take_events()."""
        records, self._pending = self._pending, []
        return records

    @property
    def names(self) -> tuple[str, ...]:
        """The active alarms' names, sorted."""
        return tuple(sorted(self.active))
