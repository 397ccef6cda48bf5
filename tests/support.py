"""Helpers the end-to-end tests share: bounded waits (never fixed sleeps) and free loopback ports."""
from __future__ import annotations

import socket
import time
from collections.abc import Callable


def wait_until(predicate: Callable[[], object], what: str, timeout_s: float = 20.0) -> None:
    """Poll until predicate() is true; fail naming what was awaited after timeout_s (a bound for a
    loaded 2-core machine, not a timing assertion)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.01)


def free_port(kind: int) -> int:
    """A port on 127.0.0.1 that was free a moment ago (kind: socket.SOCK_DGRAM or SOCK_STREAM)."""
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]

# A 60 m leg north at 0.8 m/s, the boat starting 3 m to starboard of it (cross-track +3 m): the
# end-to-end tests' mission (boat, ground station, viewers), short enough to sail in real time.
SHORT_LEG_MISSION = """
[mission]
name = "short-leg"
origin_lat_deg = 53.5960
origin_lon_deg = 19.5630
rate_hz = 10.0
max_duration_s = 120.0

[route]
leg_speeds_m_s = [0.8]

[[route.waypoint]]
north_m = 0.0
east_m = 0.0
acceptance_radius_m = 10.0

[[route.waypoint]]
north_m = 60.0
east_m = 0.0
acceptance_radius_m = 10.0

[sim]
seed = 7

[sim.initial]
north_m = 0.0
east_m = 3.0
psi_deg = 0.0
u_m_s = 0.8
"""
