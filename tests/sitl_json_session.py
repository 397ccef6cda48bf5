"""ArduPilot Rover SITL sailing the Blue Lady plant over the JSON backend (for tests/test_sitl_json.py
and tests/bench/bench_sitl_json.py).

    ARDUPILOT_SITL=/path/to/ardurover python tests/sitl_json_session.py step OUT.json
        [--speedup S] [--rate HZ]
    ARDUPILOT_SITL=/path/to/ardurover python tests/sitl_json_session.py pace OUT.json
        [--speedup S] [--rate HZ] [--sitl-seconds T]
    ARDUPILOT_SITL=/path/to/ardurover python tests/sitl_json_session.py orphan SCRATCH_DIR

The process first moves into a network namespace of its own (sim.sitl.firmware
enter_private_network; on the host with a free instance number where that is not permitted, or
with ``--host-network``), then
runs the physics server (sim.sitl.server), ardurover (sim.sitl.firmware, blue-lady.parm) and a
pymavlink client on serial0, all in that namespace. The plant starts 300 m north and 400 m east of
SITL's home, its position told to SITL through sim.sitl.protocol.ardupilot_position_m (so that the
firmware's latitude and longitude are LocalFrame's).

``step``: waits until the EKF uses the JSON position ("EKF3 IMU0 is using GPS"), arms in MANUAL,
holds RC overrides (resent at 20 Hz of wall time, well inside RC_OVERRIDE_TIME) of throttle
``THROTTLE_US`` with the steering at trim for ``APPROACH_S`` of SITL time, then steering
``STEER_US`` for ``STEP_S``. Writes OUT.json: the frames the plant received (sampled), the
GLOBAL_POSITION_INT reports with the plant's truth when each arrived, the physics counters and the
SITL-over-wall time of the whole run. Every wait is on a condition with a generous bound.

``pace`` (for the benchmark): SITL time over wall time from the first frame on, and the wall time
the physics spent in its answers.

``orphan``: starts ardurover (no physics needed: it waits for its MAVLink client), prints its pid
and waits to be killed; the test kills this process with SIGKILL and checks that no process is
left in SCRATCH_DIR.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from hil.base.frames import LocalFrame  # noqa: E402
from sim.plant import BlueLadyPlant, PlantState  # noqa: E402
from sim.sitl.firmware import SitlConfig, SitlProcess, enter_private_network, firmware_path, free_instance  # noqa: E402
from sim.sitl.outputs import BLUE_LADY_PARM, ServoOutputs, read_parameter_files  # noqa: E402
from sim.sitl.physics import FrameRecord, LockstepPhysics  # noqa: E402
from sim.sitl.protocol import ardupilot_position_m, instance_ports  # noqa: E402
from sim.sitl.server import PhysicsServer, bind_free_instance  # noqa: E402

HOME = (53.5960, 19.5630, 0.0, 0.0)          # silm-lake's origin
START_NORTH_M, START_EAST_M = 300.0, 400.0   # away from home: LocalFrame and SITL's scaling
                                             # differ by 0.9 m here
THROTTLE_US, STEER_US = 1685, 1900            # ~33 % ahead (f(0.5) = 230.8 of 700); 79 % to starboard
APPROACH_S, STEP_S = 20.0, 40.0               # SITL (= plant) seconds
EKF_WAIT_S, ARM_WAIT_S, PHASE_WAIT_S = 900.0, 300.0, 900.0   # wall-clock bounds, generous
MANUAL, MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_SET_MESSAGE_INTERVAL = 0, 400, 511
GLOBAL_POSITION_INT, SERVO_OUTPUT_RAW = 33, 36
RECORD_EVERY = 10                             # frames between kept records


class Recorder:
    """Every RECORD_EVERY-th frame the plant stepped (called on the physics thread)."""

    def __init__(self) -> None:
        self.frames: list[dict] = []
        self._count = 0

    def __call__(self, record: FrameRecord) -> None:
        self._count += 1
        if self._count % RECORD_EVERY == 0:
            truth = record.truth
            self.frames.append({"t": record.timestamp_s, "rudder_cmd": record.rudder_cmd_deg,
                                "propeller_cmd": record.propeller_cmd, "rudder": truth.rudder_deg,
                                "psi": truth.psi_deg, "north": truth.north_m, "east": truth.east_m,
                                "u": truth.u_m_s})


def wait_for(predicate, what: str, bound_s: float, sitl: SitlProcess, server: PhysicsServer | None = None):
    """Poll predicate until it returns a truthy value; RuntimeError after bound_s or if SITL ends."""
    deadline = time.monotonic() + bound_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if not sitl.running():
            raise RuntimeError(f"SITL ended while waiting for {what}:\n{sitl.output()[-2000:]}")
        if server is not None and server.error is not None:
            raise RuntimeError(f"physics server failed while waiting for {what}") from server.error
        time.sleep(0.05)
    raise RuntimeError(f"no {what} within {bound_s} s of wall time")


class Client(threading.Thread):
    """pymavlink on SITL's serial0: keeps the last heartbeat, STATUSTEXTs, GLOBAL_POSITION_INT with
    the plant's truth at arrival; resends the RC override at 20 Hz while ``rc`` is set."""

    def __init__(self, port: int, physics: LockstepPhysics) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, retries=600)
        self.physics = physics
        self.statustext: list[str] = []
        self.positions: list[dict] = []
        self.armed = False
        self.mode = None
        self.rc: tuple[int, int] | None = None
        self.running = True

    def run(self) -> None:
        next_rc = 0.0
        while self.running:
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            now = time.monotonic()
            if self.rc is not None and now >= next_rc:
                steer, throttle = self.rc
                self.conn.mav.rc_channels_override_send(1, 1, steer, 65535, throttle, *[65535] * 5)
                next_rc = now + 0.05
            if msg is not None:
                self._take(msg)

    def _take(self, msg) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1:
            self.armed, self.mode = bool(msg.base_mode & 128), msg.custom_mode
        elif kind == "STATUSTEXT":
            self.statustext.append(msg.text)
        elif kind == "GLOBAL_POSITION_INT" and msg.lat != 0:
            latest = self.physics.latest
            if latest is not None:
                truth = latest.truth
                self.positions.append({"t": latest.timestamp_s, "lat": msg.lat / 1e7, "lon": msg.lon / 1e7,
                                       "hdg": msg.hdg / 100.0, "vx": msg.vx / 100.0, "vy": msg.vy / 100.0,
                                       "north": truth.north_m, "east": truth.east_m, "psi": truth.psi_deg})

    def command(self, command: int, *params: float) -> None:
        values = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, command, 0, *values)


