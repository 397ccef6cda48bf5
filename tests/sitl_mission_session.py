"""ArduPilot Rover SITL sailing a route in AUTO on the Blue Lady plant (for tests/test_sitl_mission.py
and tests/bench/sitl_tune.py).

    ARDUPILOT_SITL=/path/to/ardurover python tests/sitl_mission_session.py auto OUT.json
        [--route short|square|bundled] [--parm EXTRA.parm ...] [--speedup S] [--rate HZ]

The process moves into a network namespace of its own where permitted (else a free SITL instance
on the host), serves the plant (sim.sitl) to ardurover started with blue-lady.parm (and any
``--parm`` after it), and talks to it with pymavlink on serial0: waits for the EKF ("using GPS"),
then drivers.mavlink_mission: WP_RADIUS/WP_SPEED, the route's upload, arming, AUTO, and sails until
"Mission Complete" (or a generous bound). Writes OUT.json: the mission's items and parameters, the
board's parameter echoes, the progress (waypoints reached, MISSION_ITEM_REACHED seqs, "Mission
Complete"), the plant's truth (10 Hz of SITL time) with the commands it received and the leg the
board was sailing, the board's telemetry (GLOBAL_POSITION_INT, ATTITUDE, SERVO_OUTPUT_RAW) with the
plant's truth at its arrival, and the physics counters.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from drivers.mavlink_mission import (  # noqa: E402
    AUTO_MODE,
    MissionLink,
    MissionProgress,
    route_mission,
)
from hil.base.frames import LocalFrame  # noqa: E402
from hil.core.guidance import Route  # noqa: E402
from sim.plant import BlueLadyPlant, PlantState  # noqa: E402
from sim.sitl.firmware import SitlConfig, SitlProcess, enter_private_network, firmware_path, free_instance  # noqa: E402
from sim.sitl.outputs import BLUE_LADY_PARM, ServoOutputs, read_parameter_files  # noqa: E402
from sim.sitl.physics import FrameRecord, LockstepPhysics  # noqa: E402
from sim.sitl.protocol import ardupilot_position_m, instance_ports  # noqa: E402
from sim.sitl.server import PhysicsServer  # noqa: E402

HOME = (53.5960, 19.5630, 0.0, 0.0)          # silm-lake's origin = the frame's origin = SITL's home
FRAME = LocalFrame(HOME[0], HOME[1])
EKF_WAIT_S, SAIL_WAIT_S = 900.0, 3600.0       # wall-clock bounds, generous
MAV_CMD_SET_MESSAGE_INTERVAL = 511
STREAMS = {"GLOBAL_POSITION_INT": 33, "ATTITUDE": 30, "SERVO_OUTPUT_RAW": 36, "MISSION_CURRENT": 42,
           "NAV_CONTROLLER_OUTPUT": 62}
STREAM_INTERVAL_US = 100_000                   # 10 Hz of SITL time
TRUTH_EVERY_S = 0.1

ROUTES = {
    # two legs, a 18 deg turn, speeds that differ (DO_CHANGE_SPEED): the suite's quick check
    "short": (Route(((0.0, 0.0), (120.0, 0.0), (240.0, 40.0)), (10.0, 10.0, 10.0), (0.5, 0.8)),
              PlantState(north_m=-10.0)),
    # a square, 90 deg corners to starboard, 300 m sides: the tuning's track-keeping figure
    "square": (Route(((0.0, 0.0), (300.0, 0.0), (300.0, 300.0), (0.0, 300.0), (0.0, 0.0)),
                     (10.0,) * 5, (0.5,) * 4), PlantState(north_m=-10.0)),
    # the bundled route (silm-3leg): turns of 31 and 39 deg at 0.8 m/s, circles of 30 m
    "bundled": (Route(((0.0, 0.0), (400.0, 0.0), (600.0, 120.0), (700.0, 400.0)), (30.0,) * 4,
                      (0.8, 0.8, 0.8)), PlantState(north_m=-20.0)),
}


@dataclass
class Session:
    """Physics server, ardurover and a pymavlink connection to its serial0 (module docstring)."""
    scratch: Path
    initial: PlantState
    speedup: float = 15.0
    rate_hz: int = 400
    parms: tuple[Path, ...] = (BLUE_LADY_PARM,)
    truth: list[dict] = field(default_factory=list)
    leg: int = -1
    _next_truth_s: float = 0.0

    def start(self) -> Session:
        parameters = read_parameter_files(self.parms)
        self.physics = LockstepPhysics(lambda: BlueLadyPlant(initial=self.initial),
                                       ServoOutputs.from_parameters(parameters),
                                       on_frame=self._record,
                                       position_for_sitl=lambda n, e: ardupilot_position_m(FRAME, n, e))
        instance = free_instance(0 if enter_private_network() else 1)
        self.server = PhysicsServer(self.physics, port=instance_ports(instance)[1]).start()
        config = SitlConfig(firmware_path(), defaults=self.parms, home=HOME, instance=instance,
                            speedup=self.speedup, rate_hz=self.rate_hz)
        self.sitl = SitlProcess(config, self.scratch).start()
        self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.sitl.mavlink_port}",
                                               source_system=255, retries=600)
        self.conn.wait_heartbeat(timeout=120)
        return self

    def stop(self) -> None:
        """Everything that was started, ardurover first closed from our side (SIGTERM → SIGKILL)."""
        for name in ("conn", "sitl", "server"):
            part = getattr(self, name, None)
            if part is not None:
                part.close() if name == "conn" else part.stop()

    def _record(self, record: FrameRecord) -> None:
        """The truth every TRUTH_EVERY_S of SITL time, with the commands and the board's leg."""
        if record.timestamp_s < self._next_truth_s:
            return
        self._next_truth_s = record.timestamp_s + TRUTH_EVERY_S
        t = record.truth
        self.truth.append({"t": record.timestamp_s, "north": t.north_m, "east": t.east_m, "psi": t.psi_deg,
                           "u": t.u_m_s, "v": t.v_m_s, "r": t.r_deg_s, "rudder_cmd": record.rudder_cmd_deg,
                           "propeller_cmd": record.propeller_cmd, "leg": self.leg})

    @property
    def sitl_s(self) -> float:
        return self.physics.timestamp_s

    def request_streams(self) -> None:
        for message in STREAMS.values():
            self.conn.mav.command_long_send(1, 1, MAV_CMD_SET_MESSAGE_INTERVAL, 0, message,
                                            STREAM_INTERVAL_US, 0, 0, 0, 0, 0)

    def check(self, what: str) -> None:
        if not self.sitl.running():
            raise RuntimeError(f"SITL ended while {what}:\n{self.sitl.output()[-2000:]}")
        if self.server.error is not None:
            raise RuntimeError(f"physics server failed while {what}") from self.server.error

    def wait_for_ekf(self, link: MissionLink) -> float:
        """Read until the EKF uses the position; SITL seconds at that moment."""
        deadline = time.monotonic() + EKF_WAIT_S
        while not any("using GPS" in text for text in link.statustext):
            if time.monotonic() > deadline:
                raise RuntimeError(f"no 'EKF3 IMU0 is using GPS' within {EKF_WAIT_S} s of wall time")
            self.check("waiting for the EKF")
            link._read(time.monotonic() + 0.5)
        return self.sitl_s


