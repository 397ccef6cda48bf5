"""MAVLink actuator link: rudder and propeller commands to an autopilot board, its servo outputs back.

Usage::

    link = MavlinkActuatorLink("/dev/ttyACM0?baud=115200", ActuatorCalibration(), on_message, on_event,
                               vehicle="ardupilot-rover", feedback_rate_hz=10.0)
    link.start()
    link.send_command(rudder_cmd_deg=5.0, propeller_cmd=318.0)   # every tick of the loop
    state = link.latest_state()       # hil.base.samples.ActuatorState | None (None: none, or stale)
    health = link.health()            # LinkHealth: link up, vehicle, armed, mode, feedback age, alarms
    alarms = link.active_alarms()     # {Alarm.ACTUATOR_DISARMED: LinkAlarm(cause, raised_s)}
    link.stop()                       # midships/stop until confirmed or 1 s, release, close

Transports, URLs and binding: :mod:`drivers.mavlink_transport` (MAVLink 2, ardupilotmega dialect; no
socket on all interfaces unless the URL asks; on ``udpin`` commands only to the pinned vehicle's
address). Signing: :mod:`drivers.mavlink_signing` (``signing_key``: every packet out signed, every
unsigned or badly signed packet in refused and counted). Vehicle kinds: :mod:`drivers.vehicle_profile`.

We are a companion computer, not a ground station: heartbeats go out at 1 Hz as
MAV_TYPE_ONBOARD_CONTROLLER with MAV_AUTOPILOT_INVALID, from system 255 (ArduPilot's default
SYSID_MYGCS, which its RC_CHANNELS_OVERRIDE handler requires) and component
MAV_COMP_ID_ONBOARD_COMPUTER (191).

**The vehicle** is pinned once and never re-targeted: by ``target_system`` (and ``target_component``)
when given, else the first heartbeat of a vehicle (not a GCS, companion, gimbal or ADS-B) whose
autopilot is the profile's kind. Its address is pinned with it (UDP): messages from the pinned ids at
another address, and heartbeats of any other vehicle, are not believed: counted (``wrong_address``,
``second_vehicle``) and the alarm ``actuator.second_vehicle`` raised. Only the pinned vehicle's
heartbeats keep the link up, only its SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS become the state,
only its COMMAND_ACKs count. No command is sent before a vehicle is pinned (``unsent_no_vehicle``).

**Once pinned**: MAV_CMD_SET_MESSAGE_INTERVAL asks for the profile's feedback message at
``feedback_rate_hz`` (Rover streams SERVO_OUTPUT_RAW at 1 Hz otherwise), repeated every
:data:`REQUEST_PERIOD_S` while the measured rate (over :data:`RATE_WINDOW_S`) is below half the rate
asked for; with ``check_parameters`` the board's RC input and servo output calibration are read with
PARAM_REQUEST_READ and compared with ours (event ``mavlink.parameter_mismatch`` per difference,
``mavlink.parameters_checked`` at the end); with ``request_mode`` / ``request_arm`` the mode the method
needs is asked for (MAV_CMD_DO_SET_MODE) and arming (MAV_CMD_COMPONENT_ARM_DISARM), at most every
:data:`REQUEST_PERIOD_S`; otherwise the gateway never changes the board's mode or arms it.

**Alarms** (:data:`ALARMS`), each by its one name (hil.base.alarm_names.Alarm) with its cause, held
as values: ``active_alarms()`` (what the run polls each tick and hands to the alarm matrix,
hil/run/link_alarms.py, which raises them on /events as ``alarm.<name>``) and ``health().alarms``.
The link emits no event of its own for them, so each has the one name from here to the report:

- ``actuator.link_lost``: see *Link lost* below;
- ``actuator.feedback_missing``: ``FEEDBACK_CHECK_S`` after the first request the feedback rate is
  below half the rate asked for (cleared at 80 %);
- ``actuator.feedback_stale``: the newest feedback is older than ``feedback_timeout_s``;
  ``latest_state()`` then returns None (cleared by the next feedback);
- ``actuator.disarmed`` / ``actuator.wrong_mode``: the pinned vehicle's heartbeat says disarmed
  (base_mode bit 128) or not in the mode the method needs (Rover: MANUAL for RC overrides), while
  control is expected (from start to stop); commands sent meanwhile are counted
  ``commands_not_applied``, not ``commands_applied``;
- ``actuator.command_refused``: a COMMAND_ACK other than ACCEPTED / IN_PROGRESS (cleared when that
  command is accepted later);
- ``actuator.second_vehicle``: see above (stays raised for the run).

**Link lost**: no heartbeat of the pinned vehicle for ``link_timeout_s`` (default 2.0 s). A timer
thread of its own checks it and the feedback age at their exact deadlines, so neither waits for a
reconnect, a blocked open or a busy read (within the timeout plus the timer's wake-up latency). The
link then raises ``actuator.link_lost``, emits ``mavlink.link_lost`` and keeps going: heartbeats and
commands are still sent, a stream transport that failed is reopened with back-off 0.25 s doubling
to 2 s (drivers.backoff, as the line readers'), and the first heartbeat after that clears the alarm
and emits ``mavlink.link_regained``.

**Commands**: ``send_command`` only stores the command and wakes the I/O thread. The I/O thread sends
each new command at once, and resends the last one every :data:`RESEND_PERIOD_S` = 0.2 s. Methods
(only those the profile implements; ArduPilot Rover: RC_CHANNELS_OVERRIDE only):

- ``rc_override``: RC_CHANNELS_OVERRIDE with the two PWM values of the *command* (RC input)
  calibration, dead zone compensated; the other channels "ignore" (UINT16_MAX for 1-8, 0 for 9-18).
- ``actuator_target``: SET_ACTUATOR_CONTROL_TARGET, controls[channel-1] = the normalized value.
- ``do_set_actuator``: COMMAND_LONG MAV_CMD_DO_SET_ACTUATOR, param(channel), others NaN (ignore).

**Feedback**: SERVO_OUTPUT_RAW (port 0) or ACTUATOR_OUTPUT_STATUS of the pinned vehicle, read with the
*feedback* (servo output) calibration; a channel reading 0 is unused. Reading drains everything the
transport holds at each wake-up (:func:`drivers.mavlink_transport.read_available`) and keeps the
newest state, so a burst of noise or a backlog cannot make the feedback old.

**Shutdown** (``stop()``; a link that never sent a command, as ``hil preflight``'s, sends nothing
and only closes): midships and stop are sent every :data:`STOP_REPEAT_S` until a feedback
message newer than the first stop shows both outputs at their trim (± :data:`STOP_TOLERANCE_US`) or
:data:`STOP_CONFIRM_S` = 1 s has passed (``mavlink.stop_confirmed`` / ``mavlink.stop_unconfirmed``);
then, for RC overrides, the two channels are *released* as the MAVLink spec says (0 on channels 1-8,
UINT16_MAX-1 on 9-18; the others "ignore"), sent three times, and the link keeps reading for
:data:`CLOSE_LINGER_S` before it closes (ArduPilot SITL drops bytes that arrive just before a TCP
close).

**Logging**: every message in and out goes to ``on_message(direction, t_s, fields)`` (fields from
``msg.to_dict()``, bytes as hex, NaN and infinities as None so the log's JSON stays JSON); bad packets
are counted, not logged, with an event at most every 5 s. Callbacks run on the link's threads and must
be quick; an exception from one is counted, never raised. ``on_event(level, name, message)``, level
one of "debug", "info", "warning", "error".
"""
from __future__ import annotations

