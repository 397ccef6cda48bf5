"""Vehicle profiles: what kind of autopilot the actuator board runs, and what that kind implements.

A devices file names one (``actuators.vehicle``); the link offers only the command methods the kind
implements, pins only a vehicle whose heartbeat carries the kind's autopilot id, knows which mode the
method needs and which feedback message to ask for.

=================== ================== ======================== ============ =====================
profile             autopilot          methods                  mode needed  feedback asked for
=================== ================== ======================== ============ =====================
``ardupilot-rover`` ARDUPILOTMEGA (3)  rc_override              MANUAL (0)   SERVO_OUTPUT_RAW (36)
``px4``             PX4 (12)           actuator_target,         (not         ACTUATOR_OUTPUT_STATUS
                                       do_set_actuator          checked)     (375)
``generic``         any but INVALID    all three                (not         SERVO_OUTPUT_RAW (36)
                                                                checked)
=================== ================== ======================== ============ =====================

ArduPilot Rover (measured on Rover 4.7.0-dev SITL, ../shared/ardupilot-sitl/README.md): only
RC_CHANNELS_OVERRIDE acts, and only in MANUAL and armed; SET_ACTUATOR_CONTROL_TARGET is ignored
without an answer and MAV_CMD_DO_SET_ACTUATOR answered MAV_RESULT_UNSUPPORTED; overrides pass
through the RC input calibration with a dead zone RCn_DZ of 30 µs by default (the profile's
``default_dead_zone_us``) and lapse after RC_OVERRIDE_TIME = 3 s; SERVO_OUTPUT_RAW streams at 1 Hz
until MAV_CMD_SET_MESSAGE_INTERVAL asks for more. The heartbeat's base_mode carries the armed flag
(MAV_MODE_FLAG_SAFETY_ARMED, 128) and custom_mode the Rover mode number (:data:`ROVER_MODES`).
"""
from __future__ import annotations

from dataclasses import dataclass

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
SERVO_OUTPUT_RAW_ID = 36
ACTUATOR_OUTPUT_STATUS_ID = 375

ROVER_MODES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW",
               7: "SIMPLE", 8: "DOCK", 9: "CIRCLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL",
               15: "GUIDED", 16: "INITIALISING"}
"""ArduPilot Rover's custom_mode numbers (Rover/mode.h)."""


@dataclass(frozen=True)
class VehicleProfile:
    """One kind of autopilot; see the module docstring.

    autopilot: the MAV_AUTOPILOT a pinned heartbeat must carry (None: any but INVALID).
    mode_for_method: custom_mode the board must be in for a method (absent: not checked).
    feedback_message_id: the message asked for with MAV_CMD_SET_MESSAGE_INTERVAL.
    default_dead_zone_us: the command channels' dead zone when the devices file names none.
    parameters: (command channel prefix, output channel prefix) for PARAM_REQUEST_READ, or None.
    """
    name: str
    autopilot: int | None
    methods: tuple[str, ...]
    mode_for_method: dict[str, int]
    mode_names: dict[int, str]
    feedback_message_id: int
    default_dead_zone_us: int = 0
    parameters: tuple[str, str] | None = None

    def mode_name(self, custom_mode: int | None) -> str:
        """A mode number as the kind names it ("mode 42" when unknown, "unknown" for None)."""
        if custom_mode is None:
            return "unknown"
        return self.mode_names.get(custom_mode, f"mode {custom_mode}")

    def accepts_autopilot(self, autopilot: int) -> bool:
        return self.autopilot is None or autopilot == self.autopilot


PROFILES = {
    "ardupilot-rover": VehicleProfile(
        name="ardupilot-rover", autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA, methods=("rc_override",),
        mode_for_method={"rc_override": 0}, mode_names=ROVER_MODES,
        feedback_message_id=SERVO_OUTPUT_RAW_ID, default_dead_zone_us=30, parameters=("RC", "SERVO")),
    "px4": VehicleProfile(
        name="px4", autopilot=MAV_AUTOPILOT_PX4, methods=("actuator_target", "do_set_actuator"),
        mode_for_method={}, mode_names={}, feedback_message_id=ACTUATOR_OUTPUT_STATUS_ID),
    "generic": VehicleProfile(
        name="generic", autopilot=None, methods=("rc_override", "actuator_target", "do_set_actuator"),
        mode_for_method={}, mode_names={}, feedback_message_id=SERVO_OUTPUT_RAW_ID),
}
DEFAULT_PROFILE = "ardupilot-rover"


def profile(name: str) -> VehicleProfile:
    """The profile of a name; ValueError naming the known ones."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown vehicle {name!r} (expected one of {', '.join(PROFILES)})") from None