class Telemetry:
    """The board's telemetry messages with the plant's truth at arrival (observe callback)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.messages: list[dict] = []

    def __call__(self, msg) -> None:
        kind = msg.get_type()
        if kind not in STREAMS and kind not in ("MISSION_ITEM_REACHED", "PARAM_VALUE", "MISSION_ACK"):
            return
        latest = self.session.physics.latest
        fields = {key: value for key, value in msg.to_dict().items() if not isinstance(value, bytes)}
        if latest is not None:
            t = latest.truth
            fields["truth"] = {"t": latest.timestamp_s, "north": t.north_m, "east": t.east_m,
                               "psi": t.psi_deg, "u": t.u_m_s, "v": t.v_m_s, "r": t.r_deg_s}
        self.messages.append(fields)


def sail_auto(session: Session, route: Route, parameters: dict[str, float] | None = None,
              max_sitl_s: float | None = None) -> dict:
    """The AUTO mission of the module docstring on a started session: its record. ``max_sitl_s``:
    stop after that much SITL time in AUTO even if the mission is not complete (a boat that cannot
    turn may circle for ever)."""
    telemetry = Telemetry(session)
    mission = route_mission(route, FRAME)
    progress = MissionProgress(mission)

    def observe(msg) -> None:
        telemetry(msg)
        progress.observe(msg)
        session.leg = progress.active_leg if progress.current_seq is not None else -1
    link = MissionLink(session.conn, observe=observe)
    session.request_streams()
    ekf_s = session.wait_for_ekf(link)
    session.request_streams()                     # again: the first requests may come too early
    link.set_parameters({**mission.parameters(), **(parameters or {})})
    link.upload(mission.items)
    link.arm()
    link.set_mode(AUTO_MODE)
    auto_s = session.sitl_s
    deadline = time.monotonic() + SAIL_WAIT_S
    end_s = math.inf if max_sitl_s is None else auto_s + max_sitl_s
    next_note = time.monotonic() + 30.0
    while not progress.complete and time.monotonic() < deadline and session.sitl_s < end_s:
        session.check("sailing the mission")
        link._read(time.monotonic() + 0.5)
        if time.monotonic() > next_note:             # a long run says how far it is
            print(f"SITL {session.sitl_s:.0f} s, leg {progress.active_leg}", file=sys.stderr, flush=True)
            next_note = time.monotonic() + 30.0
    return {"ekf_using_gps_s": ekf_s, "auto_at_s": auto_s, "complete_at_s": session.sitl_s,
            "complete": progress.complete, "completed_text": progress.completed_text,
            "waypoints_reached": progress.waypoints_reached,
            "items": [[i.seq, i.frame, i.command, *[None if math.isnan(p) else p for p in i.params],
                       i.x, i.y, i.z] for i in mission.items],
            "waypoint_seqs": list(mission.waypoint_seqs), "parameters": mission.parameters(),
            "route": {"waypoints_m": route.waypoints_m, "acceptance_radii_m": route.acceptance_radii_m,
                      "leg_speeds_m_s": route.leg_speeds_m_s},
            "statustext": link.statustext[-60:], "telemetry": telemetry.messages,
            "truth": session.truth, "frames": session.physics.frames,
            "resends": session.physics.resends, "stale_resends": session.server.stale_resends}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("auto",))
    parser.add_argument("path", type=Path)
    parser.add_argument("--route", choices=sorted(ROUTES), default="short")
    parser.add_argument("--parm", type=Path, action="append", default=[])
    parser.add_argument("--speedup", type=float, default=15.0)
    parser.add_argument("--rate", type=int, default=400, help="SIM_RATE_HZ")
    args = parser.parse_args(argv)
    route, initial = ROUTES[args.route]
    session = Session(args.path.parent / f"{args.path.stem}-sitl", initial, args.speedup, args.rate,
                      (BLUE_LADY_PARM, *args.parm))
    try:
        session.start()
        result = sail_auto(session, route)
    finally:
        session.stop()
    args.path.write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
