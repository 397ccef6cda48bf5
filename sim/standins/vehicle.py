"""Stand-in MAVLink vehicle: a surface boat's autopilot board, as the gateway's actuator link sees it.

Usage::

    vehicle = StandinVehicle("udpin:127.0.0.1:14551", ActuatorCalibration(),
                             on_command=plant.set_command, feedback=plant.actuator_values)
    vehicle.start()
    ...
    vehicle.stop()

It speaks MAVLink 2 (ardupilotmega dialect, opened by :func:`drivers.mavlink_link.open_mavlink`) as
system 1, component MAV_COMP_ID_AUTOPILOT1, and heartbeats at 1 Hz as MAV_TYPE_SURFACE_BOAT with
MAV_AUTOPILOT_ARDUPILOTMEGA (it stands in for an ArduPilot Rover board; custom_mode 0 is Rover's MANUAL,
in which RC overrides drive the outputs directly).

Commands, by any of the three methods of :mod:`drivers.calibration` (whatever the calibration's
``method``), addressed to this system (target 0 = broadcast is accepted too):

- RC_CHANNELS_OVERRIDE: the rudder and throttle channels' PWM. A channel's "ignore" or "release"
  value (channels 1-8: UINT16_MAX, 0; channels 9-18: 0, UINT16_MAX, UINT16_MAX-1) leaves it as it was.
- SET_ACTUATOR_CONTROL_TARGET of the calibration's control_group: controls[channel-1].
- COMMAND_LONG MAV_CMD_DO_SET_ACTUATOR: param(channel) of the set in param7, NaN leaves it; answered
  with COMMAND_ACK ACCEPTED (other COMMAND_LONGs: UNSUPPORTED).

Each accepted command calls ``on_command(rudder_cmd_deg, propeller_cmd)`` (deg, + bow to port;
propeller units) on the stand-in's thread: the simulated plant is driven from there.

Feedback: ``feedback()`` → (rudder_deg, propeller), the actual values, is published at
``feedback_rate_hz`` (default 10 Hz) as SERVO_OUTPUT_RAW (port 0, the two channels' PWM, others 0 =
unused) or ACTUATOR_OUTPUT_STATUS (actuator[channel-1] in PWM µs), converted by the same calibration,
so the output channel numbers are the command channels'.

Cut cable: while ``silent`` is set (fault injection, hil/run/faults.py) the vehicle reads and drops
whatever arrives and sends nothing (no heartbeat, no feedback); its watchdog then fires as usual.

Watchdog: once commanded, no command for ``watchdog_s`` (default 0.5 s, five ticks of the 10 Hz loop)
sets rudder midships and propeller stop (``on_command(0.0, 0.0)``), sends a STATUSTEXT (WARNING) and
emits the event ``standin.watchdog``; the next command emits ``standin.command_resumed``.
"""
from __future__ import annotations

import math
import select
import threading
import time
from collections import Counter
from typing import Any, Callable

from drivers.calibration import ActuatorCalibration
from drivers.mavlink_link import (HEARTBEAT_PERIOD_S, UINT16_MAX, is_vehicle_heartbeat, mavlink2,
                                  open_mavlink)

OnCommand = Callable[[float, float], None]
Feedback = Callable[[], tuple[float, float]]
OnEvent = Callable[[str, str, str], None]

FEEDBACK_MESSAGES = ("SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS")


def override_pwm(msg: Any, channel: int) -> int | None:
    """PWM of a 1-based channel in RC_CHANNELS_OVERRIDE, or None where it says ignore or release."""
    if not 1 <= channel <= 18:
        return None
    value = getattr(msg, f"chan{channel}_raw")
    no_value = (0, UINT16_MAX) if channel <= 8 else (0, UINT16_MAX, UINT16_MAX - 1)
    return None if value in no_value else value


