"""Actuator calibration: rudder degrees and propeller units ↔ MAVLink actuator values (PWM or [-1, 1]).

Usage::

    cal = ActuatorCalibration(method="rc_override")
    cal.rudder_deg_to_pwm(35.0)       # 1100 µs: full port rudder on ArduPilot's default steering
    cal.propeller_to_pwm(350.0)       # 1700 µs: half ahead
    cal.pwm_to_rudder_deg(1100)       # 35.0

One signed *command value* c ∈ [-1, 1] per actuator sits between the physical unit and the wire:

- Rudder: c = -δ / δ_max, so c > 0 steers to starboard. The project's δ is positive when it turns the
  bow to port (hil/base/frames.py, SNAME sign); ArduPilot Rover's steering input and PX4's yaw control are
  positive to the right (starboard), hence the minus sign. On an unreversed channel full port rudder
  (+35°) is ``min_us`` and full starboard rudder (-35°) is ``max_us``.
- Propeller: c = n / n_max for n ≥ 0 and c = n / |n_min| for n < 0 (astern), in the paper's propeller
  units (eq. 47: n = 292.0 u + 84.8, so the model's 0.8 m/s needs n ≈ 318). The default range is
  0 .. 700 units ahead and no astern (``propeller_min = 0``): 700 leaves margin above the simulator's
  command limit of 600 (sim/actuators.py) so the limit is the controller's, not the PWM range's.
- ``reversed`` flips the sign of c (the servo or motor is mounted or wired the other way); it applies
  to every method, so the flag describes the boat, not the protocol.

c → PWM is piecewise linear about the trim, as ArduPilot's SERVOn_MIN/TRIM/MAX::

    pwm = trim + c (max - trim)   for c ≥ 0
    pwm = trim + c (trim - min)   for c < 0

so an asymmetric trim keeps c = 0 exactly at the trim. A dead zone ``dead_zone_us`` = z (ArduPilot's
RCn_DZ) is the band trim ± z that the board reads as c = 0: it maps c ∈ (0, 1] onto
(trim + z, max] and c ∈ [-1, 0) onto [min, trim - z), as ArduPilot's ``pwm_to_angle_dz_trim``::

    c = (pwm - (trim + z)) / (max - (trim + z))   for pwm > trim + z
    c = (pwm - (trim - z)) / ((trim - z) - min)   for pwm < trim - z,   else 0

so a small command is sent just outside the band and is not lost in it.

Command calibration and feedback calibration are separate: on ArduPilot Rover RC_CHANNELS_OVERRIDE
passes through the RC *input* calibration (RCn_MIN/TRIM/MAX/DZ: ``rudder``, ``throttle``), the
servo outputs read back in SERVO_OUTPUT_RAW through the *output* one (SERVOn_MIN/TRIM/MAX:
``rudder_output``, ``throttle_output``, channel = the servo output number). Without an output
channel the feedback is read with the command channel's numbers and no dead zone. For the
throttle, trim is "stop": a reversible ESC uses the ArduPilot defaults 1100/1500/1900; a
one-direction ESC sets ``trim_us = min_us``.
PWM is rounded to whole microseconds, so a round trip is good to half a step: 35°/400 µs / 2 ≈ 0.044°
of rudder and 700/400 µs / 2 ≈ 0.88 propeller units with the defaults.

The normalized forms (SET_ACTUATOR_CONTROL_TARGET controls, MAV_CMD_DO_SET_ACTUATOR params) are c
itself: the MAVLink spec norms them to [-1, 1] with 0 neutral, throttle 0..1 ahead and negative
astern, which is the same sign convention.

Channel numbers are 1-based: the RC channel for RC_CHANNELS_OVERRIDE and the servo output read back in
SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS (ArduPilot Rover: steering RC1/SERVO1, throttle RC3/SERVO3);
``controls[channel - 1]`` of SET_ACTUATOR_CONTROL_TARGET (PX4 group 0: yaw is channel 3, throttle 4);
actuator number ``channel`` of MAV_CMD_DO_SET_ACTUATOR (actuators 7.. go in later sets of six).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Any

from hil.base.ranges import Range

METHODS = ("rc_override", "actuator_target", "do_set_actuator")
"""RC_CHANNELS_OVERRIDE, SET_ACTUATOR_CONTROL_TARGET, COMMAND_LONG MAV_CMD_DO_SET_ACTUATOR."""

_MAX_CHANNEL = {"rc_override": 16, "actuator_target": 8, "do_set_actuator": 16}
"""Highest usable channel per method: RC_CHANNELS_OVERRIDE has 18 but SERVO_OUTPUT_RAW, which reads
the same channel back, has 16; SET_ACTUATOR_CONTROL_TARGET has 8 controls."""


def _clamp(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


def _finite(value: float, name: str) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{name} is not finite: {value}")
    return float(value)


@dataclass(frozen=True, slots=True)
class PwmChannel:
    """One channel: 1-based number, PWM end points and trim (µs), dead zone (µs) about trim, reversal."""
    channel: int
    min_us: Annotated[int, Range(500, 2500, "servo pulses lie within 500-2500 us")] = 1100
    trim_us: Annotated[int, Range(500, 2500, "servo pulses lie within 500-2500 us")] = 1500
    max_us: Annotated[int, Range(500, 2500, "servo pulses lie within 500-2500 us")] = 1900
    reversed: bool = False
    dead_zone_us: int = 0

    def __post_init__(self) -> None:
        if self.channel < 1:
            raise ValueError(f"channel {self.channel}: channels are 1-based")
        if not 500 <= self.min_us < self.max_us <= 2500:
            raise ValueError(f"PWM range {self.min_us}..{self.max_us} µs is not within 500..2500")
        if not self.min_us <= self.trim_us <= self.max_us:
            raise ValueError(f"trim {self.trim_us} µs outside {self.min_us}..{self.max_us}")
        if not 0 <= self.dead_zone_us < 200 or (self.dead_zone_us
                                                and self.trim_us + self.dead_zone_us >= self.max_us):
            raise ValueError(f"dead zone {self.dead_zone_us} µs must be 0..199 and inside the range")

    def without_dead_zone(self) -> PwmChannel:
        """The same channel read without a dead zone (a servo output)."""
        return PwmChannel(self.channel, self.min_us, self.trim_us, self.max_us, self.reversed)

    def value_to_pwm(self, command_value: float) -> int:
        """PWM (µs, whole) of a command value c ∈ [-1, 1] (clamped), piecewise linear about trim."""
        c = _clamp(_finite(command_value, "command value"), -1.0, 1.0)
        z = self.dead_zone_us
        if c == 0.0:
            return self.trim_us
        if c > 0.0:  # just outside the band at least, so the smallest command still counts
            high = self.trim_us + z
            pwm = int(round(high + c * (self.max_us - high)))
            return min(max(pwm, high + 1) if z else pwm, self.max_us)
        low = max(self.trim_us - z, self.min_us)
        pwm = int(round(low + c * (low - self.min_us)))
        return max(min(pwm, low - 1) if z else pwm, self.min_us)

    def pwm_to_value(self, pwm_us: float) -> float:
        """Command value c ∈ [-1, 1] of a PWM (µs, clamped to min..max); inverse of value_to_pwm.

        Inside the dead zone (trim ± dead_zone_us) the value is 0.
        """
        pwm = _clamp(_finite(pwm_us, "PWM"), self.min_us, self.max_us)
        high, low = self.trim_us + self.dead_zone_us, self.trim_us - self.dead_zone_us
        if pwm > high:
            return (pwm - high) / (self.max_us - high)
        if pwm < low:
            return (pwm - low) / (low - self.min_us)
        return 0.0


@dataclass(frozen=True, slots=True)
class ActuatorCalibration:
    """How rudder (deg) and propeller (paper's units) commands become MAVLink values; see module doc.

    method: one of :data:`METHODS`. rudder_limit_deg: |δ| at full PWM span (commands saturate there).
    propeller_max: units at c = +1 (> 0); propeller_min: units at c = -1 (≤ 0, 0 = no astern).
    control_group: group_mlx of SET_ACTUATOR_CONTROL_TARGET. rudder_output/throttle_output: the servo
    output calibration the feedback is read with (None: the command channel without dead zone).
    """
    method: str = "rc_override"
    rudder: PwmChannel = field(default_factory=lambda: PwmChannel(channel=1))
    throttle: PwmChannel = field(default_factory=lambda: PwmChannel(channel=3))
    rudder_limit_deg: float = 35.0
    propeller_max: float = 700.0
    propeller_min: float = 0.0
    control_group: int = 0
    rudder_output: PwmChannel | None = None
    throttle_output: PwmChannel | None = None

    @property
    def rudder_feedback(self) -> PwmChannel:
        """The channel rudder feedback (SERVO_OUTPUT_RAW) is read with."""
        return self.rudder_output or self.rudder.without_dead_zone()

    @property
    def throttle_feedback(self) -> PwmChannel:
        """The channel propeller feedback is read with."""
        return self.throttle_output or self.throttle.without_dead_zone()

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method {self.method!r} is not one of {METHODS}")
        if self.rudder.channel == self.throttle.channel:
            raise ValueError(f"rudder and throttle share channel {self.rudder.channel}")
        highest = _MAX_CHANNEL[self.method]
        for name, channel in (("rudder", self.rudder), ("throttle", self.throttle)):
            if channel.channel > highest:
                raise ValueError(f"{name} channel {channel.channel} > {highest} for {self.method}")
        if not 0.0 < self.rudder_limit_deg <= 90.0:
            raise ValueError(f"rudder limit {self.rudder_limit_deg}° is not in (0, 90]")
        if not self.propeller_max > 0.0 or not self.propeller_min <= 0.0:
            raise ValueError(f"propeller range {self.propeller_min}..{self.propeller_max} must span 0")

    # --- normalized forms (SET_ACTUATOR_CONTROL_TARGET, MAV_CMD_DO_SET_ACTUATOR) ---

    def rudder_deg_to_normalized(self, rudder_deg: float) -> float:
        """c = -δ/δ_max (reversal applied), clamped to [-1, 1]; + steers to starboard."""
        c = -_finite(rudder_deg, "rudder") / self.rudder_limit_deg
        c = _clamp(c, -1.0, 1.0)
        return -c if self.rudder.reversed else c

    def normalized_to_rudder_deg(self, command_value: float) -> float:
        """δ (deg, + bow to port) of a command value; inverse of rudder_deg_to_normalized."""
        c = _clamp(_finite(command_value, "command value"), -1.0, 1.0)
        if self.rudder.reversed:
            c = -c
        return -c * self.rudder_limit_deg + 0.0  # + 0.0 turns -0.0 into 0.0

    def propeller_to_normalized(self, propeller: float) -> float:
        """c = n/n_max ahead, n/|n_min| astern (reversal applied), clamped to [-1, 1]."""
        n = _clamp(_finite(propeller, "propeller"), self.propeller_min, self.propeller_max)
        if n >= 0.0:
            c = n / self.propeller_max
        else:
            c = n / -self.propeller_min
        return -c if self.throttle.reversed else c

    def normalized_to_propeller(self, command_value: float) -> float:
        """Propeller units of a command value; inverse of propeller_to_normalized."""
        c = _clamp(_finite(command_value, "command value"), -1.0, 1.0)
        if self.throttle.reversed:
            c = -c
        return (c * self.propeller_max if c >= 0.0 else -c * self.propeller_min) + 0.0

    # --- PWM forms (RC_CHANNELS_OVERRIDE, SERVO_OUTPUT_RAW, ACTUATOR_OUTPUT_STATUS) ---

    def rudder_deg_to_pwm(self, rudder_deg: float) -> int:
        """PWM (µs) of the rudder channel for δ (deg, + bow to port), saturated at ±rudder_limit_deg."""
        return self.rudder.value_to_pwm(self.rudder_deg_to_normalized(rudder_deg))

    def pwm_to_rudder_deg(self, pwm_us: float) -> float:
        """δ (deg, + bow to port) of a rudder-channel PWM (µs)."""
        return self.normalized_to_rudder_deg(self.rudder.pwm_to_value(pwm_us))

    def propeller_to_pwm(self, propeller: float) -> int:
        """PWM (µs) of the throttle channel for a propeller speed (paper's units), saturated."""
        return self.throttle.value_to_pwm(self.propeller_to_normalized(propeller))

    def pwm_to_propeller(self, pwm_us: float) -> float:
        """Propeller speed (paper's units) of a throttle-channel PWM (µs)."""
        return self.normalized_to_propeller(self.throttle.pwm_to_value(pwm_us))

    # --- feedback (servo output) forms ---

    def feedback_pwm_to_rudder_deg(self, pwm_us: float) -> float:
        """δ (deg) of a rudder servo output PWM (µs), by the output calibration (its reversal)."""
        c = self.rudder_feedback.pwm_to_value(pwm_us)
        return -(-c if self.rudder_feedback.reversed else c) * self.rudder_limit_deg + 0.0

    def feedback_pwm_to_propeller(self, pwm_us: float) -> float:
        """Propeller units of a throttle servo output PWM (µs), by the output calibration."""
        c = self.throttle_feedback.pwm_to_value(pwm_us)
        c = -c if self.throttle_feedback.reversed else c
        return (c * self.propeller_max if c >= 0.0 else -c * self.propeller_min) + 0.0

    def rudder_deg_to_feedback_pwm(self, rudder_deg: float) -> int:
        """The rudder servo output PWM (µs) showing δ (deg) (the stand-in vehicle's feedback)."""
        c = _clamp(-_finite(rudder_deg, "rudder") / self.rudder_limit_deg, -1.0, 1.0)
        return self.rudder_feedback.value_to_pwm(-c if self.rudder_feedback.reversed else c)

    def propeller_to_feedback_pwm(self, propeller: float) -> int:
        """The throttle servo output PWM (µs) showing a propeller speed."""
        n = _clamp(_finite(propeller, "propeller"), self.propeller_min, self.propeller_max)
        c = n / self.propeller_max if n >= 0.0 else n / -self.propeller_min
        return self.throttle_feedback.value_to_pwm(-c if self.throttle_feedback.reversed else c)


def calibration_from_mapping(table: dict[str, Any]) -> ActuatorCalibration:
    """An ActuatorCalibration from a devices-file table (TOML), e.g.::

        method = "rc_override"
        rudder_limit_deg = 35.0
        propeller_max = 700.0
        rudder = { channel = 1, min_us = 1100, trim_us = 1500, max_us = 1900, reversed = false }
        throttle = { channel = 3, dead_zone_us = 30 }
        rudder_output = { channel = 1, min_us = 1000, trim_us = 1500, max_us = 2000 }

    Missing keys take the defaults; an unknown key is a ValueError (a typo must not pass silently).
    """
    scalars = {"method", "rudder_limit_deg", "propeller_max", "propeller_min", "control_group"}
    channel_keys = {"channel", "min_us", "trim_us", "max_us", "reversed", "dead_zone_us"}
    channels = ("rudder", "throttle", "rudder_output", "throttle_output")
    unknown = set(table) - scalars - set(channels)
    if unknown:
        raise ValueError(f"unknown calibration keys: {sorted(unknown)}")
    arguments: dict[str, Any] = {key: table[key] for key in scalars & set(table)}
    for name in channels:
        if name in table:
            sub = dict(table[name])
            if set(sub) - channel_keys:
                raise ValueError(f"unknown {name} keys: {sorted(set(sub) - channel_keys)}")
            arguments[name] = PwmChannel(**sub)
    return ActuatorCalibration(**arguments)
