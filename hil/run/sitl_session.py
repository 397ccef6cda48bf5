"""The firmware in the loop: the mission's plant served to ArduPilot Rover SITL, ardurover started on
it, the gateway's actuator link connected to it, and the start (EKF, MANUAL, armed) waited for.

Usage::

    session = FirmwareSession(mission, scratch_dir, on_frame=ticks, on_event=events.put)
    with session:                          # physics server, ardurover, the link: all started
        session.wait_ready()               # EKF using our position, MANUAL, armed; the plant released
        ...                                # on_frame steps the gateway in SITL's frames
    # closed: the link's stop (midships, stop, overrides released) while the physics still runs,
    # then ardurover (SIGTERM, SIGKILL), then the physics server

Network: with ``private_network`` the process first moves into a network namespace of its own
(sim.sitl.firmware.enter_private_network: SITL instance 0, nothing visible outside); otherwise, or
where that is not permitted, the physics server binds the JSON port of the first free instance
(sim.sitl.server.bind_free_instance), which reserves it against parallel sessions (a batch's
workers). ardurover's MAVLink serial0 is then ``tcp:127.0.0.1:5760 + 10·instance``.

The start (docs/ardupilot.md): the plant is held at rest where the mission starts it
(sim.sitl.physics ``held``) while the firmware boots and its EKF converges on our position; the link
asks for MANUAL and arming (``request_mode``, ``request_arm``: ARMING_CHECK refuses until the EKF is
ready); once the heartbeat says armed in MANUAL and the firmware said "EKF3 IMU0 is using GPS", the
plant is released: its clock, the route's, starts at 0 with the mission's initial state.

Clocks: the link runs on SITL's clock (``LockstepPhysics.timestamp_s``): its heartbeats, resends,
time-outs and feedback stamps are in the firmware's time, so a speed-up changes none of them. The
route's clock is SITL's minus the hold (``route_time_s``).
"""
from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from drivers.mavlink_link import MavlinkActuatorLink
from hil.config.mission import Mission
from hil.run.lockstep import build_plant
from sim.sitl.firmware import SitlConfig, SitlProcess, enter_private_network, firmware_path
from sim.sitl.outputs import BLUE_LADY_PARM, ServoOutputs, read_parameter_files
from sim.sitl.physics import FrameRecord, LockstepPhysics
from sim.sitl.protocol import ardupilot_position_m, instance_ports
from sim.sitl.server import PhysicsServer, bind_free_instance

DEFAULT_SPEEDUP = 1000.0
"""--speedup: as fast as the two processes go (docs/ardupilot.md, the pace table)."""
DEFAULT_RATE_HZ = 100
"""SIM_RATE_HZ: the fastest lockstep measured (37x real time at 100 Hz against 17x at 400)."""
FEEDBACK_RATE_HZ = 10.0
"""SERVO_OUTPUT_RAW asked for at this rate of SITL time."""
EKF_READY_TEXT = "using GPS"
"""In the STATUSTEXT "EKF3 IMU0 is using GPS": the EKF takes our position."""
READY_WAIT_S = 600.0
"""Longest wall-clock wait for the firmware's start (EKF and arming), generous for a loaded machine."""


class FirmwareError(RuntimeError):
    """The firmware or its physics failed (one line; the firmware's printout is in its scratch dir)."""