import math
import select
import socket
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from drivers.backoff import backoff_delays
from drivers.calibration import ActuatorCalibration, PwmChannel
from drivers.mavlink_gcs import GroundStationOutbox
from drivers.mavlink_signing import enable_signing, is_signature_refusal, refusal_kind
from drivers.mavlink_transport import (
    DIALECT,
    UdpConnection,
    mavlink2,
    mavutil,
    may_concern,
    open_mavlink,
    parse_url,
    read_available,
)
from drivers.vehicle_profile import DEFAULT_PROFILE, VehicleProfile, profile
from hil.base.alarm_names import LINK_ALARMS, Alarm
from hil.base.samples import ActuatorState

__all__ = ["ALARMS", "DIALECT", "HEARTBEAT_PERIOD_S", "RESEND_PERIOD_S", "UINT16_MAX", "LinkAlarm",
           "LinkHealth", "MavlinkActuatorLink", "command_messages", "feedback_pwm",
           "is_vehicle_heartbeat", "json_safe", "mavlink2", "message_fields", "open_mavlink",
           "parse_url", "release_message"]

HEARTBEAT_PERIOD_S = 1.0
RESEND_PERIOD_S = 0.2
BACKOFF_MIN_S = 0.25
BACKOFF_MAX_S = 2.0
BAD_DATA_EVENT_PERIOD_S = 5.0
REQUEST_PERIOD_S = 2.0
"""Repeat period of the interval request, mode/arm requests and unanswered parameter reads (s)."""
RATE_WINDOW_S = 2.0
FEEDBACK_CHECK_S = 3.0
"""Time after the first feedback request before a low feedback rate is an alarm (s)."""
STOP_REPEAT_S = 0.1
STOP_CONFIRM_S = 1.0
STOP_TOLERANCE_US = 3
RELEASE_REPEATS = 3
CLOSE_LINGER_S = 0.3
PARAM_TOLERANCE = 0.5
UINT16_MAX = 65535
WATCH_MAX_SLEEP_S = 0.25

OnMessage = Callable[[str, float, dict[str, Any]], None]
OnEvent = Callable[[str, str, str], None]

_NOT_VEHICLE_TYPES = frozenset({mavlink2.MAV_TYPE_GCS, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                                mavlink2.MAV_TYPE_GIMBAL, mavlink2.MAV_TYPE_ADSB})
_ACK_OK = frozenset({mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_IN_PROGRESS})
_RESULT_NAMES = {value: entry.name for value, entry in mavlink2.enums["MAV_RESULT"].items()}
_COMMAND_NAMES = {value: entry.name for value, entry in mavlink2.enums["MAV_CMD"].items()}


# --- messages ---------------------------------------------------------------------------------------

def json_safe(value: Any) -> Any:
    """value with NaN and ±inf floats (also inside lists) replaced by None, bytes by hex."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).hex()
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    return value


def message_fields(msg: Any) -> dict[str, Any]:
    """msg.to_dict() made loggable as JSON: bytes as hex, NaN/inf as None (null)."""
    return {key: json_safe(value) for key, value in msg.to_dict().items()}


def is_vehicle_heartbeat(msg: Any) -> bool:
    """A heartbeat from a vehicle's autopilot (not a GCS, companion computer, gimbal or ADS-B)."""
    return msg.type not in _NOT_VEHICLE_TYPES and msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID


def feedback_pwm(msg: Any, channel: int) -> float | None:
    """PWM (µs) of a 1-based output channel in SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS, or None.

    None for other messages, another SERVO_OUTPUT_RAW port, or a channel reading 0 (unused).
    """
    mtype = msg.get_type()
    if mtype == "SERVO_OUTPUT_RAW":
        if msg.port != 0 or not 1 <= channel <= 16:
            return None
        value = getattr(msg, f"servo{channel}_raw", 0) or 0
    elif mtype == "ACTUATOR_OUTPUT_STATUS":
        if not 1 <= channel <= len(msg.actuator):
            return None
        value = msg.actuator[channel - 1]
    else:
        return None
    return float(value) if value and math.isfinite(value) else None