HOST_NETWORK = "--host-network" in sys.argv
"""Skip the namespace (the fallback where it is not permitted): a free instance number instead."""


def session_instance() -> int:
    """0 in a network namespace of our own, else the first SITL instance whose ports are free."""
    return 0 if not HOST_NETWORK and enter_private_network() else free_instance()


def start_session(scratch: Path, speedup: float, rate_hz: int | None):
    """Namespace (or a free instance on the host), physics server, ardurover:
    (physics, server, sitl, instance)."""
    binary = firmware_path()
    parameters = read_parameter_files([BLUE_LADY_PARM])
    frame = LocalFrame(HOME[0], HOME[1])
    physics = LockstepPhysics(lambda: BlueLadyPlant(initial=PlantState(north_m=START_NORTH_M,
                                                                       east_m=START_EAST_M)),
                              ServoOutputs.from_parameters(parameters),
                              position_for_sitl=lambda north_m, east_m: ardupilot_position_m(
                                  frame, north_m, east_m))
    if not HOST_NETWORK and enter_private_network():
        instance, server = 0, PhysicsServer(physics, port=instance_ports(0)[1])
    else:
        server, instance = bind_free_instance(physics)
    config = SitlConfig(binary, defaults=(BLUE_LADY_PARM,), home=HOME, instance=instance,
                        speedup=speedup, rate_hz=rate_hz)
    sitl = SitlProcess(config, scratch)
    server.start()
    sitl.start()
    return physics, server, sitl, instance


def arm_in_manual(client: Client, sitl: SitlProcess, server: PhysicsServer) -> None:
    """MANUAL and armed, asked again every second until the heartbeat says so."""
    def armed() -> bool:
        if not client.armed:
            client.conn.mav.set_mode_send(1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MANUAL)
            client.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            time.sleep(1.0)
        return client.armed and client.mode == MANUAL
    wait_for(armed, "arming in MANUAL", ARM_WAIT_S, sitl, server)


def sail_for(physics: LockstepPhysics, seconds: float, sitl: SitlProcess, server: PhysicsServer) -> None:
    """Wait until SITL (= plant) time has advanced by ``seconds``."""
    end = physics.timestamp_s + seconds
    wait_for(lambda: physics.timestamp_s >= end, f"{seconds} s of SITL time", PHASE_WAIT_S, sitl, server)