class FirmwareSession:
    """One ardurover on the mission's plant, with the gateway's link to it (module docstring)."""

    def __init__(self, mission: Mission, scratch_dir: Path, *,
                 on_frame: Callable[[FrameRecord], None] | None = None,
                 on_message: Callable[[str, float, dict[str, Any]], None] | None = None,
                 on_event: Callable[[str, str, str], None] | None = None,
                 speedup: float = DEFAULT_SPEEDUP, rate_hz: int | None = DEFAULT_RATE_HZ,
                 private_network: bool = True, parameter_files: tuple[Path, ...] = (BLUE_LADY_PARM,),
                 manual: bool = True, system_id: int = 255) -> None:
        self.mission = mission
        self.scratch_dir = Path(scratch_dir)
        self._on_message = on_message
        self._on_event = on_event or (lambda level, name, message: None)
        self.ekf_ready_s: float | None = None
        self.released_at_s: float | None = None
        self.manual = manual
        self.outputs = ServoOutputs.from_parameters(read_parameter_files(parameter_files),
                                                    rudder_limit_deg=mission.sim.actuators.rudder_limit_deg)
        frame = mission.frame
        self.physics = LockstepPhysics(lambda: build_plant(mission), self.outputs, on_frame=on_frame,
                                       position_for_sitl=lambda n, e: ardupilot_position_m(frame, n, e),
                                       held=True)
        binary = firmware_path()
        if private_network and enter_private_network():
            self.instance, self.server = 0, PhysicsServer(self.physics, port=instance_ports(0)[1])
        else:
            self.server, self.instance = bind_free_instance(self.physics)
        home = (frame.origin_lat_deg, frame.origin_lon_deg, 0.0, 0.0)
        self.sitl = SitlProcess(SitlConfig(binary, defaults=parameter_files, home=home,
                                           instance=self.instance, speedup=speedup, rate_hz=rate_hz),
                                self.scratch_dir)
        self.link = MavlinkActuatorLink(
            f"tcp:127.0.0.1:{self.sitl.mavlink_port}", self.outputs.calibration, self._message,
            self._on_event, clock=self.sitl_time_s, vehicle="ardupilot-rover",
            feedback_rate_hz=FEEDBACK_RATE_HZ, request_mode=manual, request_arm=manual,
            system_id=system_id)
        # the firmware's own navigation: the link listens (feedback, heartbeats) and never commands,
        # so neither AUTO nor the arming it does not ask for is an alarm
        self.link.expect_control = manual

    # -- clocks ------------------------------------------------------------------------------------
    def sitl_time_s(self) -> float:
        """The firmware's clock (s since it started): the link's clock."""
        return self.physics.timestamp_s

    def route_time_s(self, sitl_s: float) -> float:
        """A time on SITL's clock as the route's (s since the plant's release)."""
        return sitl_s - self.physics.held_s

    def event(self, level: str, name: str, message: str) -> None:
        """An event of the session (for the run's log, through ``on_event``)."""
        self._on_event(level, name, message)

    # -- start and stop ----------------------------------------------------------------------------
    def start(self) -> FirmwareSession:
        """The physics server, ardurover (from this thread: it dies with it), the link."""
        self.server.start()
        self.sitl.start()
        self.link.start()
        return self

    def __enter__(self) -> FirmwareSession:
        try:
            return self.start()
        except BaseException:
            self.close()
            raise

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """The link's stop while the plant still answers (its stop is confirmed on SITL's clock),
        then ardurover, then the physics server."""
        try:  # without a firmware SITL's clock stands still: the link's stop cannot be confirmed
            self.link.stop(timeout_s=6.0 if self.sitl.running() else 0.5)
        finally:
            self.sitl.stop()
            self.server.stop()

    def _message(self, direction: str, t_s: float, fields: dict[str, Any]) -> None:
        """Every MAVLink message: the EKF's readiness from STATUSTEXT, then the caller's callback."""
        if (direction == "in" and self.ekf_ready_s is None and fields.get("mavpackettype") == "STATUSTEXT"
                and EKF_READY_TEXT in str(fields.get("text", ""))):
            self.ekf_ready_s = t_s
            self._on_event("info", "sitl.ekf_ready",
                           f"firmware: {fields.get('text')} at {t_s:.1f} s of SITL time")
        if self._on_message is not None:
            self._on_message(direction, t_s, fields)

    def check_alive(self) -> None:
        """FirmwareError if ardurover ended or the physics server failed."""
        if self.server.error is not None:
            raise FirmwareError(f"the physics server failed: {self.server.error!r}")
        if not self.sitl.running():
            raise FirmwareError(f"ardurover ended with status {self.sitl.process.returncode} "
                                f"(its printout: {self.sitl.output_path})")

    def wait_for(self, condition: Callable[[], bool], what: str, bound_s: float = READY_WAIT_S) -> None:
        """Poll condition (wall clock, every 20 ms) while the firmware lives; FirmwareError after bound_s."""
        deadline = time.monotonic() + bound_s
        while not condition():
            self.check_alive()
            if time.monotonic() > deadline:
                raise FirmwareError(f"no {what} within {bound_s:g} s of wall time "
                                    f"({self.sitl_time_s():.0f} s of SITL time)")
            time.sleep(0.02)

    def ready(self) -> bool:
        """EKF using our position; when the gateway steers, armed in MANUAL too (the firmware's own
        navigation arms with its mission, hil.run.sitl_auto)."""
        if self.ekf_ready_s is None:
            return False
        health = self.link.health()
        return not self.manual or (bool(health.armed) and health.mode == "MANUAL")

    def wait_ready(self) -> None:
        """Wait for the firmware's start, then release the plant (module docstring)."""
        self.wait_for(self.ready, "EKF, arming and MANUAL from the firmware")
        self.physics.release()
        self.wait_for(lambda: not self.physics.held, "the plant's release")
        self.released_at_s = self.physics.held_s
        self._on_event("info", "sitl.released",
                       f"firmware ready (SITL instance {self.instance}, EKF at {self.ekf_ready_s:.1f} s,"
                       f" armed); the plant sails from {self.released_at_s:.1f} s of SITL time (the "
                       "route's t = 0)")