class StandinVehicle:
    """A MAVLink surface-boat autopilot on its own thread: commands in, feedback and heartbeats out.

    ``counts``: "commands", "heartbeats_in" (from GCS or companion computers), "heartbeats_out",
    "feedback_out", "watchdog", "bad_data", "ignored" (commands for another system or group),
    "errors" (exceptions caught in the thread), "callback_errors".
    """

    def __init__(self, url: str, calibration: ActuatorCalibration, on_command: OnCommand,
                 feedback: Feedback, *, on_event: OnEvent | None = None,
                 clock: Callable[[], float] = time.monotonic, system_id: int = 1,
                 component_id: int = mavlink2.MAV_COMP_ID_AUTOPILOT1, watchdog_s: float = 0.5,
                 feedback_rate_hz: float = 10.0, feedback_message: str = "SERVO_OUTPUT_RAW") -> None:
        if feedback_message not in FEEDBACK_MESSAGES:
            raise ValueError(f"feedback message {feedback_message!r} not one of {FEEDBACK_MESSAGES}")
        if not watchdog_s > 0.0 or not feedback_rate_hz > 0.0:
            raise ValueError("watchdog and feedback rate must be positive")
        self.url = url
        self.calibration = calibration
        self.system_id = system_id
        self.component_id = component_id
        self.watchdog_s = watchdog_s
        self.feedback_period_s = 1.0 / feedback_rate_hz
        self.feedback_message = feedback_message
        self.counts: Counter[str] = Counter()
        self.silent = False  # a cut cable (see the module docstring)
        self.last_command: tuple[float, float] = (0.0, 0.0)
        self._on_command = on_command
        self._feedback = feedback
        self._on_event = on_event
        self._clock = clock
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._boot_s = clock()
        self._last_command_s: float | None = None
        self._tripped = False

    @property
    def watchdog_tripped(self) -> bool:
        """True after the watchdog fired until the next command."""
        return self._tripped

    def start(self) -> "StandinVehicle":
        """Open the endpoint (raises if it cannot) and start the thread; restartable after stop()."""
        if self._thread is not None:
            return self
        self._conn = open_mavlink(self.url, self.system_id, self.component_id)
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
        deadline = min(self._next_heartbeat_s, self._next_feedback_s, self._watchdog_deadline_s())
        readable, _, _ = select.select([conn.fd], [], [], min(max(deadline - now, 0.0), 0.05))
        if readable:
            for _ in range(200):
                msg = conn.recv_msg()
                if msg is None:
                    break
                if self.silent:
                    self.counts["cut"] += 1
                    continue
                self._handle(conn, msg, self._clock())
        now = self._clock()
        if self.silent:
            self._next_heartbeat_s = max(self._next_heartbeat_s, now)
            self._next_feedback_s = max(self._next_feedback_s, now)
        elif now >= self._next_heartbeat_s:
            conn.mav.heartbeat_send(mavlink2.MAV_TYPE_SURFACE_BOAT,
                                    mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                    mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                    mavlink2.MAV_STATE_ACTIVE)
            self.counts["heartbeats_out"] += 1
            self._next_heartbeat_s = max(self._next_heartbeat_s + HEARTBEAT_PERIOD_S, now)
        if now >= self._next_feedback_s and not self.silent:
            self._send_feedback(conn, now)
            self._next_feedback_s = max(self._next_feedback_s + self.feedback_period_s, now)
        if now >= self._watchdog_deadline_s():
            self._trip_watchdog(conn, now)

    def _handle(self, conn: Any, msg: Any, t_s: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counts["bad_data"] += 1
            return
        if mtype == "HEARTBEAT":
            if not is_vehicle_heartbeat(msg):
                self.counts["heartbeats_in"] += 1
            return
        if mtype not in ("RC_CHANNELS_OVERRIDE", "SET_ACTUATOR_CONTROL_TARGET", "COMMAND_LONG"):
            return
        if msg.target_system not in (0, self.system_id):
            self.counts["ignored"] += 1
            return
        rudder_deg, propeller = self.last_command
        cal = self.calibration
        if mtype == "RC_CHANNELS_OVERRIDE":
            rudder_pwm = override_pwm(msg, cal.rudder.channel)
            throttle_pwm = override_pwm(msg, cal.throttle.channel)
            if rudder_pwm is None and throttle_pwm is None:
                return
            if rudder_pwm is not None:
                rudder_deg = cal.pwm_to_rudder_deg(rudder_pwm)
            if throttle_pwm is not None:
                propeller = cal.pwm_to_propeller(throttle_pwm)
        elif mtype == "SET_ACTUATOR_CONTROL_TARGET":
            if msg.group_mlx != cal.control_group:
                self.counts["ignored"] += 1
                return
            rudder_deg, propeller = self._normalized(
                lambda channel: msg.controls[channel - 1] if channel <= 8 else math.nan,
                rudder_deg, propeller)
        else:
            if msg.command != mavlink2.MAV_CMD_DO_SET_ACTUATOR:
                conn.mav.command_ack_send(msg.command, mavlink2.MAV_RESULT_UNSUPPORTED)
                return
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6)
            offset = 6 * int(msg.param7) if math.isfinite(msg.param7) else 0
            rudder_deg, propeller = self._normalized(
                lambda channel: params[channel - 1 - offset] if 0 <= channel - 1 - offset < 6
                else math.nan, rudder_deg, propeller)
            conn.mav.command_ack_send(msg.command, mavlink2.MAV_RESULT_ACCEPTED)
        self._command(conn, rudder_deg, propeller, t_s)

    def _normalized(self, value_of: Callable[[int], float], rudder_deg: float,
                    propeller: float) -> tuple[float, float]:
        cal = self.calibration
        rudder_value = value_of(cal.rudder.channel)
        throttle_value = value_of(cal.throttle.channel)
        if math.isfinite(rudder_value):
            rudder_deg = cal.normalized_to_rudder_deg(rudder_value)
        if math.isfinite(throttle_value):
            propeller = cal.normalized_to_propeller(throttle_value)
        return rudder_deg, propeller

    def _command(self, conn: Any, rudder_deg: float, propeller: float, t_s: float) -> None:
        self.counts["commands"] += 1
        self.last_command = (rudder_deg, propeller)
        self._last_command_s = t_s
        if self._tripped:
            self._tripped = False
            self._event("info", "standin.command_resumed",
                        f"commands again: rudder {rudder_deg:.1f}°, propeller {propeller:.0f}")
        self._on_command(rudder_deg, propeller)

    def _watchdog_deadline_s(self) -> float:
        if self._last_command_s is None or self._tripped:
            return math.inf
        return self._last_command_s + self.watchdog_s

    def _trip_watchdog(self, conn: Any, now: float) -> None:
        self._tripped = True
        self.counts["watchdog"] += 1
        self.last_command = (0.0, 0.0)
        self._on_command(0.0, 0.0)
        # STATUSTEXT carries 50 characters
        conn.mav.statustext_send(mavlink2.MAV_SEVERITY_WARNING,
                                 f"watchdog {self.watchdog_s:.1f} s: midships, stop".encode())
        self._event("warning", "standin.watchdog",
                    f"no actuator command for {self.watchdog_s:.1f} s: rudder midships, propeller stop")

    def _send_feedback(self, conn: Any, now: float) -> None:
        rudder_deg, propeller = self._feedback()
        cal = self.calibration
        pwm = {cal.rudder.channel: cal.rudder_deg_to_pwm(rudder_deg),
               cal.throttle.channel: cal.propeller_to_pwm(propeller)}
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
