"""Stand-in MAVLink vehicle: a surface boat's autopilot board, as the gateway's actuator link sees it.

Usage::

    vehicle = StandinVehicle("udpin:127.0.0.1:14551", ActuatorCalibration(),
                             on_command=plant.set_command, feedback=plant.actuator_values)
    vehicle.start()
    vehicle.arm()            # an ArduPilot Rover board boots disarmed, as the operator finds it
    ...
    vehicle.stop()

It speaks MAVLink 2 (ardupilotmega dialect, opened by :func:`drivers.mavlink_transport.open_mavlink`)
as system 1, component MAV_COMP_ID_AUTOPILOT1, and heartbeats at 1 Hz as MAV_TYPE_SURFACE_BOAT with
MAV_AUTOPILOT_ARDUPILOTMEGA, the armed flag (base_mode bit 128) and the mode (custom_mode) in it.
``calibration`` is the *board's* parameters: the command channels are its RC input calibration
(RCn_MIN/TRIM/MAX/DZ/REVERSED), the feedback channels its servo outputs (SERVOn_*); PARAM_REQUEST_READ
of those names is answered with PARAM_VALUE.

Behaviour (``behaviour``):

``"ardupilot-rover"`` (default) — what ArduPilot Rover 4.7.0-dev SITL was measured to do
(../shared/ardupilot-sitl/README.md):

- boots **disarmed** in MANUAL (``armed``/``mode`` arguments; :meth:`arm`, :meth:`disarm`,
  :meth:`set_mode`, or MAV_CMD_COMPONENT_ARM_DISARM / MAV_CMD_DO_SET_MODE from the link, ACCEPTED);
- only RC_CHANNELS_OVERRIDE acts, only in MANUAL; the RC value passes the dead zone of the command
  channel; disarmed the throttle output stays at trim (stop) while the steering output still follows
  (as SITL's servo1 did); in another mode both outputs stay at trim;
- SET_ACTUATOR_CONTROL_TARGET is ignored without an answer, MAV_CMD_DO_SET_ACTUATOR and any other
  COMMAND_LONG it does not know is answered MAV_RESULT_UNSUPPORTED;
- SERVO_OUTPUT_RAW at 1 Hz until MAV_CMD_SET_MESSAGE_INTERVAL (message 36) asks for a rate
  (ACCEPTED; interval -1 stops it, 0 the default);
- overrides lapse after ``watchdog_s`` = 3 s (RC_OVERRIDE_TIME) without one: outputs back to trim;
  an override of 0 (channels 1-8) or UINT16_MAX-1 (9-18) releases the channel at once.

``"generic"`` — the lenient stand-in of before: armed, all three methods of
:mod:`drivers.calibration` obeyed whatever the mode, feedback at ``feedback_rate_hz`` unasked
(MAV_CMD_SET_MESSAGE_INTERVAL answered UNSUPPORTED), watchdog 0.5 s.

Each change of the outputs calls ``on_command(rudder_deg, propeller)`` (deg, + bow to port;
propeller units): what the outputs now command, on the stand-in's thread, so the simulated plant
sees what Rover's outputs would do. Feedback: ``feedback()`` → (rudder_deg, propeller), the actual
values, published as SERVO_OUTPUT_RAW (port 0) or ACTUATOR_OUTPUT_STATUS through the servo output
calibration.

Signing: with ``signing_key`` every packet out is signed and unsigned or badly signed packets are
refused (counted "refused"), as an ArduPilot board after SETUP_SIGNING. UDP: a ``udpin`` stand-in
answers the address of the last datagram that held a valid packet.

Watchdog events: ``standin.watchdog`` (with a STATUSTEXT WARNING) when it fires,
``standin.command_resumed`` at the next command.

Cut cable: while ``silent`` is set (fault injection, hil/run/faults.py) the vehicle reads and drops
whatever arrives and sends nothing (no heartbeat, no feedback); its watchdog then fires as usual.
"""
from __future__ import annotations

