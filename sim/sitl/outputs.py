"""The firmware's servo outputs → the plant's rudder angle and propeller command.

Usage::

    parameters = read_parameter_files([BLUE_LADY_PARM])
    outputs = ServoOutputs.from_parameters(parameters)
    rudder_deg, propeller = outputs.commands(packet)        # a sim.sitl.protocol.ServoPacket

ArduPilot Rover drives the servo output whose SERVOn_FUNCTION is 26 (GroundSteering) with its
steering, the one with 70 (Throttle) with its throttle, each as an angle about SERVOn_TRIM between
SERVOn_MIN and SERVOn_MAX (SRV_Channel::pwm_from_angle), SERVOn_REVERSED flipping it. The inverse,
per output (``drivers.calibration.PwmChannel`` without dead zone)::

    c = (pwm − trim) / (max − trim)   for pwm ≥ trim,    c = (pwm − trim) / (trim − min)   below

(c negated when reversed, pwm clamped to min..max), then the project's convention
(drivers/calibration.py): Rover's steering c > 0 is to starboard, the project's rudder δ is + when it
turns the bow to port (hil/base/frames.py), so

    δ = −c · δ_max (deg),      n = c · n_max ahead, c · |n_min| astern (propeller units)

δ_max (``rudder_limit_deg``) is the rudder at full servo travel and n_max the propeller at full
throttle: properties of the boat's servo and drive, not of the firmware. The RC input calibration
(RCn_MIN/TRIM/MAX/DZ/REVERSED of the steering and throttle inputs RCMAP_ROLL, RCMAP_THROTTLE) is read
from the same parameters into the ``ActuatorCalibration``'s command channels: that is what a gateway
talking to this board through RC_CHANNELS_OVERRIDE must use.

Parameter files are ArduPilot's: one ``NAME VALUE`` (or ``NAME,VALUE``) per line, ``#`` comments; a
later file overrides an earlier one, as ``--defaults a.parm,b.parm`` does. Missing names take
ArduPilot Rover's defaults (``ROVER_DEFAULTS``).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from drivers.calibration import ActuatorCalibration, PwmChannel
from sim.sitl.protocol import ServoPacket

STEERING_FUNCTION = 26
"""SERVOn_FUNCTION of Rover's steering output (GroundSteering)."""
THROTTLE_FUNCTION = 70
"""SERVOn_FUNCTION of Rover's throttle output (Throttle)."""
BLUE_LADY_PARM = Path(__file__).with_name("blue-lady.parm")
"""The Blue Lady's parameter file for the firmware (a starting point; see its header)."""

ROVER_DEFAULTS: dict[str, float] = {
    "SERVO1_FUNCTION": STEERING_FUNCTION, "SERVO3_FUNCTION": THROTTLE_FUNCTION,
    "RCMAP_ROLL": 1, "RCMAP_THROTTLE": 3, "RC1_DZ": 30, "RC3_DZ": 30,
}
"""Rover's defaults where they differ from a channel's (MIN 1100, TRIM 1500, MAX 1900, not reversed,
dead zone 0)."""


class ParameterError(ValueError):
    """A parameter file line that is not ``NAME VALUE``, or outputs that steer or throttle nothing."""


def parse_parameters(text: str, source: str = "parameters") -> dict[str, float]:
    """{NAME: value} of an ArduPilot parameter file's text; ParameterError names the bad line."""
    values: dict[str, float] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.replace(",", " ").split()
        try:
            if len(fields) != 2:
                raise ValueError
            values[fields[0].upper()] = float(fields[1])
        except ValueError:
            raise ParameterError(f"{source}:{number}: not 'NAME VALUE': {raw.strip()!r}") from None
    return values


def read_parameter_files(paths: Iterable[Path | str]) -> dict[str, float]:
    """The parameters of several files in order, a later one overriding an earlier one."""
    values: dict[str, float] = {}
    for path in paths:
        values.update(parse_parameters(Path(path).read_text(), str(path)))
    return values


