"""The gateway's step: estimate, guide, control. Plain code with no I/O.

The real-time loop on the boat, the lockstep simulator and replay all call ``Gateway.step`` the same
way: the samples that arrived since the last tick (protocol-free, see hil/base/samples.py), stamped on the
run's clock, in; actuator commands and the records to log, out. Only transports differ between them.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from operator import attrgetter
from typing import TYPE_CHECKING

from hil.base.frames import wrap_deg
from hil.base.samples import (
    ActuatorCommand,
    ActuatorState,
    CourseSpeed,
    Heading,
    PositionFix,
    PositionSigma,
    RateOfTurn,
    Sample,
    SensorInvalid,
)
from hil.core.alarms import DEAD_RECKONING, HOLD_HEADING, MIDSHIPS, NORMAL, STOP, AlarmMatrix, bounded_rudder
from hil.core.controllers import LqgTrackController, PdpiTrackController, SpeedController
from hil.core.ekf import SteeringEkf
from hil.core.estimator import Estimate, FilterpyKalman, PaperKalman
from hil.core.guidance import GuidanceOutput, WaypointGuidance
from hil.core.map_messages import (
    BODY_FRAME,
    ellipsoidal_altitude_m,
    estimate_fix,
    frame_transform,
    location_fix,
)
from hil.core.plausibility import Plausibility
from hil.core.records import Record, event, make_record
from hil.core.route_map import route_geojson
from hil.core.track_pilot import TrackPilot
from hil.core.trials import make_manoeuvre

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


_NEVER_S = -math.inf  # the time of what has not happened yet (a module name: read every tick)
_ARRIVAL = attrgetter("t_s")  # a tick takes its samples in time order (stable for equal times)


def _take_course_speed(sample: CourseSpeed, records: list[Record]) -> None:
    """Validity already judged by the decoder; SOG/COG are logged raw on /dgps/nmea."""


@dataclass(slots=True)  # not frozen, as hil.core.estimator.Estimate (built every tick)
class StepResult:
    command: ActuatorCommand
    records: list[Record]
    guidance: GuidanceOutput | None
    finished: bool
    mode: str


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
        self.plausibility = Plausibility(mission.plausibility, self.frame, mission.route.waypoints_m,
                                         mission.failsafe)
        self.tick = 0
        self.finished = False
        self.legs_completed = 0
        self._sigma: PositionSigma | None = None
        self._rate_of_turn_deg_s: float | None = None
        self._last_ths_s: float | None = None
        self._last_fix_s = _NEVER_S
        self._last_heading_s = _NEVER_S
        self.alarms = AlarmMatrix(mission.failsafe)
        self.mode = NORMAL
        self._last_rudder_cmd_deg = 0.0
        self._slewing = True  # the first controlled command, too, leaves midships at a bounded rate
        self._hold_heading_deg = 0.0
        self._last_guidance: GuidanceOutput | None = None
        self._waiting_reported = False
        self._route_written = False
        self._route_leg: int | None = None  # the active leg /route last showed
        self._altitude_m = 0.0  # of the last fix, for the estimate's LocationFix
        self._takers = self._takers_by_type()
        self._pilot = self.track if isinstance(self.track, TrackPilot) else None

    # -- samples -------------------------------------------------------------------------------
    # Each fix and heading gets one verdict from the gates (hil.core.verdict); the alarm matrix
    # hears that verdict, and the filter takes the sample exactly when it is usable.
    def _take(self, sample: Sample, records: list[Record]) -> None:
        """Any sample, by its kind (the tick itself looks the taker up by type: ``_takers``)."""
        for kind, taker in self._takers.items():
            if isinstance(sample, kind):
                taker(sample, records)
                return

    def _takers_by_type(self) -> dict[type, Callable[[Sample, list[Record]], None]]:
        """The method that takes each kind of sample: a tick takes about three samples, and a
        lookup by type is a fraction of the chain of isinstance tests it replaces."""
        return {PositionFix: self._take_fix, Heading: self._take_heading,
                RateOfTurn: self._take_rate_of_turn, PositionSigma: self._take_sigma,
                SensorInvalid: self._sensor_invalid, ActuatorState: self._take_actuator_state,
                CourseSpeed: _take_course_speed}

    def _take_heading(self, heading: Heading, records: list[Record]) -> None:
        """A heading, unless it is a gyro sample already taken (HDT beside THS)."""
        t_s = heading.t_s
        if t_s == self._last_heading_s:
            return  # HDT and THS of one gyro sample, stamped by the same read
        if heading.mode:
            self._last_ths_s = t_s
        elif self._last_ths_s is not None and t_s - self._last_ths_s <= THS_PREFERRED_S:
            return  # the same gyro sample already came as THS, which carries its validity
        verdict = self.plausibility.judge_heading(heading, records)
        self.alarms.heading(t_s, verdict)
        if not verdict.usable:
            return  # frozen, a jump, or of a mode that does not steer: no measurement of ψ
        if verdict.reinitialise:
            estimate = self.estimator.estimate()
            if estimate is not None:  # onto the new heading, keeping the position
                self.estimator.reset()
                self.estimator.update_position(t_s, estimate.north_m, estimate.east_m)
        message = {"heading_deg": heading.heading_deg}
        if self._rate_of_turn_deg_s is not None:  # omitted until a first ROT (no null in the log)
            message["rate_of_turn_deg_s"] = self._rate_of_turn_deg_s
        records.append(make_record(("/gyro/heading", t_s, message)))
        self.estimator.update_heading(t_s, heading.heading_deg)
        self._last_heading_s = t_s

    def _take_rate_of_turn(self, sample: RateOfTurn, records: list[Record]) -> None:
        if self.plausibility.judge_rate_of_turn(sample, records).usable:
            self._rate_of_turn_deg_s = sample.rate_of_turn_deg_s

    def _take_sigma(self, sample: PositionSigma, records: list[Record]) -> None:
        if self.plausibility.judge_sigma(sample, records).usable:
            self._sigma = sample

    def _take_actuator_state(self, sample: ActuatorState, records: list[Record]) -> None:
        records.append(make_record(("/actuators/state", sample.t_s, {
            "rudder_deg": sample.rudder_deg, "propeller": sample.propeller})))
        self.alarms.actuator_feedback(sample.t_s, sample.rudder_deg)

    def _take_fix(self, fix: PositionFix, records: list[Record]) -> None:
        """The gate compares the fix with the filter predicted to its time (the one prediction)."""
        self.estimator.predict(fix.t_s)
        estimate = self.estimator.estimate()
        predicted = None if estimate is None else (estimate.north_m, estimate.east_m)
        verdict = self.plausibility.judge_fix(fix, predicted, records)
        self.alarms.fix(fix.t_s, fix.quality, verdict)
        if not verdict.usable:
            return  # the filter dead-reckons without it
        if verdict.reinitialise and estimate is not None:
            self.estimator.reset()  # onto the new position, keeping the heading
            self.estimator.update_heading(fix.t_s, estimate.psi_deg)
        north_m, east_m = verdict.local_m
        sigma = self._sigma if (self._sigma is not None
                                and fix.t_s - self._sigma.t_s <= SIGMA_MAX_AGE_S) else None
        records.append(make_record(("/dgps/fix", fix.t_s, location_fix(fix, sigma))))
        self._altitude_m = ellipsoidal_altitude_m(fix)
        self.estimator.update_position(fix.t_s, north_m, east_m,
                                       sigma.sigma_lat_m if sigma else None,
                                       sigma.sigma_lon_m if sigma else None)
        self._last_fix_s = fix.t_s

    def _sensor_invalid(self, sample: SensorInvalid, records: list[Record] | None = None) -> None:
        """A sensor's own report that it has no valid value: the alarms hear it at once."""
        if sample.source == "dgps" and sample.sentence == "GGA":
            self.alarms.no_fix_reported(sample.t_s)
        elif sample.source == "gyro" and sample.sentence == "THS":
            self.alarms.heading_invalid(sample.t_s, "THS mode V: the gyro reports its heading invalid")
        elif sample.source == "gyro" and sample.sentence == "ROT":
            self._rate_of_turn_deg_s = None
            self.plausibility.rate_of_turn_lost()

    # -- the tick ------------------------------------------------------------------------------
    def step(self, t_s: float, samples: Iterable[Sample]) -> StepResult:
        """Advance to tick time t_s with the samples that arrived since the last tick."""
        records: list[Record] = []
        takers = self._takers
        for sample in sorted(samples, key=_ARRIVAL):
            taker = takers.get(type(sample))
            if taker is None:
                self._take(sample, records)  # a subclass of a sample type
            else:
                taker(sample, records)
        self.tick += 1
        if not self._route_written:
            records.append(self._route_record(t_s, None))
            self._route_written = True
        if self.finished:
            records.append(self._control_record(t_s, SAFE_COMMAND))
            return StepResult(SAFE_COMMAND, records, None, True, self.mode)
        if self._last_fix_s == _NEVER_S or self._last_heading_s == _NEVER_S:
            if not self._waiting_reported:
                records.append(event(t_s, "info", "gateway.waiting",
                                     "waiting for a first position fix and heading"))
                self._waiting_reported = True
            records.append(self._control_record(t_s, SAFE_COMMAND))
            return StepResult(SAFE_COMMAND, records, None, False, self.mode)
        estimator = self.estimator
        estimator.predict(t_s)
        estimate = estimator.estimate()
        mode = self._action(t_s, estimate, records)
        guidance = self._guide(t_s, mode, estimate, records)
        command = self._command(t_s, mode, estimate, guidance, records)
        self._add_estimate_records(t_s, estimate, guidance, records)
        records.append(self._control_record(t_s, command))
        return StepResult(command, records, guidance, self.finished, mode)

    def _action(self, t_s: float, estimate: Estimate, records: list[Record]) -> str:
        """The alarm matrix's action at t_s; a change of it starts a slew of the rudder."""
        mode, alarm_records = self.alarms.update(t_s)
        records += alarm_records
        if mode != self.mode:
            if mode == HOLD_HEADING:
                self._hold_heading_deg = estimate.psi_deg
            self.mode = mode
            self._slewing = True
        return mode

    def _guide(self, t_s: float, mode: str, estimate: Estimate, records: list[Record]
               ) -> GuidanceOutput:
        """Guidance on the estimate (or the held heading), the map's active leg, leg events."""
        if mode == HOLD_HEADING and self._last_guidance is not None:
            # the position is no longer trusted: steer the held heading, no cross-track feedback
            guidance = dataclasses.replace(self._last_guidance, psi_k_deg=self._hold_heading_deg,
                                           cross_track_m=0.0, switched=False)
        else:
            guidance = self.guidance.update(estimate.north_m, estimate.east_m)
            self._last_guidance = guidance
        active_leg = None if guidance.finished else guidance.leg
        if active_leg != self._route_leg:  # the map shows which leg is being sailed
            records.append(self._route_record(t_s, active_leg))
        if guidance.switched:
            self.legs_completed += 1
            records.append(event(t_s, "info", "guidance.leg",
                                 f"waypoint {guidance.leg + 1} reached: leg {guidance.leg + 1} of "
                                 f"{guidance.legs_total} done"
                                 if guidance.finished else
                                 f"leg {guidance.leg + 1} of {guidance.legs_total} "
                                 f"(course {guidance.psi_k_deg:.1f} deg)"))
        return guidance

    def _command(self, t_s: float, mode: str, estimate: Estimate, guidance: GuidanceOutput,
                 records: list[Record]) -> ActuatorCommand:
        """The action's command, slewed after a change; the track alarms while on the route."""
        if guidance.finished:
            self.finished = True
            records.append(event(t_s, "info", "mission.finished", "last waypoint reached"))
            command = SAFE_COMMAND
        elif mode == STOP:
            command = ActuatorCommand(rudder_cmd_deg=0.0, propeller_cmd=PROPELLER_STOP)
        elif mode == MIDSHIPS:
            command = ActuatorCommand(
                rudder_cmd_deg=0.0,
                propeller_cmd=self.speed.feed_forward(self.mission.failsafe.slow_speed_m_s))
        elif self.manoeuvre is not None:
            command = self._manoeuvre_command(t_s, estimate, records)
        else:
            command = ActuatorCommand(  # rudder_cmd_deg, propeller_cmd (positional: every tick)
                self.track.update(self.dt_s, estimate, guidance),
                self.speed.update(self.dt_s, estimate.u_m_s, guidance.speed_set_m_s))
        if not self.finished:
            if self._slewing:
                command = self._slewed(command)
            self._last_rudder_cmd_deg = command.rudder_cmd_deg
            if mode in (NORMAL, DEAD_RECKONING) and self.manoeuvre is None:  # a trial leaves the route
                self.alarms.track(t_s, guidance.cross_track_m,
                                  wrap_deg(guidance.psi_k_deg - estimate.psi_deg))
                records += self.alarms.take_events()
        self.alarms.command(command.rudder_cmd_deg)
        if self._pilot is not None:
            self._pilot.commanded(command.rudder_cmd_deg)
        return command

    def _add_estimate_records(self, t_s: float, estimate: Estimate, guidance: GuidanceOutput,
                              records: list[Record]) -> None:
        """/estimate, /estimate/fix, /estimate/pose and /guidance of the tick, appended to records."""
        lat_deg, lon_deg = self.frame.to_geodetic(estimate.north_m, estimate.east_m)
        records += (
            make_record(("/estimate", t_s, {
                "x_m": estimate.north_m, "y_m": estimate.east_m, "psi_deg": estimate.psi_deg,
                "u_m_s": estimate.u_m_s, "v_m_s": estimate.v_m_s, "r_deg_s": estimate.r_deg_s})),
            make_record(("/estimate/fix", t_s,
                         estimate_fix(lat_deg, lon_deg, self._altitude_m, estimate.psi_deg))),
            make_record(("/estimate/pose", t_s, frame_transform(
                BODY_FRAME, estimate.north_m, estimate.east_m, estimate.psi_deg))),
            make_record(("/guidance", t_s, {
                "leg": guidance.leg, "psi_k_deg": guidance.psi_k_deg,
                "cross_track_m": guidance.cross_track_m,
                "cross_track_integral_m_s": self.track.cross_track_integral_m_s,
                "speed_set_m_s": guidance.speed_set_m_s,
                "distance_to_waypoint_m": guidance.distance_to_waypoint_m})),
        )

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

    def _slewed(self, command: ActuatorCommand) -> ActuatorCommand:
        """After a change of action the rudder command moves at the steering gear's rate, never in
        a step; once it has reached what the action asks, it is free again (``_slewing`` False)."""
        rudder_deg = bounded_rudder(self._last_rudder_cmd_deg, command.rudder_cmd_deg,
                                    self.mission.failsafe.steering_rate_deg_s, self.dt_s)
        self._slewing = abs(rudder_deg - command.rudder_cmd_deg) > 1e-9
        return ActuatorCommand(rudder_deg, command.propeller_cmd)

    # -- inputs from outside the tick ----------------------------------------------------------
    def observe(self, name: str, cause: str | None) -> None:
        """A condition seen outside the core (loop overruns, log writer, disk, actuator link): its
        cause while it holds, None when it has gone (hil.core.alarms.AlarmMatrix.observe)."""
        self.alarms.observe(name, cause)

    def acknowledge(self, t_s: float, who: str = "operator") -> None:
        """The operator acknowledges the alarms (the event goes out with the next tick's records)."""
        self.alarms.acknowledge(t_s, who)

    def _route_record(self, t_s: float, active_leg: int | None) -> Record:
        """/route (foxglove.GeoJSON): at the first tick and whenever the active leg changes."""
        self._route_leg = active_leg
        return Record("/route", t_s, {"geojson": route_geojson(self.mission.route, self.frame, active_leg)})

    def _control_record(self, t_s: float, command: ActuatorCommand) -> Record:
        return make_record(("/control", t_s, {"controller": self.mission.controller,
                                              "rudder_cmd_deg": command.rudder_cmd_deg,
                                              "propeller_cmd": command.propeller_cmd}))