import math
import select
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from drivers.calibration import ActuatorCalibration, PwmChannel
from drivers.mavlink_link import HEARTBEAT_PERIOD_S, UINT16_MAX, is_vehicle_heartbeat, mavlink2
from drivers.mavlink_signing import enable_signing, is_signature_refusal
from drivers.mavlink_transport import UdpConnection, open_mavlink, read_available
from drivers.vehicle_profile import ROVER_MODES, SERVO_OUTPUT_RAW_ID

OnCommand = Callable[[float, float], None]
Feedback = Callable[[], tuple[float, float]]
OnEvent = Callable[[str, str, str], None]

FEEDBACK_MESSAGES = ("SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS")
BEHAVIOURS = ("ardupilot-rover", "generic")
ROVER_DEFAULT_FEEDBACK_HZ = 1.0
ROVER_OVERRIDE_TIMEOUT_S = 3.0
MANUAL = 0
RELEASE = object()


def override_pwm(msg: Any, channel: int) -> Any:
    """PWM of a 1-based channel in RC_CHANNELS_OVERRIDE; None where it says ignore, RELEASE where
    it releases the channel (spec: 0 on 1-8, UINT16_MAX-1 on 9-18)."""
    if not 1 <= channel <= 18:
        return None
    value = getattr(msg, f"chan{channel}_raw")
    if channel <= 8:
        return None if value == UINT16_MAX else RELEASE if value == 0 else value
    return RELEASE if value == UINT16_MAX - 1 else None if value in (0, UINT16_MAX) else value


def board_parameters(calibration: ActuatorCalibration) -> dict[str, float]:
    """The ArduPilot parameters a board with this calibration holds (RC input and servo output)."""
    values: dict[str, float] = {}

    def add(prefix: str, channel: PwmChannel, dead_zone: bool) -> None:
        n = channel.channel
        values.update({f"{prefix}{n}_MIN": channel.min_us, f"{prefix}{n}_TRIM": channel.trim_us,
                       f"{prefix}{n}_MAX": channel.max_us, f"{prefix}{n}_REVERSED": int(channel.reversed)})
        if dead_zone:
            values[f"{prefix}{n}_DZ"] = channel.dead_zone_us

    add("RC", calibration.rudder, True)
    add("RC", calibration.throttle, True)
    add("SERVO", calibration.rudder_feedback, False)
    add("SERVO", calibration.throttle_feedback, False)
    return values


