"""What an ArduPilot Rover board says it is doing, in the project's frame and units (pure).

Usage::

    telemetry = FirmwareTelemetry(mission.frame, outputs.calibration)   # servo output calibration
    telemetry.observe(msg)                       # every message of the board (others ignored)
    telemetry.estimate()                         # FirmwareEstimate | None: its EKF's state
    telemetry.command()                          # FirmwareCommand | None: its servo outputs

In AUTO the board is the controller: its commands are its servo outputs and its position is its
EKF's. From the messages it streams (request them with MAV_CMD_SET_MESSAGE_INTERVAL):

- **GLOBAL_POSITION_INT** (lat, lon ×1e7 deg; vx, vy, vz cm/s north, east, down over ground): the
  position through ``LocalFrame.to_local`` (north, east m from the mission's origin; with the SITL
  physics's geodesy the board's latitude and longitude are LocalFrame's, sim.sitl.protocol), and
  the velocity over ground rotated into the body by ψ: u = vN cos ψ + vE sin ψ,
  v = −vN sin ψ + vE cos ψ (m/s; body x forward, y starboard, hil/base/frames.py);
- **ATTITUDE** (yaw rad, NED: clockwise from north; yawspeed rad/s about body down, positive
  turning to starboard): ψ deg wrapped to (−180, 180], r deg/s. NED's yaw is the project's ψ as it
  is, and a yaw rate about down is the project's r as it is;
- **SERVO_OUTPUT_RAW** (port 0, PWM µs per output): the steering and throttle outputs through the
  board's servo output calibration (``ActuatorCalibration.rudder_feedback`` /
  ``throttle_feedback``, SERVOn_MIN/TRIM/MAX/REVERSED: sim.sitl.outputs builds it from the .parm),
  i.e. rudder δ deg (+ bow to port) and propeller (the paper's units): exactly what the plant is
  commanded. An output reading 0 (no pulse yet) gives no command.

``estimate()`` is None until a position and an attitude have both come; ``command()`` until a
SERVO_OUTPUT_RAW has. Each carries ``time_boot_ms`` of the message it was last updated from
(the board's clock, ms), for whoever wants to know how old it is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from drivers.calibration import ActuatorCalibration
from drivers.mavlink_link import feedback_pwm
from hil.base.frames import LocalFrame, wrap_deg


@dataclass(frozen=True, slots=True)
class FirmwareEstimate:
    """The board's state in the project's frame: north, east (m from the mission's origin), ψ (deg
    clockwise from north), u, v (m/s body, over ground), r (deg/s, + to starboard); ``time_boot_ms``
    of the newer of the two messages it comes from."""
    north_m: float
    east_m: float
    psi_deg: float
    u_m_s: float
    v_m_s: float
    r_deg_s: float
    time_boot_ms: int


@dataclass(frozen=True, slots=True)
class FirmwareCommand:
    """The board's servo outputs as rudder δ (deg, + bow to port) and propeller (paper's units)."""
    rudder_cmd_deg: float
    propeller_cmd: float
    time_boot_ms: int


class FirmwareTelemetry:
    """The newest estimate and command of one board, from its messages (module docstring)."""

    def __init__(self, frame: LocalFrame, calibration: ActuatorCalibration) -> None:
        self.frame = frame
        self.calibration = calibration
        self._position: Any = None
        self._attitude: Any = None
        self._command: FirmwareCommand | None = None

    def observe(self, msg: Any) -> None:
        """Take one message (GLOBAL_POSITION_INT, ATTITUDE, SERVO_OUTPUT_RAW; others ignored)."""
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT" and (msg.lat != 0 or msg.lon != 0):   # 0, 0: no fix yet
            self._position = msg
        elif kind == "ATTITUDE":
            self._attitude = msg
        elif kind == "SERVO_OUTPUT_RAW":
            self._take_outputs(msg)

    def _take_outputs(self, msg: Any) -> None:
        steer_us = feedback_pwm(msg, self.calibration.rudder_feedback.channel)
        throttle_us = feedback_pwm(msg, self.calibration.throttle_feedback.channel)
        if steer_us is None or throttle_us is None:
            return
        self._command = FirmwareCommand(self.calibration.feedback_pwm_to_rudder_deg(steer_us),
                                        self.calibration.feedback_pwm_to_propeller(throttle_us),
                                        int(msg.time_usec // 1000))

    def estimate(self) -> FirmwareEstimate | None:
        """The board's state now (module docstring), or None before a position and an attitude."""
        position, attitude = self._position, self._attitude
        if position is None or attitude is None:
            return None
        north_m, east_m = self.frame.to_local(position.lat / 1e7, position.lon / 1e7)
        psi_rad = attitude.yaw
        v_north, v_east = position.vx / 100.0, position.vy / 100.0
        c, s = math.cos(psi_rad), math.sin(psi_rad)
        return FirmwareEstimate(north_m, east_m, wrap_deg(math.degrees(psi_rad)),
                                c * v_north + s * v_east, -s * v_north + c * v_east,
                                math.degrees(attitude.yawspeed),
                                max(position.time_boot_ms, attitude.time_boot_ms))

    def command(self) -> FirmwareCommand | None:
        """The board's newest servo outputs as commands, or None before the first."""
        return self._command
