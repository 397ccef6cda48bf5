"""``controller = "ardupilot-auto"``: ArduPilot Rover's own navigation (AUTO) sails the route on our
plant, the gateway's step estimating and guiding beside it without commanding.

Usage::

    result = run_sitl_auto(mission, "logs/auto.mcap")      # ARDUPILOT_SITL names the binary

The lockstep is hil.run.sitl_lockstep's (the firmware's frames, the same tick on the same simulated
sensors); what differs:

- before the plant is released (the firmware's EKF ready, the plant at rest): the route goes up as a
  MAVLink mission on the firmware's second serial port (serial1, tcp 5762 + 10·instance) with
  drivers.mavlink_mission: WP_RADIUS from the circles of acceptance, WP_SPEED and DO_CHANGE_SPEED
  per leg; the board is armed;
- once released: AUTO (custom mode 10) engaged; the firmware steers from the route's t ≈ 0;
- each tick: the step runs as for any controller (its estimate, guidance, leg switches, alarms, the
  end of the route by our circles, so ``legs_completed`` means what it means for LQG); its command
  is not sent (the link never commands, it reads the firmware's SERVO_OUTPUT_RAW as feedback);
  ``/control`` holds what the plant received in the tick's frame: the firmware's rudder and
  propeller through the SERVOn calibration, controller "ardupilot-auto". ``hil report`` then gives
  Table 7 and the hardware indices of ArduPilot's track-keeping on our ship.

The estimate is the gateway's own (its filter on the simulated DGPS and gyro), as for every other
controller, so the indices of AUTO and of LQG are judged alike; the firmware's own EKF, on which it
navigates, is logged beside it as ``/firmware/estimate`` (hil.run.firmware_records, as in MANUAL).
"""
from __future__ import annotations

from typing import Any

from drivers.mavlink_mission import AUTO_MODE, MissionError, MissionLink, route_mission
from drivers.mavlink_transport import mavutil
from hil.config.mission import Mission
from hil.core.records import Record
from hil.run.sitl_lockstep import run_sitl_lockstep
from hil.run.sitl_session import FirmwareError, FirmwareSession
from sim.sitl.physics import FrameRecord

SERIAL1_OFFSET = 2
"""ardurover's serial1 (a second MAVLink port): serial0's port + 2."""
MISSION_WAIT_S = 300.0
"""Longest wall-clock wait for the upload, arming and AUTO."""


class AutoNavigation:
    """The route as the firmware's mission, AUTO after the release (module docstring)."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.route = route_mission(mission.route, mission.frame)
        self._conn: Any = None
        self._board: MissionLink | None = None

    def before_release(self, session: FirmwareSession) -> None:
        """Connect on serial1, set WP_RADIUS and WP_SPEED, upload the route, arm."""
        self._conn = mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{session.sitl.mavlink_port + SERIAL1_OFFSET}", source_system=255,
            source_component=190, retries=600)
        if self._conn.wait_heartbeat(timeout=MISSION_WAIT_S) is None:
            raise FirmwareError("no heartbeat on the firmware's serial1 for the mission upload")
        self._board = MissionLink(self._conn)
        parameters = self.route.parameters()
        try:
            self._board.set_parameters(parameters)
            self._board.upload(self.route.items)
            self._board.arm(MISSION_WAIT_S)
        except MissionError as exc:
            raise FirmwareError(f"mission upload: {exc}") from None
        session.event("info", "sitl.mission_uploaded",
                      f"route uploaded as {len(self.route.items)} mission items "
                      f"({', '.join(f'{k} {v:g}' for k, v in parameters.items())}); armed")

    def after_release(self, session: FirmwareSession) -> None:
        """AUTO: the firmware sails the route from here."""
        try:
            self._board.set_mode(AUTO_MODE, MISSION_WAIT_S)
        except MissionError as exc:
            raise FirmwareError(f"AUTO: {exc}") from None
        finally:
            self._conn.close()
        session.event("info", "sitl.auto", "AUTO engaged: the firmware's navigation steers")

    def control(self, record: FrameRecord, control: Record) -> Record:
        """The tick's /control: what the plant received in the frame (the firmware's command)."""
        return Record("/control", control.t_s, {"controller": self.mission.controller,
                                                "rudder_cmd_deg": record.rudder_cmd_deg,
                                                "propeller_cmd": record.propeller_cmd})


def run_sitl_auto(mission: Mission, log_path: Any, duration_s: float | None = None, progress=None,
                  **options: Any):
    """The route sailed by the firmware in AUTO (module docstring); options as run_sitl_lockstep's."""
    return run_sitl_lockstep(mission, log_path, duration_s, progress,
                             navigation=AutoNavigation(mission), **options)

