"""Benchmark of the actuator link's timers against the stand-in Rover on loopback: how soon each
alarm comes and how long the shutdown takes, against issue 11's bounds. The tests
(tests/test_rover_link.py) check that each happens and never early; how late is a figure of the
machine's load, so it is measured here, not asserted there.

    .venv/bin/python tests/bench/bench_link_timers.py              # 5 repeats of each
    .venv/bin/python tests/bench/bench_link_timers.py --repeats 20

Prints one line per figure (median, worst, the bound) and exits 1 when a worst exceeds its bound.

- disarm alarm: vehicle disarmed -> ``actuators.disarmed``; bound 2 s (1 Hz heartbeats)
- link lost: the last vehicle heartbeat -> ``mavlink.link_lost``; bound link_timeout 1.5 s + 0.3 s
- feedback stale: the board stops streaming -> ``actuators.feedback_stale``; bound 0.4 s + 0.3 s
- shutdown: ``link.stop()`` from call to return; bound 2.5 s (confirm <= 1 s, release, linger, joins)
- noise burst: the oldest the feedback gets while 300 datagrams of noise are read and for a second
  after; bound feedback_timeout 0.5 s (no ``actuators.feedback_stale``)
"""
from __future__ import annotations

import argparse
import math
import os
import socket
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: support
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the tree: drivers, sim

from drivers.calibration import ActuatorCalibration, PwmChannel  # noqa: E402
from drivers.mavlink_link import MavlinkActuatorLink  # noqa: E402
from sim.standins.vehicle import StandinVehicle  # noqa: E402
from support import LinkRecorder, free_port, wait_until  # noqa: E402

ROVER_CAL = ActuatorCalibration(rudder=PwmChannel(1, dead_zone_us=30),
                                throttle=PwmChannel(3, dead_zone_us=30))
BOUNDS_S = {"disarm alarm": 2.0, "link lost": 1.5 + 0.3, "feedback stale": 0.4 + 0.3,
            "shutdown": 1.0 + 0.5 + 1.0, "noise burst": 0.5}


def pair(transport: str = "udp", **link_kwargs):
    """A started stand-in Rover (feedback at (-7 deg, 250)) and a started link to it; their sinks."""
    kind = socket.SOCK_DGRAM if transport == "udp" else socket.SOCK_STREAM
    port = free_port(kind)
    vehicle_url, link_url = ((f"udpin:127.0.0.1:{port}", f"udpout:127.0.0.1:{port}")
                             if transport == "udp" else
                             (f"tcpin:127.0.0.1:{port}", f"tcp:127.0.0.1:{port}"))
    vehicle_side, link_side = LinkRecorder((0.0, 0.0)), LinkRecorder((0.0, 0.0))
    vehicle = StandinVehicle(vehicle_url, ROVER_CAL, vehicle_side.on_command, lambda: (-7.0, 250.0),
                             on_event=vehicle_side.on_event, armed=True).start()
    link = MavlinkActuatorLink(link_url, ROVER_CAL, link_side.on_message, link_side.on_event,
                               **link_kwargs).start()
    return vehicle, link, vehicle_side, link_side


def disarm_alarm_s() -> float:
    vehicle, link, _, link_side = pair()
    try:
        wait_until(lambda: link.link_up, "link up")
        vehicle.disarm()
        disarmed_s = time.monotonic()
        wait_until(lambda: link_side.first("actuators.disarmed") is not None, "the disarm alarm")
        return link_side.first("actuators.disarmed") - disarmed_s
    finally:
        link.stop()
        vehicle.stop()


def link_lost_s() -> float:
    vehicle, link, _, link_side = pair("tcp", link_timeout_s=1.5)
    try:
        wait_until(lambda: link.link_up, "link up")
        vehicle.stop()
        wait_until(lambda: link_side.first("mavlink.link_lost") is not None, "link lost")
        last = max(t for t, _ in link_side.of_type("in", "HEARTBEAT"))
        return link_side.first("mavlink.link_lost") - last
    finally:
        link.stop()


def feedback_stale_s() -> float:
    vehicle, link, _, link_side = pair(feedback_timeout_s=0.4)
    try:
        wait_until(lambda: link.health().feedback_rate_hz >= 5.0, "feedback")
        vehicle.feedback_period_s = None
        stopped_s = time.monotonic()
        wait_until(lambda: link_side.first("actuators.feedback_stale") is not None, "stale alarm")
        return link_side.first("actuators.feedback_stale") - stopped_s
    finally:
        link.stop()
        vehicle.stop()


def shutdown_s() -> float:
    vehicle, link, vehicle_side, _ = pair()
    try:
        link.send_command(-20.0, 500.0)
        wait_until(lambda: vehicle_side.last_command()[1] > 450.0, "the command")
        started_s = time.monotonic()
        link.stop()
        return time.monotonic() - started_s
    finally:
        vehicle.stop()


def noise_burst_s() -> float:
    port = free_port(socket.SOCK_DGRAM)
    link_side = LinkRecorder((0.0, 0.0))
    link = MavlinkActuatorLink(f"udpin:127.0.0.1:{port}", ROVER_CAL, link_side.on_message,
                               link_side.on_event, feedback_timeout_s=0.5).start()
    vehicle = StandinVehicle(f"udpout:127.0.0.1:{port}", ROVER_CAL, lambda *a: None,
                             lambda: (-7.0, 250.0), armed=True).start()
    worst, done = [0.0], threading.Event()

    def watch() -> None:
        while not done.is_set():
            age = link.health().feedback_age_s
            worst[0] = max(worst[0], age if age is not None else math.inf)
            done.wait(0.005)
    try:
        wait_until(lambda: link.health().feedback_rate_hz >= 5.0, "feedback at 10 Hz")
        watcher = threading.Thread(target=watch)
        watcher.start()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as noise:
            for _ in range(300):
                noise.sendto(os.urandom(1024), ("127.0.0.1", port))
        time.sleep(1.0)   # a benchmark's fixed window: the figure is what the watcher saw in it
        done.set()
        watcher.join()
        return worst[0]
    finally:
        link.stop()
        vehicle.stop()


FIGURES = {"disarm alarm": disarm_alarm_s, "link lost": link_lost_s,
           "feedback stale": feedback_stale_s, "shutdown": shutdown_s, "noise burst": noise_burst_s}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs of each figure (default 5)")
    args = parser.parse_args(argv)
    over = 0
    for name, measure in FIGURES.items():
        values = [measure() for _ in range(args.repeats)]
        worst, bound = max(values), BOUNDS_S[name]
        over += worst > bound
        print(f"{name:15s} median {statistics.median(values):6.3f} s  worst {worst:6.3f} s  "
              f"bound {bound:.1f} s  {'OVER' if worst > bound else 'ok'}")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