def _channel(parameters: Mapping[str, float], prefix: str, number: int, dead_zone: bool) -> PwmChannel:
    """Channel ``number`` of ``prefix`` (RC or SERVO) with ArduPilot's defaults for missing names."""
    def value(name: str, default: float) -> int:
        """The channel's parameter NAME in whole µs (or 0/1), else Rover's default."""
        return int(round(parameters.get(f"{prefix}{number}_{name}",
                                        ROVER_DEFAULTS.get(f"{prefix}{number}_{name}", default))))
    return PwmChannel(channel=number, min_us=value("MIN", 1100), trim_us=value("TRIM", 1500),
                      max_us=value("MAX", 1900), reversed=bool(value("REVERSED", 0)),
                      dead_zone_us=value("DZ", 0) if dead_zone else 0)


def output_of_function(parameters: Mapping[str, float], function: int) -> int:
    """The one servo output (1..16) whose SERVOn_FUNCTION is ``function``; ParameterError if none or
    several (the plant has one rudder and one propeller)."""
    merged = {**ROVER_DEFAULTS, **parameters}
    outputs = [n for n in range(1, 17) if int(merged.get(f"SERVO{n}_FUNCTION", 0)) == function]
    if len(outputs) != 1:
        raise ParameterError(f"SERVOn_FUNCTION {function} is on outputs {outputs}: the plant needs"
                             " exactly one")
    return outputs[0]


@dataclass(frozen=True, slots=True)
class ServoOutputs:
    """Which servo outputs steer and throttle, and how their PWM reads (module docstring)."""
    calibration: ActuatorCalibration

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, float], rudder_limit_deg: float = 35.0,
                        propeller_max: float = 700.0, propeller_min: float = 0.0) -> ServoOutputs:
        """Outputs of a board with these parameters; δ_max (deg) and n_max, n_min (propeller units)
        at full servo travel (defaults: drivers.calibration's)."""
        steer_in = int(parameters.get("RCMAP_ROLL", ROVER_DEFAULTS["RCMAP_ROLL"]))
        throttle_in = int(parameters.get("RCMAP_THROTTLE", ROVER_DEFAULTS["RCMAP_THROTTLE"]))
        calibration = ActuatorCalibration(
            method="rc_override",
            rudder=_channel(parameters, "RC", steer_in, dead_zone=True),
            throttle=_channel(parameters, "RC", throttle_in, dead_zone=True),
            rudder_limit_deg=rudder_limit_deg, propeller_max=propeller_max, propeller_min=propeller_min,
            rudder_output=_channel(parameters, "SERVO", output_of_function(parameters, STEERING_FUNCTION),
                                   dead_zone=False),
            throttle_output=_channel(parameters, "SERVO", output_of_function(parameters, THROTTLE_FUNCTION),
                                     dead_zone=False))
        return cls(calibration)

    @property
    def steering_output(self) -> int:
        """1-based servo output number of the steering."""
        return self.calibration.rudder_feedback.channel

    @property
    def throttle_output(self) -> int:
        """1-based servo output number of the throttle."""
        return self.calibration.throttle_feedback.channel

    def commands(self, packet: ServoPacket) -> tuple[float, float]:
        """(rudder command δ deg, + bow to port; propeller command, paper's units) of a servo packet.
        A PWM of 0 is no pulse at all (an output not yet driven): read as trim, rudder amidships and
        propeller stopped, not as the far end of the range."""
        steer_us = packet.pwm_of(self.steering_output) or self.calibration.rudder_feedback.trim_us
        throttle_us = packet.pwm_of(self.throttle_output) or self.calibration.throttle_feedback.trim_us
        return (self.calibration.feedback_pwm_to_rudder_deg(steer_us),
                self.calibration.feedback_pwm_to_propeller(throttle_us))