def _override_channels() -> list[int]:
    return [UINT16_MAX] * 8 + [0] * 10  # "ignore" in both halves of RC_CHANNELS_OVERRIDE


def command_messages(mav: mavlink2.MAVLink, calibration: ActuatorCalibration, target: tuple[int, int],
                     rudder_cmd_deg: float, propeller_cmd: float, time_usec: int) -> list[Any]:
    """The MAVLink message(s) that command rudder and propeller by the calibration's method."""
    system, component = target
    if calibration.method == "rc_override":
        channels = _override_channels()
        channels[calibration.rudder.channel - 1] = calibration.rudder_deg_to_pwm(rudder_cmd_deg)
        channels[calibration.throttle.channel - 1] = calibration.propeller_to_pwm(propeller_cmd)
        return [mav.rc_channels_override_encode(system, component, *channels)]
    values = {calibration.rudder.channel: calibration.rudder_deg_to_normalized(rudder_cmd_deg),
              calibration.throttle.channel: calibration.propeller_to_normalized(propeller_cmd)}
    if calibration.method == "actuator_target":
        controls = [0.0] * 8
        for channel, value in values.items():
            controls[channel - 1] = value
        return [mav.set_actuator_control_target_encode(time_usec, calibration.control_group,
                                                       system, component, controls)]
    messages = []
    for set_index in sorted({(channel - 1) // 6 for channel in values}):
        params = [math.nan] * 6
        for channel, value in values.items():
            if (channel - 1) // 6 == set_index:
                params[(channel - 1) % 6] = value
        messages.append(mav.command_long_encode(system, component, mavlink2.MAV_CMD_DO_SET_ACTUATOR,
                                                0, *params, float(set_index)))
    return messages


def release_message(mav: mavlink2.MAVLink, calibration: ActuatorCalibration,
                    target: tuple[int, int]) -> Any:
    """RC_CHANNELS_OVERRIDE releasing our two channels back to the RC radio (spec: 0 on 1-8,
    UINT16_MAX-1 on 9-18), every other channel "ignore"."""
    channels = _override_channels()
    for channel in (calibration.rudder.channel, calibration.throttle.channel):
        channels[channel - 1] = 0 if channel <= 8 else UINT16_MAX - 1
    return mav.rc_channels_override_encode(*target, *channels)


def expected_parameters(calibration: ActuatorCalibration, prefixes: tuple[str, str]
                        ) -> dict[str, float]:
    """Board parameter name → the value our calibration implies (ArduPilot names)."""
    rc, servo = prefixes
    expected: dict[str, float] = {}

    def add(prefix: str, channel: PwmChannel, dead_zone: bool) -> None:
        n = channel.channel
        expected[f"{prefix}{n}_MIN"] = channel.min_us
        expected[f"{prefix}{n}_TRIM"] = channel.trim_us
        expected[f"{prefix}{n}_MAX"] = channel.max_us
        expected[f"{prefix}{n}_REVERSED"] = int(channel.reversed)
        if dead_zone:
            expected[f"{prefix}{n}_DZ"] = channel.dead_zone_us

    add(rc, calibration.rudder, True)
    add(rc, calibration.throttle, True)
    add(servo, calibration.rudder_feedback, False)
    add(servo, calibration.throttle_feedback, False)
    return expected


def checked_profile(url: str, calibration: ActuatorCalibration, vehicle: str, link_timeout_s: float,
                    feedback_rate_hz: float, feedback_timeout_s: float) -> VehicleProfile:
    """The vehicle's profile once the link's options are known usable; ValueError (a configuration
    error, raised at construction and not later in the I/O thread) otherwise."""
    parse_url(url)
    if not link_timeout_s > HEARTBEAT_PERIOD_S:
        raise ValueError(f"link timeout {link_timeout_s} s must exceed the heartbeat period")
    found = profile(vehicle)
    if calibration.method not in found.methods:
        raise ValueError(f"vehicle {vehicle!r} does not implement {calibration.method!r} "
                         f"(it offers {', '.join(found.methods)})")
    if not feedback_rate_hz > 0.0 or not feedback_timeout_s > 0.0:
        raise ValueError("feedback rate and timeout must be positive")
    return found


# --- health -----------------------------------------------------------------------------------------

ALARMS = LINK_ALARMS
"""The alarms the link raises, by their one name (hil.base.alarm_names)."""


@dataclass(frozen=True)
class LinkAlarm:
    """One of the link's alarms while it is raised: why, and since when (s, the link's clock)."""
    cause: str
    raised_s: float


@dataclass(frozen=True)
class LinkHealth:
    """The link's state at one instant (for alarms, status lines and a later alarm matrix).

    vehicle: pinned (system, component) or None; armed/mode: from its last heartbeat (None/"unknown"
    before one); feedback_age_s: since the newest feedback (None before any); feedback_rate_hz:
    measured over the last RATE_WINDOW_S; alarms: the active ones of :data:`ALARMS`.
    """
    link_up: bool
    vehicle: tuple[int, int] | None
    armed: bool | None
    mode: str
    feedback_age_s: float | None
    feedback_stale: bool
    feedback_rate_hz: float
    alarms: tuple[Alarm, ...]
    counts: dict[str, int] = field(default_factory=dict)


# --- the link ---------------------------------------------------------------------------------------

class MavlinkActuatorLink:
    """Commands and feedback over one MAVLink connection: I/O on one thread, timers on another.

    ``counts``: "in", "out", "bad_data", "unknown", "heartbeats_in", "heartbeats_out", "io_errors",
    "callback_errors", "invalid_commands", "commands_applied", "commands_not_applied",
    "unsent_no_vehicle", "feedback_in", "second_vehicle", "wrong_address", "other_sources",
    "unsigned_refused", "bad_signature", "command_refused", "parameter_mismatches".
    """

    def __init__(self, url: str, calibration: ActuatorCalibration, on_message: OnMessage,
                 on_event: OnEvent, clock: Callable[[], float] = time.monotonic,
                 link_timeout_s: float = 2.0, system_id: int = 255,
                 component_id: int = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER,
                 target_system: int | None = None, target_component: int | None = None, *,
                 vehicle: str = DEFAULT_PROFILE, feedback_rate_hz: float = 10.0,
                 feedback_timeout_s: float = 0.5, request_mode: bool = False,
                 request_arm: bool = False, check_parameters: bool = False,
                 signing_key: bytes | None = None, signing_link_id: int = 0,
                 local_address: str | None = None) -> None:
        self.profile: VehicleProfile = checked_profile(url, calibration, vehicle, link_timeout_s,
                                                       feedback_rate_hz, feedback_timeout_s)
        if signing_key is not None:
            enable_signing(mavlink2.MAVLink(None), signing_key, signing_link_id)  # validates now
        self.url = url
        self.calibration = calibration
        self.link_timeout_s = link_timeout_s
        self.feedback_rate_hz = feedback_rate_hz
        self.feedback_timeout_s = feedback_timeout_s
        self.system_id = system_id
        self.component_id = component_id
        self.request_mode = request_mode
        self.request_arm = request_arm
        self.check_parameters = check_parameters and self.profile.parameters is not None
        self.local_address = local_address
        self.counts: Counter[str] = Counter()
        self.parameters: dict[str, float] = {}
        self.alarm_raises: Counter[Alarm] = Counter()  # how often each alarm was raised
        self.expect_control = True
        self.ground_station = GroundStationOutbox()  # texts and values for the GCS (mavlink_gcs.py)
        self._signing = (signing_key, signing_link_id)
        self._on_message = on_message
        self._on_event = on_event
        self._clock = clock
        self._fixed = (target_system, target_component)
        self._lock = threading.RLock()
        self._init_vehicle_state()
        self._init_io_state()

    def _init_vehicle_state(self) -> None:
        """What the link knows of its vehicle: none pinned, nothing heard, no alarm."""
        self._vehicle: tuple[int, int] | None = None
        self._vehicle_address: Any = None
        self._command: tuple[float, float] | None = None
        self._command_new = False
        self._ever_commanded = False  # a link that never commanded (a preflight) stops nothing
        self._state: ActuatorState | None = None
        self._feedback_pwm: tuple[float, float] | None = None
        self._feedback_times: deque[float] = deque()
        self._last_heartbeat_in_s: float | None = None
        self._armed: bool | None = None
        self._custom_mode: int | None = None
        self._link_up = False
        self._lost_reported = False
        self._alarms: dict[Alarm, LinkAlarm] = {}
        self._refused: dict[int, str] = {}
        self._second_vehicles: set[tuple[int, int]] = set()

    def _init_io_state(self) -> None:
        """The threads, the wake-up socket pair, the connection and the times of what is sent."""
        self._stopping = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._thread: threading.Thread | None = None
        self._watch_thread: threading.Thread | None = None
        self._conn: mavutil.mavfile | None = None
        self._started_s = 0.0
        self._next_heartbeat_s = 0.0
        self._last_command_out_s = -math.inf
        self._last_bad_event_s = -math.inf
        self._last_refusal_event_s = -math.inf
        self._first_request_s: float | None = None
        self._next_request_s = 0.0
        self._next_mode_request_s = 0.0
        self._param_asked: dict[str, int] = {}
        self._next_param_s = 0.0
        self._params_reported = False

    # --- the loop's side: cheap, non-blocking -----------------------------------------------------

    def start(self) -> MavlinkActuatorLink:
        """Start the I/O thread (it opens the connection) and the timer thread; returns self."""
        if self._thread is None:
            self._started_s = self._clock()
            self._thread = threading.Thread(target=self._run, name=f"mavlink {self.url}", daemon=True)
            self._watch_thread = threading.Thread(target=self._watch, name=f"mavlink timer {self.url}",
                                                  daemon=True)
            self._thread.start()
            self._watch_thread.start()
        return self

    def send_command(self, rudder_cmd_deg: float, propeller_cmd: float) -> None:
        """Queue the latest command (deg, + bow to port; propeller units). Never blocks or raises.

        A non-finite value is replaced by the safe command (midships, stop) and an event.
        """
        if not (math.isfinite(rudder_cmd_deg) and math.isfinite(propeller_cmd)):
            self.counts["invalid_commands"] += 1
            self._event("error", "mavlink.invalid_command",
                        f"non-finite command rudder={rudder_cmd_deg} propeller={propeller_cmd}: "
                        "sending midships and stop")
            rudder_cmd_deg, propeller_cmd = 0.0, 0.0
        with self._lock:
            if self._stopping.is_set():
                return  # the shutdown sequence owns the command now
            self._command = (float(rudder_cmd_deg), float(propeller_cmd))
            self._ever_commanded = True
            self._command_new = True
        self._wake()

    def latest_state(self) -> ActuatorState | None:
        """The newest feedback (rudder deg, propeller units, arrival t_s); None before any and
        while it is older than feedback_timeout_s (stale)."""
        with self._lock:
            state = self._state
        if state is None or self._clock() - state.t_s > self.feedback_timeout_s:
            return None
        return state

    def health(self) -> LinkHealth:
        """A consistent snapshot of the link's state (see :class:`LinkHealth`)."""
        now = self._clock()
        with self._lock:
            age = None if self._state is None else now - self._state.t_s
            return LinkHealth(
                link_up=self._link_up, vehicle=self._vehicle, armed=self._armed,
                mode=self.profile.mode_name(self._custom_mode), feedback_age_s=age,
                feedback_stale=age is not None and age > self.feedback_timeout_s,
                feedback_rate_hz=self._feedback_rate(now), alarms=tuple(sorted(self._alarms)),
                counts=dict(self.counts))

    def active_alarms(self) -> dict[Alarm, LinkAlarm]:
        """The link's raised alarms (of :data:`ALARMS`), each with its cause and time: a snapshot the
        run polls each tick (hil/run/link_alarms.py) and hands to the alarm matrix."""
        with self._lock:
            return dict(self._alarms)

    def send_statustext(self, level: str, text: str) -> None:
        """Queue a text for the ground station: STATUSTEXT, severity from the event level, chunked
        when longer than 50 bytes (drivers/mavlink_gcs.py). Never blocks or raises."""
        self.ground_station.put_text(level, text)
        self._wake()

    def send_named_values(self, values: dict[str, float]) -> None:
        """Queue values for the ground station: one NAMED_VALUE_FLOAT each (names of 1-10 ASCII
        characters, else ValueError), stamped with the link's milliseconds since start."""
        self.ground_station.put_values(values)
        self._wake()

    @property
    def link_up(self) -> bool:
        """True while heartbeats of the pinned vehicle arrive within link_timeout_s."""
        return self._link_up

    @property
    def target(self) -> tuple[int, int]:
        """(system, component) commands are addressed to: the pinned vehicle, else the configured
        or default ids (1, 1)."""
        if self._vehicle is not None:
            return self._vehicle
        return (self._fixed[0] or 1, self._fixed[1] or 1)

    @property
    def local_socket_address(self) -> Any:
        """The bound local address of the open connection's socket (None: none or serial)."""
        conn = self._conn
        return getattr(conn, "local_address", None) if conn is not None else None

    def stop(self, timeout_s: float = 6.0) -> None:
        """The shutdown sequence (module docstring: about 1.5 s at most), then join the threads
        (timeout_s each: generous, so a loaded machine still logs the release before the log closes)."""
        with self._lock:
            self.expect_control = False
            if self._ever_commanded:
                self._command = (0.0, 0.0)
                self._command_new = True
        self._stopping.set()
        self._wake()
        for thread in (self._thread, self._watch_thread):
            # a Ctrl-C between a thread's construction and its start leaves one never started
            if thread is not None and thread.ident is not None:
                thread.join(timeout_s)
        self._wake_r.close()
        self._wake_w.close()

    # --- alarms -----------------------------------------------------------------------------------

    def _raise_alarm(self, alarm: Alarm, cause: str) -> None:
        """Raise the alarm with its cause, now; one already raised keeps its first cause and time."""
        with self._lock:
            if alarm not in self._alarms:
                self._alarms[alarm] = LinkAlarm(cause, self._clock())
                self.alarm_raises[alarm] += 1

    def _clear_alarm(self, alarm: Alarm) -> None:
        with self._lock:
            self._alarms.pop(alarm, None)

    # --- the timer thread -------------------------------------------------------------------------

    def _watch(self) -> None:
        while not self._stopping.is_set():
            now = self._clock()
            self._check_timers(now)
            with self._lock:
                deadlines = [self._link_deadline_s()]
                if self._state is not None and Alarm.ACTUATOR_FEEDBACK_STALE not in self._alarms:
                    deadlines.append(self._state.t_s + self.feedback_timeout_s)
            wait_s = min(min(deadlines) - now, WATCH_MAX_SLEEP_S)
            self._stopping.wait(max(wait_s, 0.0) + 1e-4)

    def _check_timers(self, now: float) -> None:
        self._check_link(now)
        with self._lock:
            state, expect = self._state, self.expect_control
            rate = self._feedback_rate(now)
            first = self._first_request_s
        if state is not None and now - state.t_s > self.feedback_timeout_s:
            self._raise_alarm(Alarm.ACTUATOR_FEEDBACK_STALE,
                              f"actuator feedback {now - state.t_s:.2f} s old "
                              f"(limit {self.feedback_timeout_s:g} s)")
        if expect and first is not None and now - first >= FEEDBACK_CHECK_S:
            if rate < 0.5 * self.feedback_rate_hz:
                self._raise_alarm(Alarm.ACTUATOR_FEEDBACK_MISSING,
                                  f"feedback at {rate:.1f} Hz, asked for {self.feedback_rate_hz:g} Hz")
            elif rate >= 0.8 * self.feedback_rate_hz:
                self._clear_alarm(Alarm.ACTUATOR_FEEDBACK_MISSING)

    def _feedback_rate(self, now: float) -> float:
        times = self._feedback_times
        while times and times[0] < now - RATE_WINDOW_S:
            times.popleft()
        return len(times) / RATE_WINDOW_S

    def _link_deadline_s(self) -> float:
        if self._lost_reported:
            return math.inf
        last = self._last_heartbeat_in_s if self._last_heartbeat_in_s is not None else self._started_s
        return last + self.link_timeout_s

    def _check_link(self, now: float) -> None:
        with self._lock:
            if self._lost_reported or now < self._link_deadline_s():
                return
            self._link_up = False
            self._lost_reported = True
            last = self._last_heartbeat_in_s
        since = "since start" if last is None else f"for {now - last:.2f} s"
        self._raise_alarm(Alarm.ACTUATOR_LINK_LOST, f"no vehicle heartbeat {since}")
        self._event("warning", "mavlink.link_lost",
                    f"no vehicle heartbeat on {self.url} {since} (timeout {self.link_timeout_s} s)")

    # --- the I/O thread ---------------------------------------------------------------------------

    def _run(self) -> None:
        delays = None   # the back-off of the current outage (None: the connection is fine)
        while not self._stopping.is_set():
            if self._conn is None:
                try:
                    self._conn = self._open()
                except Exception as exc:  # noqa: BLE001 - any open failure is retried
                    if delays is None:
                        self._event("warning", "mavlink.open_failed", f"{self.url}: {exc}; retrying")
                        delays = backoff_delays(BACKOFF_MIN_S, BACKOFF_MAX_S)
                    self._stopping.wait(next(delays))
                    continue
                if delays is not None:
                    self._event("info", "mavlink.opened", f"{self.url} open again")
                delays = None
                self._next_heartbeat_s = self._clock()
                self._last_command_out_s = -math.inf
            try:
                self._service(self._conn)
            except Exception as exc:  # noqa: BLE001 - the thread must survive any I/O failure
                self.counts["io_errors"] += 1
                self._event("warning", "mavlink.io_error", f"{self.url}: {exc!r}; reopening")
                self._close()
        self._finish()

    def _open(self) -> mavutil.mavfile:
        conn = open_mavlink(self.url, self.system_id, self.component_id, self.local_address)
        key, link_id = self._signing
        if key is not None:
            enable_signing(conn.mav, key, link_id)
        if isinstance(conn, UdpConnection) and self._vehicle is not None:
            if conn.listening and self._vehicle_address is not None:
                conn.peer = self._vehicle_address
            conn.accept = self._accept_datagram
        return conn

    def _read(self, conn: mavutil.mavfile, timeout_s: float) -> None:
        readable, _, _ = select.select([conn.fd, self._wake_r], [], [], max(timeout_s, 0.0))
        if self._wake_r in readable:
            try:
                while self._wake_r.recv(512):
                    pass
            except (BlockingIOError, InterruptedError):
                pass
        if conn.fd in readable:
            messages, _more = read_available(conn, clock=self._clock)
            now = self._clock()
            for msg, sender in messages:
                self._handle(conn, msg, sender, now)

    def _service(self, conn: mavutil.mavfile) -> None:
        """One pass: wait for input or the next deadline, read all that came, send what is due."""
        now = self._clock()
        next_due = min(self._next_heartbeat_s, self._last_command_out_s + RESEND_PERIOD_S)
        self._read(conn, min(next_due - now, RESEND_PERIOD_S))
        now = self._clock()
        if now >= self._next_heartbeat_s:
            self._send(conn, [conn.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink2.MAV_STATE_ACTIVE)], now)
            self.counts["heartbeats_out"] += 1
            self._next_heartbeat_s = max(self._next_heartbeat_s + HEARTBEAT_PERIOD_S, now)
        if self._vehicle is not None:
            self._send_requests(conn, now)
        with self._lock:
            command, new = self._command, self._command_new
            self._command_new = False
        if command is not None and (new or now - self._last_command_out_s >= RESEND_PERIOD_S):
            self._send_command(conn, command, now)
        self._send(conn, self.ground_station.messages(conn.mav, int((now - self._started_s) * 1e3)), now)

    def _command_long(self, conn: mavutil.mavfile, command: int, *params: float) -> Any:
        values = list(params) + [0.0] * (7 - len(params))
        return conn.mav.command_long_encode(*self._vehicle, command, 0, *values)

    def _send_requests(self, conn: mavutil.mavfile, now: float) -> None:
        messages = []
        if now >= self._next_request_s and (self._first_request_s is None or self._feedback_rate(now)
                                            < 0.5 * self.feedback_rate_hz):
            messages.append(self._command_long(conn, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                                               float(self.profile.feedback_message_id),
                                               1e6 / self.feedback_rate_hz))
            self._first_request_s = self._first_request_s or now
            self._next_request_s = now + REQUEST_PERIOD_S
        mode = self.profile.mode_for_method.get(self.calibration.method)
        if self.expect_control and now >= self._next_mode_request_s and self._armed is not None:
            if self.request_mode and mode is not None and self._custom_mode != mode:
                messages.append(self._command_long(conn, mavlink2.MAV_CMD_DO_SET_MODE,
                                                   float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                                   float(mode)))
                self._next_mode_request_s = now + REQUEST_PERIOD_S
            elif self.request_arm and not self._armed:
                messages.append(self._command_long(conn, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
                self._next_mode_request_s = now + REQUEST_PERIOD_S
        if self.check_parameters and not self._params_reported:
            expected = expected_parameters(self.calibration, self.profile.parameters)
            missing = [name for name in expected if name not in self.parameters]
            if not missing:
                self._report_parameters(expected)
            elif now >= self._next_param_s:
                if all(self._param_asked.get(name, 0) >= 3 for name in missing):
                    self._report_parameters(expected)
                else:
                    for name in missing:
                        self._param_asked[name] = self._param_asked.get(name, 0) + 1
                        messages.append(conn.mav.param_request_read_encode(
                            *self._vehicle, name.encode(), -1))
                    self._next_param_s = now + REQUEST_PERIOD_S
        if messages:
            self._send(conn, messages, now)

    def _report_parameters(self, expected: dict[str, float]) -> None:
        self._params_reported = True
        mismatches = []
        for name, value in expected.items():
            board = self.parameters.get(name)
            if board is None:
                mismatches.append(f"{name}: no answer")
            elif abs(board - value) > PARAM_TOLERANCE:
                mismatches.append(f"{name}: board {board:g}, devices file {value:g}")
        for text in mismatches:
            self.counts["parameter_mismatches"] += 1
            self._event("warning", "mavlink.parameter_mismatch", text)
        self._event("warning" if mismatches else "info", "mavlink.parameters_checked",
                    f"{len(expected)} calibration parameters read, {len(mismatches)} differ"
                    + (f": {'; '.join(mismatches)}" if mismatches else ""))

    def _vehicle_ready(self) -> bool:
        mode = self.profile.mode_for_method.get(self.calibration.method)
        return bool(self._link_up and self._armed and (mode is None or self._custom_mode == mode))

    def _send_command(self, conn: mavutil.mavfile, command: tuple[float, float], now: float) -> None:
        if self._vehicle is None and self._fixed[0] is None:
            self.counts["unsent_no_vehicle"] += 1
            self._last_command_out_s = now
            return
        time_usec = int((now - self._started_s) * 1e6)
        self._send(conn, command_messages(conn.mav, self.calibration, self.target, *command,
                                          time_usec), now)
        self.counts["commands_applied" if self._vehicle_ready() else "commands_not_applied"] += 1
        self._last_command_out_s = now

    def _send(self, conn: mavutil.mavfile, messages: list[Any], now: float) -> None:
        for msg in messages:
            conn.mav.send(msg)
            self.counts["out"] += 1
            self._callback(self._on_message, "out", now, message_fields(msg))

    # --- input ------------------------------------------------------------------------------------

    def _handle(self, conn: mavutil.mavfile, msg: Any, sender: Any, t_s: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            if is_signature_refusal(msg):
                kind = refusal_kind(msg)
                self.counts[kind] += 1
                if t_s - self._last_refusal_event_s >= BAD_DATA_EVENT_PERIOD_S:
                    self._last_refusal_event_s = t_s
                    self._event("warning", "mavlink.signature_refused",
                                f"{self.counts['unsigned_refused']} unsigned and "
                                f"{self.counts['bad_signature']} badly signed packets refused")
                return
            self.counts["bad_data"] += 1
            if t_s - self._last_bad_event_s >= BAD_DATA_EVENT_PERIOD_S:
                self._last_bad_event_s = t_s
                self._event("warning", "mavlink.bad_data",
                            f"{self.counts['bad_data']} bad packets so far, last: {msg.reason}")
            return
        self.counts["in"] += 1
        if mtype.startswith("UNKNOWN_"):
            self.counts["unknown"] += 1
        self._callback(self._on_message, "in", t_s, message_fields(msg))
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == "HEARTBEAT":
            self._heartbeat_in(conn, msg, source, sender, t_s)
            return
        if source != self._vehicle:
            self.counts["other_sources"] += 1
            return
        if sender is not None and sender != self._vehicle_address:
            self._wrong_address(source, sender)
            return
        if mtype in ("SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS"):
            self._feedback_in(msg, t_s)
        elif mtype == "COMMAND_ACK":
            self._ack_in(msg)
        elif mtype == "PARAM_VALUE":
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else str(msg.param_id)
            self.parameters[name] = float(msg.param_value)

    def _pin(self, conn: mavutil.mavfile, msg: Any, source: tuple[int, int], sender: Any) -> bool:
        system, component = self._fixed
        if system is not None:
            if source[0] != system or (component is not None and source[1] != component):
                return False
            if not is_vehicle_heartbeat(msg):
                return False
        elif (not is_vehicle_heartbeat(msg) or source[0] == self.system_id
              or not self.profile.accepts_autopilot(msg.autopilot)):
            return False
        self._vehicle, self._vehicle_address = source, sender
        if isinstance(conn, UdpConnection):
            if conn.listening:
                conn.peer = sender
            conn.accept = self._accept_datagram
        where = f" at {sender[0]}:{sender[1]}" if sender else ""
        self._event("info", "mavlink.vehicle_pinned",
                    f"vehicle {source[0]}:{source[1]}{where} (autopilot {msg.autopilot}, type "
                    f"{msg.type}) pinned for the run")
        return True

    def _accept_datagram(self, data: bytes, sender: Any) -> bool:
        """Once pinned: the vehicle's datagrams, and from elsewhere only those that may concern it
        (drivers.mavlink_transport.may_concern); the rest are counted in ``other_sources`` unparsed,
        so a flood from other senders cannot starve the vehicle's heartbeats."""
        if sender == self._vehicle_address or may_concern(data, self._vehicle):
            return True
        self.counts["other_sources"] += 1
        return False

    def _heartbeat_in(self, conn: mavutil.mavfile, msg: Any, source: tuple[int, int], sender: Any,
                      t_s: float) -> None:
        if self._vehicle is None and not self._pin(conn, msg, source, sender):
            if is_vehicle_heartbeat(msg):
                self.counts["other_sources"] += 1
            return
        if source != self._vehicle:
            if is_vehicle_heartbeat(msg):
                self._second_vehicle(source, sender)
            else:
                self.counts["other_sources"] += 1
            return
        if sender is not None and sender != self._vehicle_address:
            self._wrong_address(source, sender)
            return
        armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        with self._lock:
            self.counts["heartbeats_in"] += 1
            self._last_heartbeat_in_s = t_s
            self._armed, self._custom_mode = armed, msg.custom_mode
            regained = not self._link_up
            if regained:
                self._link_up = True
                name = "mavlink.link_regained" if self._lost_reported else "mavlink.link_up"
                self._lost_reported = False
        if regained:
            self._clear_alarm(Alarm.ACTUATOR_LINK_LOST)
            self._event("info", name, f"vehicle {source[0]}:{source[1]} heard on {self.url}")
        self._check_vehicle_state()

    def _check_vehicle_state(self) -> None:
        expect = self.expect_control
        mode_needed = self.profile.mode_for_method.get(self.calibration.method)
        mode_name = self.profile.mode_name(self._custom_mode)
        if expect and self._armed is False:
            self._raise_alarm(Alarm.ACTUATOR_DISARMED,
                              f"vehicle disarmed in {mode_name}; commands are not applied")
        else:
            self._clear_alarm(Alarm.ACTUATOR_DISARMED)
        if expect and mode_needed is not None and self._custom_mode != mode_needed:
            self._raise_alarm(Alarm.ACTUATOR_WRONG_MODE,
                              f"vehicle in {mode_name}, {self.calibration.method} needs "
                              f"{self.profile.mode_name(mode_needed)}")
        else:
            self._clear_alarm(Alarm.ACTUATOR_WRONG_MODE)

    def _second_vehicle(self, source: tuple[int, int], sender: Any) -> None:
        self.counts["second_vehicle"] += 1
        if source not in self._second_vehicles:
            self._second_vehicles.add(source)
            where = f" at {sender[0]}:{sender[1]}" if sender else ""
            self._event("warning", "mavlink.second_vehicle",
                        f"heartbeat of vehicle {source[0]}:{source[1]}{where}; still commanding "
                        f"{self._vehicle[0]}:{self._vehicle[1]} only")
        self._raise_alarm(Alarm.ACTUATOR_SECOND_VEHICLE,
                          f"another vehicle {source[0]}:{source[1]} on the link; not believed")

    def _wrong_address(self, source: tuple[int, int], sender: Any) -> None:
        self.counts["wrong_address"] += 1
        self._raise_alarm(Alarm.ACTUATOR_SECOND_VEHICLE,
                          f"messages as vehicle {source[0]}:{source[1]} from {sender[0]}:{sender[1]}, "
                          f"not its address {self._vehicle_address[0]}:{self._vehicle_address[1]}")

    def _ack_in(self, msg: Any) -> None:
        name = _COMMAND_NAMES.get(msg.command, str(msg.command))
        if msg.result in _ACK_OK:
            if self._refused.pop(msg.command, None) is not None and not self._refused:
                self._clear_alarm(Alarm.ACTUATOR_COMMAND_REFUSED)
            return
        self.counts["command_refused"] += 1
        result = _RESULT_NAMES.get(msg.result, str(msg.result))
        first = msg.command not in self._refused
        self._refused[msg.command] = result
        if first:
            self._event("warning", "mavlink.command_refused", f"{name} answered {result}")
        self._raise_alarm(Alarm.ACTUATOR_COMMAND_REFUSED, f"{name} answered {result}")

    def _feedback_in(self, msg: Any, t_s: float) -> None:
        cal = self.calibration
        rudder_pwm = feedback_pwm(msg, cal.rudder_feedback.channel)
        throttle_pwm = feedback_pwm(msg, cal.throttle_feedback.channel)
        if rudder_pwm is None or throttle_pwm is None:
            return
        state = ActuatorState(t_s=t_s, rudder_deg=cal.feedback_pwm_to_rudder_deg(rudder_pwm),
                              propeller=cal.feedback_pwm_to_propeller(throttle_pwm))
        with self._lock:
            self._state = state
            self._feedback_pwm = (rudder_pwm, throttle_pwm)
            self._feedback_times.append(t_s)
            self.counts["feedback_in"] += 1
        self._clear_alarm(Alarm.ACTUATOR_FEEDBACK_STALE)

    # --- shutdown ---------------------------------------------------------------------------------

    def _finish(self) -> None:
        conn = self._conn
        if conn is not None and self._ever_commanded:  # never commanded: nothing to stop or release
            try:
                self._stop_sequence(conn)
            except Exception as exc:  # noqa: BLE001 - closing anyway
                self._event("error", "mavlink.stop_command_failed", f"{exc!r}")
        self._close()
        self._event("info", "mavlink.closed", f"{self.url} closed")

    def _at_trim(self, since_s: float) -> bool:
        with self._lock:
            state, pwm = self._state, self._feedback_pwm
        if state is None or pwm is None or state.t_s <= since_s:
            return False
        cal = self.calibration
        return (abs(pwm[0] - cal.rudder_feedback.trim_us) <= STOP_TOLERANCE_US
                and abs(pwm[1] - cal.throttle_feedback.trim_us) <= STOP_TOLERANCE_US)

    def _stop_sequence(self, conn: mavutil.mavfile) -> None:
        start = self._clock()
        confirmed = False
        while True:
            now = self._clock()
            self._send_command(conn, (0.0, 0.0), now)
            if self._vehicle is None:
                break
            end = min(now + STOP_REPEAT_S, start + STOP_CONFIRM_S)
            while self._clock() < end and not confirmed:
                self._read(conn, end - self._clock())
                confirmed = self._at_trim(start)
            if confirmed or self._clock() >= start + STOP_CONFIRM_S:
                break
        waited = self._clock() - start
        if confirmed:
            self._event("info", "mavlink.stop_confirmed",
                        f"feedback at trim {waited:.2f} s after the first stop command")
        elif self._vehicle is not None:
            self._event("warning", "mavlink.stop_unconfirmed",
                        f"no feedback at trim within {STOP_CONFIRM_S:g} s of the stop command")
        if self.calibration.method == "rc_override" and self._vehicle is not None:
            for _ in range(RELEASE_REPEATS):
                self._send(conn, [release_message(conn.mav, self.calibration, self._vehicle)],
                           self._clock())
                self._read(conn, 0.05)
            self._event("info", "mavlink.overrides_released",
                        f"RC overrides of channels {self.calibration.rudder.channel} and "
                        f"{self.calibration.throttle.channel} released")
        linger_end = self._clock() + CLOSE_LINGER_S
        while self._clock() < linger_end:
            self._read(conn, linger_end - self._clock())

    def _close(self) -> None:
        conn, self._conn = self._conn, None
        if conn is not None:
            try:
                conn.close()
            except Exception:  # noqa: BLE001 - a broken connection may fail to close
                pass

    # --- callbacks --------------------------------------------------------------------------------

    def _wake(self) -> None:
        try:
            self._wake_w.send(b"\0")
        except OSError:
            pass  # buffer full (a wake-up is already pending) or closed at stop

    def _event(self, level: str, name: str, message: str) -> None:
        self._callback(self._on_event, level, name, message)

    def _callback(self, function: Callable[..., None], *args: Any) -> None:
        try:
            function(*args)
        except Exception:  # noqa: BLE001 - a logging fault must not kill the link
            self.counts["callback_errors"] += 1
