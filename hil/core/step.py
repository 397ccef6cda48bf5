"""The gateway's step: estimate, guide, control. Plain code with no I/O.

The real-time loop on the boat, the lockstep simulator and replay all call ``Gateway.step`` the same
way: the samples that arrived since the last tick (protocol-free, see hil/base/samples.py), stamped on the
run's clock, in; actuator commands and the records to log, out. Only transports differ between them.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from hil.core.controllers import LqgTrackController, PdpiTrackController, SpeedController
from hil.core.ekf import SteeringEkf
from hil.core.estimator import FilterpyKalman, PaperKalman
from hil.core.guidance import GuidanceOutput, WaypointGuidance
from hil.core.records import Record, event
from hil.base.samples import (ActuatorCommand, ActuatorState, CourseSpeed, Heading, PositionFix,
                         PositionSigma, RateOfTurn, Sample)
from hil.core.trials import make_manoeuvre
from hil.core.track_pilot import TrackPilot

if TYPE_CHECKING:  # the mission is built above the core (hil.config); the step only reads it
    from hil.config.mission import Mission

# Propeller command when stopped or finished: no shaft speed.
PROPELLER_STOP = 0.0
SAFE_COMMAND = ActuatorCommand(rudder_cmd_deg=0.0, propeller_cmd=PROPELLER_STOP)
# A GST older than this no longer describes the current fix (s).
SIGMA_MAX_AGE_S = 5.0
# A gyrocompass sending both HDT and THS reports each sample twice: while THS (which carries a
# validity mode) keeps arriving, HDT is ignored, so the filter takes each measurement once (s).
THS_PREFERRED_S = 1.0


@dataclass(frozen=True, slots=True)
class StepResult:
    command: ActuatorCommand
    records: list[Record]
    guidance: GuidanceOutput | None
    finished: bool
    mode: str


# Failsafe modes, in the order they take over (see hil.config.mission.FailsafeSettings).
NORMAL, DEAD_RECKONING, HOLD_HEADING, NO_HEADING = "normal", "dead_reckoning", "hold_heading", "no_heading"
_MODE_EVENTS = {
    DEAD_RECKONING: ("warning", "failsafe.dgps_lost", "no valid DGPS fix: dead reckoning"),
    HOLD_HEADING: ("error", "failsafe.hold_heading", "no valid DGPS fix: holding heading"),
    NO_HEADING: ("error", "failsafe.heading_lost", "no heading: rudder midships, propeller slow"),
    NORMAL: ("info", "failsafe.cleared", "position and heading valid again: back on the route"),
}


def make_estimator(mission: Mission) -> PaperKalman | FilterpyKalman | SteeringEkf:
    if mission.controller == "track-pilot":  # the pilot's own model-based estimator, fed its rudder
        return SteeringEkf(mission.steering, mission.ekf)
    if mission.estimator == "filterpy":
        return FilterpyKalman()
    settings = mission.estimator_settings
    return PaperKalman(sample_time_s=1.0 / mission.rate_hz,
                       position_interval_s=settings.position_interval_s,
                       heading_interval_s=settings.heading_interval_s)


def make_track_controller(mission: Mission, estimator=None
                          ) -> LqgTrackController | PdpiTrackController | TrackPilot:
    if mission.controller == "track-pilot":
        if not isinstance(estimator, SteeringEkf):
            estimator = SteeringEkf(mission.steering, mission.ekf)
        return TrackPilot(mission.route, mission.steering, estimator, mission.track_pilot,
                          rudder_limit_deg=mission.rudder_limit_deg)
    if mission.controller == "pdpi":
        return PdpiTrackController(mission.pdpi, rudder_limit_deg=mission.rudder_limit_deg)
    return LqgTrackController(mission.lqg, rudder_limit_deg=mission.rudder_limit_deg)


class Gateway:
    """One mission's estimator, guidance and controllers, advanced one tick at a time."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.frame = mission.frame
        self.dt_s = 1.0 / mission.rate_hz
        self.estimator = make_estimator(mission)
        self.guidance = WaypointGuidance(mission.route)
        self.track = make_track_controller(mission, self.estimator)
        self.speed = SpeedController(mission.speed)
        self.manoeuvre = make_manoeuvre(mission.trial) if mission.trial is not None else None
        self.tick = 0
        self.finished = False
        self.legs_completed = 0
        self._sigma: PositionSigma | None = None
        self._rate_of_turn_deg_s: float | None = None
        self._last_ths_s: float | None = None
        self._last_fix_s = -math.inf
        self._last_heading_s = -math.inf
        self.mode = NORMAL
        self._hold_heading_deg = 0.0
        self._last_guidance: GuidanceOutput | None = None
        self._waiting_reported = False

    # -- samples -------------------------------------------------------------------------------
    def _take(self, sample: Sample, records: list[Record]) -> None:
        if isinstance(sample, PositionFix):
            north, east = self.frame.to_local(sample.lat_deg, sample.lon_deg)
            sigma = self._sigma if (self._sigma is not None
                                    and sample.t_s - self._sigma.t_s <= SIGMA_MAX_AGE_S) else None
            self.estimator.predict(sample.t_s)
            self.estimator.update_position(sample.t_s, north, east,
                                           sigma.sigma_lat_m if sigma else None,
                                           sigma.sigma_lon_m if sigma else None)
            self._last_fix_s = sample.t_s
            records.append(Record("/dgps/fix", sample.t_s, _location_fix(sample, sigma)))
        elif isinstance(sample, Heading):
            if sample.t_s == self._last_heading_s:
                return  # HDT and THS of one gyro sample, stamped by the same read
            if sample.mode:
                self._last_ths_s = sample.t_s
            elif self._last_ths_s is not None and sample.t_s - self._last_ths_s <= THS_PREFERRED_S:
                return  # the same gyro sample already came as THS, which carries its validity
            self.estimator.predict(sample.t_s)
            self.estimator.update_heading(sample.t_s, sample.heading_deg)
            self._last_heading_s = sample.t_s
            records.append(Record("/gyro/heading", sample.t_s,
                                  {"heading_deg": sample.heading_deg,
                                   "rate_of_turn_deg_s": self._rate_of_turn_deg_s}))
        elif isinstance(sample, RateOfTurn):
            self._rate_of_turn_deg_s = sample.rate_of_turn_deg_s
        elif isinstance(sample, PositionSigma):
            self._sigma = sample
        elif isinstance(sample, ActuatorState):
            records.append(Record("/actuators/state", sample.t_s,
                                  {"rudder_deg": sample.rudder_deg, "propeller": sample.propeller}))
        elif isinstance(sample, CourseSpeed):
            pass  # validity already judged by the decoder; SOG/COG are logged raw on /dgps/nmea

    # -- the tick ------------------------------------------------------------------------------
    def step(self, t_s: float, samples: Iterable[Sample]) -> StepResult:
        """Advance to tick time t_s with the samples that arrived since the last tick."""
        records: list[Record] = []
        for sample in sorted(samples, key=lambda s: s.t_s):
            self._take(sample, records)
        self.tick += 1
        if self.finished:
            return StepResult(SAFE_COMMAND, records + self._control_records(t_s, SAFE_COMMAND),
                              None, True, self.mode)
        if self._last_fix_s == -math.inf or self._last_heading_s == -math.inf:
            if not self._waiting_reported:
                records.append(event(t_s, "info", "gateway.waiting",
                                     "waiting for a first position fix and heading"))
                self._waiting_reported = True
            return StepResult(SAFE_COMMAND, records + self._control_records(t_s, SAFE_COMMAND),
                              None, False, self.mode)

        self.estimator.predict(t_s)
        estimate = self.estimator.estimate()
        mode = self._failsafe_mode(t_s)
        if mode != self.mode:
            if mode == HOLD_HEADING:
                self._hold_heading_deg = estimate.psi_deg
            level, name, text = _MODE_EVENTS[mode]
            records.append(event(t_s, level, name, text))
            self.mode = mode
        if mode == HOLD_HEADING and self._last_guidance is not None:
            # the position is no longer trusted: steer the held heading, no cross-track feedback
            guidance = dataclasses.replace(self._last_guidance, psi_k_deg=self._hold_heading_deg,
                                           cross_track_m=0.0, switched=False)
        else:
            guidance = self.guidance.update(estimate.north_m, estimate.east_m)
            self._last_guidance = guidance
        if guidance.switched:
            self.legs_completed += 1
            records.append(event(t_s, "info", "guidance.leg",
                                 f"waypoint {guidance.leg + 1} reached: leg {guidance.leg + 1} of "
                                 f"{guidance.legs_total} done"
                                 if guidance.finished else
                                 f"leg {guidance.leg + 1} of {guidance.legs_total} "
                                 f"(course {guidance.psi_k_deg:.1f} deg)"))
        if guidance.finished:
            self.finished = True
            records.append(event(t_s, "info", "mission.finished", "last waypoint reached"))
            command = SAFE_COMMAND
        elif self.manoeuvre is not None and mode != NO_HEADING:
            command = self._manoeuvre_command(t_s, estimate, records)
        elif mode == NO_HEADING:
            command = ActuatorCommand(
                rudder_cmd_deg=0.0,
                propeller_cmd=self.speed.feed_forward(self.mission.failsafe.slow_speed_m_s))
        else:
            command = ActuatorCommand(
                rudder_cmd_deg=self.track.update(self.dt_s, estimate, guidance),
                propeller_cmd=self.speed.update(self.dt_s, estimate.u_m_s, guidance.speed_set_m_s))
        records.append(Record("/estimate", t_s, {
            "x_m": estimate.north_m, "y_m": estimate.east_m, "psi_deg": estimate.psi_deg,
            "u_m_s": estimate.u_m_s, "v_m_s": estimate.v_m_s, "r_deg_s": estimate.r_deg_s}))
        records.append(Record("/guidance", t_s, {
            "leg": guidance.leg, "psi_k_deg": guidance.psi_k_deg,
            "cross_track_m": guidance.cross_track_m,
            "cross_track_integral_m_s": self.track.cross_track_integral_m_s,
            "speed_set_m_s": guidance.speed_set_m_s,
            "distance_to_waypoint_m": guidance.distance_to_waypoint_m}))
        records += self._control_records(t_s, command)
        return StepResult(command, records, guidance, self.finished, mode)

    def _manoeuvre_command(self, t_s: float, estimate, records: list[Record]) -> ActuatorCommand:
        """A trial's tick: rudder from the manoeuvre, propeller held at f(approach speed)."""
        output = self.manoeuvre.update(t_s, estimate)
        if output.event:
            records.append(event(t_s, "info", "trial.phase", output.event))
        if output.finished:
            self.finished = True
            records.append(event(t_s, "info", "mission.finished", "trial complete"))
            return SAFE_COMMAND
        return ActuatorCommand(rudder_cmd_deg=output.rudder_cmd_deg,
                               propeller_cmd=self.speed.feed_forward(self.mission.trial.approach_speed_m_s))

    def _failsafe_mode(self, t_s: float) -> str:
        settings = self.mission.failsafe
        if t_s - self._last_heading_s > settings.heading_timeout_s:
            return NO_HEADING
        fix_age_s = t_s - self._last_fix_s
        if fix_age_s > settings.dgps_timeout_s + settings.dead_reckoning_max_s:
            return HOLD_HEADING
        if fix_age_s > settings.dgps_timeout_s:
            return DEAD_RECKONING
        return NORMAL

    def _control_records(self, t_s: float, command: ActuatorCommand) -> list[Record]:
        return [Record("/control", t_s, {"controller": self.mission.controller,
                                         "rudder_cmd_deg": command.rudder_cmd_deg,
                                         "propeller_cmd": command.propeller_cmd})]


def _location_fix(fix: PositionFix, sigma: PositionSigma | None) -> dict:
    """foxglove.LocationFix body (the log adds the timestamp)."""
    if sigma is not None:
        covariance = [sigma.sigma_lat_m ** 2, 0.0, 0.0, 0.0, sigma.sigma_lon_m ** 2, 0.0, 0.0, 0.0, 0.0]
        covariance_type = 2  # diagonal known
    else:
        covariance, covariance_type = [0.0] * 9, 0
    return {"frame_id": "dgps", "latitude": fix.lat_deg, "longitude": fix.lon_deg, "altitude": 0.0,
            "position_covariance": covariance, "position_covariance_type": covariance_type}
