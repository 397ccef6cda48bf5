"""The log records of a run steered by the firmware's own navigation (``controller = "ardupilot-auto"``).

Usage, once per tick of the run (the firmware in AUTO is the controller; nothing is stepped)::

    records = FirmwareRecords(mission.route)
    estimate, command = telemetry.estimate(), telemetry.command()     # drivers.mavlink_telemetry
    log(records.tick(t_s, estimate, command, progress.active_leg, progress.complete))

The topics and fields are those a lockstep ``hil sim`` writes (hil/log/contract.py), so that
``hil report`` gives Table 7 and the hardware indices for the firmware's track-keeping:

- ``/control`` {controller "ardupilot-auto", rudder_cmd_deg, propeller_cmd}: the firmware's servo
  outputs read as commands (what the plant is told);
- ``/estimate`` {x_m, y_m, psi_deg, u_m_s, v_m_s, r_deg_s}: the firmware's EKF, north/east m from
  the mission's origin, ψ deg clockwise from north;
- ``/guidance`` {leg, psi_k_deg, cross_track_m, cross_track_integral_m_s, speed_set_m_s,
  distance_to_waypoint_m}: the leg the firmware is sailing (drivers.mavlink_mission
  MissionProgress.active_leg), its course ψ_k, the cross-track error of the firmware's position
  from that leg (+ to starboard, hil.base.frames.cross_track_m), its integral over the ticks
  (Σ e_y Δt, m·s: the firmware keeps none of its own; this is the same sum the paper's integral
  term holds), the leg's set speed and the distance to its end waypoint;
- ``/events`` ``guidance.leg`` when the leg changes and ``mission.finished`` once, as the step
  writes them (the report counts legs and the end from them).

A tick before the firmware has both an estimate and a command writes nothing (the log starts when
the firmware's navigation can be judged).
"""
from __future__ import annotations

import math

from drivers.mavlink_telemetry import FirmwareCommand, FirmwareEstimate
from hil.base.frames import cross_track_m
from hil.core.guidance import Route
from hil.core.records import Record, event

CONTROLLER = "ardupilot-auto"


class FirmwareRecords:
    """Per tick, the firmware's state and commands as the project's records (module docstring)."""

    def __init__(self, route: Route, controller: str = CONTROLLER) -> None:
        self.route = route
        self.controller = controller
        self.leg: int | None = None
        self.finished = False
        self.cross_track_integral_m_s = 0.0
        self._last_t_s: float | None = None

    def tick(self, t_s: float, estimate: FirmwareEstimate | None, command: FirmwareCommand | None,
             leg: int, complete: bool) -> list[Record]:
        """The records of one tick at run time t_s (s): the firmware's ``estimate`` and ``command``,
        the ``leg`` it sails (0-based) and whether its mission is ``complete``."""
        if estimate is None or command is None:
            return []
        leg = min(max(leg, 0), self.route.legs_total - 1)
        records = self._leg_events(t_s, leg, complete)
        guidance = self._guidance(t_s, estimate, leg)
        records += [
            Record("/estimate", t_s, {"x_m": estimate.north_m, "y_m": estimate.east_m,
                                      "psi_deg": estimate.psi_deg, "u_m_s": estimate.u_m_s,
                                      "v_m_s": estimate.v_m_s, "r_deg_s": estimate.r_deg_s}),
            Record("/guidance", t_s, guidance),
            Record("/control", t_s, {"controller": self.controller,
                                     "rudder_cmd_deg": command.rudder_cmd_deg,
                                     "propeller_cmd": command.propeller_cmd}),
        ]
        return records

    def _leg_events(self, t_s: float, leg: int, complete: bool) -> list[Record]:
        """guidance.leg on a change of leg (the first tick only sets it), mission.finished once."""
        records = []
        total = self.route.legs_total
        if self.leg is not None and leg != self.leg:
            course = self.route.leg_course_deg(leg)
            records.append(event(t_s, "info", "guidance.leg",
                                 f"leg {leg + 1} of {total} (course {course:.1f} deg)"))
        self.leg = leg
        if complete and not self.finished:
            self.finished = True
            records.append(event(t_s, "info", "guidance.leg",
                                 f"waypoint {total} reached: leg {total} of {total} done"))
            records.append(event(t_s, "info", "mission.finished", "last waypoint reached"))
        return records

    def _guidance(self, t_s: float, estimate: FirmwareEstimate, leg: int) -> dict:
        """/guidance of the firmware's leg, the cross-track integral advanced to t_s."""
        start_north_m, start_east_m = self.route.waypoints_m[leg]
        end_north_m, end_east_m = self.route.waypoints_m[leg + 1]
        course_deg = self.route.leg_course_deg(leg)
        error_m = cross_track_m(estimate.north_m, estimate.east_m, start_north_m, start_east_m, course_deg)
        if self._last_t_s is not None:
            self.cross_track_integral_m_s += error_m * (t_s - self._last_t_s)
        self._last_t_s = t_s
        return {"leg": leg, "psi_k_deg": course_deg, "cross_track_m": error_m,
                "cross_track_integral_m_s": self.cross_track_integral_m_s,
                "speed_set_m_s": self.route.leg_speeds_m_s[leg],
                "distance_to_waypoint_m": math.hypot(end_north_m - estimate.north_m,
                                                     end_east_m - estimate.east_m)}