def run_step(out: Path, speedup: float, rate_hz: int | None) -> int:
    """The rudder step of the module docstring; writes OUT.json."""
    recorder = Recorder()
    physics, server, sitl, instance = start_session(out.parent / f"{out.stem}-sitl", speedup, rate_hz)
    physics.on_frame = recorder
    client = None
    try:
        client = Client(sitl.mavlink_port, physics)
        client.start()
        for message in (GLOBAL_POSITION_INT, SERVO_OUTPUT_RAW):
            client.command(MAV_CMD_SET_MESSAGE_INTERVAL, message, 100_000)   # 10 Hz of SITL time
        wall_start, sitl_start = time.monotonic(), physics.timestamp_s
        wait_for(lambda: any("using GPS" in text for text in client.statustext), "EKF using GPS",
                 EKF_WAIT_S, sitl, server)
        ekf_s = physics.timestamp_s
        for message in (GLOBAL_POSITION_INT, SERVO_OUTPUT_RAW):     # asked again: the first may come early
            client.command(MAV_CMD_SET_MESSAGE_INTERVAL, message, 100_000)
        arm_in_manual(client, sitl, server)
        client.rc = (1500, THROTTLE_US)
        sail_for(physics, APPROACH_S, sitl, server)
        step_at_s = physics.timestamp_s
        client.rc = (STEER_US, THROTTLE_US)
        sail_for(physics, STEP_S, sitl, server)
        wall_s, sitl_s = time.monotonic() - wall_start, physics.timestamp_s - sitl_start
        result = {"instance": instance, "speedup_asked": speedup, "rate_hz": rate_hz,
                  "ekf_using_gps_s": ekf_s, "step_at_s": step_at_s, "steer_us": STEER_US,
                  "throttle_us": THROTTLE_US, "sitl_s": sitl_s, "wall_s": wall_s,
                  "frames": physics.frames, "resends": physics.resends, "restarts": physics.restarts,
                  "skipped_frames": physics.skipped_frames, "stale_resends": server.stale_resends,
                  "bad_packets": server.bad_packets, "statustext": client.statustext[-40:],
                  "records": recorder.frames, "positions": client.positions}
        out.write_text(json.dumps(result))
        return 0
    finally:
        if client is not None:          # before SITL goes: pymavlink would retry a closed socket
            client.running = False
            client.join(5.0)
            client.conn.close()
        sitl.stop()
        server.stop()


def run_pace(out: Path, speedup: float, rate_hz: int | None, sitl_seconds: float) -> int:
    """SITL time over wall time once the frames flow: from the first frame until ``sitl_seconds`` of
    SITL time (disarmed, EKF starting: the firmware's full loop runs), and the wall time the
    physics spent answering (perf_counter around each answer). Writes OUT.json."""
    physics, server, sitl, instance = start_session(out.parent / f"{out.stem}-sitl", speedup, rate_hz)
    answer, spent = physics.answer, [0.0]

    def timed_answer(packet):
        start = time.perf_counter()
        try:
            return answer(packet)
        finally:
            spent[0] += time.perf_counter() - start
    physics.answer = timed_answer
    client = None
    try:
        client = Client(sitl.mavlink_port, physics)
        client.start()
        wait_for(lambda: physics.frames > 0, "the first frame", EKF_WAIT_S, sitl, server)
        wall_start, sitl_start, frames_start = time.monotonic(), physics.timestamp_s, physics.frames
        spent[0] = 0.0
        sail_for(physics, sitl_seconds, sitl, server)
        wall_s, sitl_s = time.monotonic() - wall_start, physics.timestamp_s - sitl_start
        frames = physics.frames - frames_start
        out.write_text(json.dumps({"instance": instance, "speedup_asked": speedup, "rate_hz": rate_hz,
                                   "sitl_s": sitl_s, "wall_s": wall_s, "frames": frames,
                                   "physics_s": spent[0], "resends": physics.resends,
                                   "stale_resends": server.stale_resends}))
        return 0
    finally:
        if client is not None:
            client.running = False
            client.join(5.0)
            client.conn.close()
        sitl.stop()
        server.stop()


def run_orphan(scratch: Path) -> int:
    """Start ardurover, print its pid, wait to be killed (SIGKILL by the test)."""
    instance = session_instance()
    config = SitlConfig(firmware_path(), defaults=(BLUE_LADY_PARM,), home=HOME, instance=instance)
    sitl = SitlProcess(config, scratch).start()
    print(sitl.pid, flush=True)
    while sitl.running():
        time.sleep(0.5)
    return 1


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("step", "pace", "orphan"))
    parser.add_argument("path", type=Path)
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--rate", type=int, default=400, help="SIM_RATE_HZ")
    parser.add_argument("--sitl-seconds", type=float, default=60.0, help="pace: SITL time to run")
    parser.add_argument("--host-network", action="store_true",
                        help="no namespace: a free instance number on the host's network")
    args = parser.parse_args(argv)
    if args.what == "orphan":
        return run_orphan(args.path)
    if args.what == "pace":
        return run_pace(args.path, args.speedup, args.rate, args.sitl_seconds)
    return run_step(args.path, args.speedup, args.rate)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