class StandinVehicle:
    """A MAVLink surface-boat autopilot on its own thread: commands in, feedback and heartbeats out.

    ``counts``: "commands", "heartbeats_in" (from GCS or companion computers), "heartbeats_out",
    "feedback_out", "watchdog", "bad_data", "refused" (signing), "ignored" (commands for another
    system or group, or in a mode or method Rover ignores), "unsupported" (answered UNSUPPORTED),
    "errors" (exceptions caught in the thread), "callback_errors".
    """

    def __init__(self, url: str, calibration: ActuatorCalibration, on_command: OnCommand,
                 feedback: Feedback, *, on_event: OnEvent | None = None,
                 clock: Callable[[], float] = time.monotonic, system_id: int = 1,
                 component_id: int = mavlink2.MAV_COMP_ID_AUTOPILOT1, watchdog_s: float | None = None,
                 feedback_rate_hz: float | None = None, feedback_message: str = "SERVO_OUTPUT_RAW",
                 behaviour: str = "ardupilot-rover", armed: bool | None = None, mode: int = MANUAL,
                 signing_key: bytes | None = None, signing_link_id: int = 0) -> None:
        if feedback_message not in FEEDBACK_MESSAGES:
            raise ValueError(f"feedback message {feedback_message!r} not one of {FEEDBACK_MESSAGES}")
        if behaviour not in BEHAVIOURS:
            raise ValueError(f"behaviour {behaviour!r} not one of {BEHAVIOURS}")
        rover = behaviour == "ardupilot-rover"
        watchdog_s = watchdog_s if watchdog_s is not None else (ROVER_OVERRIDE_TIMEOUT_S if rover
                                                                 else 0.5)
        feedback_rate_hz = feedback_rate_hz if feedback_rate_hz is not None else (
            ROVER_DEFAULT_FEEDBACK_HZ if rover else 10.0)
        if not watchdog_s > 0.0 or not feedback_rate_hz > 0.0:
            raise ValueError("watchdog and feedback rate must be positive")
        self.url = url
        self.calibration = calibration
        self.behaviour = behaviour
        self.system_id = system_id
        self.component_id = component_id
        self.watchdog_s = watchdog_s
        self.default_feedback_period_s = 1.0 / feedback_rate_hz
        self.feedback_period_s: float | None = self.default_feedback_period_s
        self.feedback_message = feedback_message
        self.armed = (not rover) if armed is None else armed
        self.mode = mode
        self.parameters = board_parameters(calibration)
        self.counts: Counter[str] = Counter()
        self.silent = False  # a cut cable (see the module docstring)
        self.last_command: tuple[float, float] = (0.0, 0.0)
        self._rc: tuple[float | None, float | None] = (None, None)   # command values, None: trim
        self._signing = (signing_key, signing_link_id)
        self._on_command = on_command
        self._feedback = feedback
        self._on_event = on_event
        self._clock = clock
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._boot_s = clock()
        self._last_command_s: float | None = None
        self._tripped = False

    @property
    def rover(self) -> bool:
        return self.behaviour == "ardupilot-rover"

    @property
    def watchdog_tripped(self) -> bool:
        """True after the watchdog fired until the next command."""
        return self._tripped

    # --- the operator's side (any thread) ---------------------------------------------------------

    def arm(self) -> None:
        with self._lock:
            self.armed = True
        self._apply()

    def disarm(self) -> None:
        with self._lock:
            self.armed = False
        self._apply()

    def set_mode(self, mode: int) -> None:
        with self._lock:
            self.mode = mode
        self._apply()

    def start(self) -> StandinVehicle:
        """Open the endpoint (raises if it cannot) and start the thread; restartable after stop()."""
        if self._thread is not None:
            return self
        self._conn = open_mavlink(self.url, self.system_id, self.component_id)
        key, link_id = self._signing
        if key is not None:
            enable_signing(self._conn.mav, key, link_id)
        self._stopping.clear()
        now = self._clock()
        self._next_heartbeat_s = now
        self._next_feedback_s = now
        self._last_command_s = None
        self._tripped = False
        self._thread = threading.Thread(target=self._run, name=f"standin vehicle {self.url}",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and close the endpoint (the peer then sees no more heartbeats)."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    # --- the thread -------------------------------------------------------------------------------

    def _run(self) -> None:
        conn = self._conn
        try:
            while not self._stopping.is_set():
                try:
                    self._service(conn)
                except Exception as exc:  # noqa: BLE001 - a stand-in keeps running, like a board
                    self.counts["errors"] += 1
                    self._event("warning", "standin.error", repr(exc))
                    self._stopping.wait(0.05)
        finally:
            conn.close()

    def _service(self, conn: Any) -> None:
        now = self._clock()
        next_feedback = self._next_feedback_s if self.feedback_period_s else math.inf
        deadline = min(self._next_heartbeat_s, next_feedback, self._watchdog_deadline_s())
        readable, _, _ = select.select([conn.fd], [], [], min(max(deadline - now, 0.0), 0.05))
        if readable:
            messages, _ = read_available(conn, clock=self._clock)
            for msg, sender in messages:
                if self.silent:
                    self.counts["cut"] += 1
                    continue
                self._handle(conn, msg, sender, self._clock())
        now = self._clock()
        if self.silent:
            self._next_heartbeat_s = max(self._next_heartbeat_s, now)
            self._next_feedback_s = max(self._next_feedback_s, now)
        elif now >= self._next_heartbeat_s:
            base_mode = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            conn.mav.heartbeat_send(mavlink2.MAV_TYPE_SURFACE_BOAT,
                                    mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode, self.mode,
                                    mavlink2.MAV_STATE_ACTIVE if self.armed
                                    else mavlink2.MAV_STATE_STANDBY)
            self.counts["heartbeats_out"] += 1
            self._next_heartbeat_s = max(self._next_heartbeat_s + HEARTBEAT_PERIOD_S, now)
        if self.feedback_period_s and now >= self._next_feedback_s and not self.silent:
            self._send_feedback(conn, now)
            self._next_feedback_s = max(self._next_feedback_s + self.feedback_period_s, now)
        if now >= self._watchdog_deadline_s():
            self._trip_watchdog(conn, now)

    def _handle(self, conn: Any, msg: Any, sender: Any, t_s: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counts["refused" if is_signature_refusal(msg) else "bad_data"] += 1
            return
        if isinstance(conn, UdpConnection) and conn.listening and sender is not None:
            conn.peer = sender   # answer whoever spoke last, as a board on a UDP port does
        if mtype == "HEARTBEAT":
            if not is_vehicle_heartbeat(msg):
                self.counts["heartbeats_in"] += 1
            return
        if mtype == "PARAM_REQUEST_READ":
            self._param_read(conn, msg)
            return
        if mtype not in ("RC_CHANNELS_OVERRIDE", "SET_ACTUATOR_CONTROL_TARGET", "COMMAND_LONG"):
            return
        if msg.target_system not in (0, self.system_id):
            self.counts["ignored"] += 1
            return
        if mtype == "COMMAND_LONG":
            self._command_long(conn, msg, t_s)
        elif mtype == "RC_CHANNELS_OVERRIDE":
            self._override(msg, t_s)
        elif self.rover:
            self.counts["ignored"] += 1   # Rover ignores SET_ACTUATOR_CONTROL_TARGET, silently
        else:
            if msg.group_mlx != self.calibration.control_group:
                self.counts["ignored"] += 1
                return
            self._normalized(lambda channel: msg.controls[channel - 1] if channel <= 8 else math.nan,
                             t_s)

    def _param_read(self, conn: Any, msg: Any) -> None:
        name = msg.param_id
        if msg.target_system not in (0, self.system_id) or name not in self.parameters:
            return
        conn.mav.param_value_send(name.encode(), float(self.parameters[name]),
                                  mavlink2.MAV_PARAM_TYPE_REAL32, len(self.parameters), 65535)

    def _ack(self, conn: Any, command: int, result: int) -> None:
        if result == mavlink2.MAV_RESULT_UNSUPPORTED:
            self.counts["unsupported"] += 1
        conn.mav.command_ack_send(command, result)

    def _command_long(self, conn: Any, msg: Any, t_s: float) -> None:
        command = msg.command
        if command == mavlink2.MAV_CMD_DO_SET_ACTUATOR and not self.rover:
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6)
            offset = 6 * int(msg.param7) if math.isfinite(msg.param7) else 0
            self._ack(conn, command, mavlink2.MAV_RESULT_ACCEPTED)
            self._normalized(lambda channel: params[channel - 1 - offset]
                             if 0 <= channel - 1 - offset < 6 else math.nan, t_s)
        elif (command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL and self.rover
              and int(msg.param1) == SERVO_OUTPUT_RAW_ID):
            interval_us = msg.param2
            if interval_us < 0:
                self.feedback_period_s = None
            elif interval_us == 0:
                self.feedback_period_s = self.default_feedback_period_s
            else:
                self.feedback_period_s = interval_us / 1e6
                self._next_feedback_s = min(self._next_feedback_s, self._clock() + interval_us / 1e6)
            self._ack(conn, command, mavlink2.MAV_RESULT_ACCEPTED)
        elif command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            self.arm() if msg.param1 == 1.0 else self.disarm()
            self._ack(conn, command, mavlink2.MAV_RESULT_ACCEPTED)
        elif command == mavlink2.MAV_CMD_DO_SET_MODE and int(msg.param2) in ROVER_MODES:
            self.set_mode(int(msg.param2))
            self._ack(conn, command, mavlink2.MAV_RESULT_ACCEPTED)
        else:
            self._ack(conn, command, mavlink2.MAV_RESULT_UNSUPPORTED)

    def _override(self, msg: Any, t_s: float) -> None:
        cal = self.calibration
        rudder_pwm = override_pwm(msg, cal.rudder.channel)
        throttle_pwm = override_pwm(msg, cal.throttle.channel)
        if rudder_pwm is None and throttle_pwm is None:
            return
        rudder, throttle = self._rc
        if rudder_pwm is RELEASE:
            rudder = None
        elif rudder_pwm is not None:
            rudder = cal.rudder.pwm_to_value(rudder_pwm)      # RC input: dead zone applies
        if throttle_pwm is RELEASE:
            throttle = None
        elif throttle_pwm is not None:
            throttle = cal.throttle.pwm_to_value(throttle_pwm)
        with self._lock:
            self._rc = (rudder, throttle)
        released = rudder is None and throttle is None
        self._commanded(t_s, released)

    def _normalized(self, value_of: Callable[[int], float], t_s: float) -> None:
        cal = self.calibration
        rudder, throttle = self._rc
        rudder_value = value_of(cal.rudder.channel)
        throttle_value = value_of(cal.throttle.channel)
        if math.isfinite(rudder_value):
            rudder = rudder_value
        if math.isfinite(throttle_value):
            throttle = throttle_value
        with self._lock:
            self._rc = (rudder, throttle)
        self._commanded(t_s, False)

    def _commanded(self, t_s: float, released: bool) -> None:
        self.counts["commands"] += 1
        self._last_command_s = None if released else t_s
        if self._tripped and not released:
            self._tripped = False
            self._event("info", "standin.command_resumed", "commands again")
        self._apply()

    def _outputs(self) -> tuple[float, float]:
        """What the outputs command now (deg, propeller units), by mode and arming."""
        cal = self.calibration
        rudder, throttle = self._rc
        if self.rover and self.mode != MANUAL:
            rudder = throttle = None
        if self.rover and not self.armed:
            throttle = None   # disarmed: the throttle output stays at trim, steering still follows
        if not self.rover and not self.armed:
            rudder = throttle = None
        # wire values; normalized_to_* undo the command channel's reversal
        return (cal.normalized_to_rudder_deg(rudder or 0.0),
                cal.normalized_to_propeller(throttle or 0.0))

    def _apply(self) -> None:
        with self._lock:
            outputs = self._outputs()
        self.last_command = outputs
        self._on_command(*outputs)

    def _watchdog_deadline_s(self) -> float:
        if self._last_command_s is None or self._tripped:
            return math.inf
        return self._last_command_s + self.watchdog_s

    def _trip_watchdog(self, conn: Any, now: float) -> None:
        self._tripped = True
        self.counts["watchdog"] += 1
        with self._lock:
            self._rc = (None, None)
        self._apply()
        # STATUSTEXT carries 50 characters
        conn.mav.statustext_send(mavlink2.MAV_SEVERITY_WARNING,
                                 f"watchdog {self.watchdog_s:.1f} s: midships, stop".encode())
        self._event("warning", "standin.watchdog",
                    f"no actuator command for {self.watchdog_s:.1f} s: rudder midships, propeller stop")

    def _send_feedback(self, conn: Any, now: float) -> None:
        rudder_deg, propeller = self._feedback()
        cal = self.calibration
        pwm = {cal.rudder_feedback.channel: cal.rudder_deg_to_feedback_pwm(rudder_deg),
               cal.throttle_feedback.channel: cal.propeller_to_feedback_pwm(propeller)}
        time_usec = int((now - self._boot_s) * 1e6)
        if self.feedback_message == "SERVO_OUTPUT_RAW":
            servos = [pwm.get(channel, 0) for channel in range(1, 17)]
            conn.mav.servo_output_raw_send(time_usec & 0xFFFFFFFF, 0, *servos)
        else:
            actuators = [float(pwm.get(channel, 0)) for channel in range(1, 33)]
            active = sum(1 << (channel - 1) for channel in pwm)
            conn.mav.actuator_output_status_send(time_usec, active, actuators)
        self.counts["feedback_out"] += 1

    def _event(self, level: str, name: str, message: str) -> None:
        if self._on_event is not None:
            try:
                self._on_event(level, name, message)
            except Exception:  # noqa: BLE001 - a logging fault must not stop the vehicle
                self.counts["callback_errors"] += 1
