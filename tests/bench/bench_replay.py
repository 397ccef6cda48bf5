"""Benchmark: gateway-mode replay of a one-hour log, which must run at >= 100x real time
(not part of the test suite).

The hour-long log is made here with the lockstep simulator: a long mission of two laps of a
regular octagon (sides of 250 m, 45° turns, comfortable for the boat's 75 m turning circle; 4 km,
more than the 2.9 km the boat sails in an hour at 0.8 m/s, so the mission runs the full hour).
Then the log is replayed through the gateway step with the recorded configuration (must come out
identical) and with the other controller. Speed = recorded seconds / wall seconds, both of the
replay alone and of load + replay (reading and decoding the MCAP is part of the job).
Prints a markdown table.

Run:  .venv/bin/python tests/bench/bench_replay.py [--hours 1.0] [--keep DIR]
"""
from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

from hil.config.mission import bundled_mission_path, load_mission
from hil.replay.gateway import load_recorded, replay_gateway
from hil.run.lockstep import run_lockstep

REQUIRED_SPEEDUP = 100.0
SIDE_M = 250.0
SIDES = 8
LAPS = 2


def long_mission_text(duration_s: float) -> str:
    """The bundled mission's header and [sim] with an octagon route run LAPS times."""
    radius_m = SIDE_M / (2.0 * math.sin(math.pi / SIDES))
    points = []
    for k in range(SIDES * LAPS + 1):
        angle = 2.0 * math.pi * k / SIDES
        points.append((radius_m * math.sin(angle), radius_m * (1.0 - math.cos(angle))))
    waypoints = "".join(f"\n[[route.waypoint]]\nnorth_m = {n:.3f}\neast_m = {e:.3f}\n"
                        "acceptance_radius_m = 30.0\n" for n, e in points)
    return (f'[mission]\nname = "octagon-bench"\norigin_lat_deg = 53.5960\norigin_lon_deg = 19.5630\n'
            f'rate_hz = 10.0\ncontroller = "lqg"\nmax_duration_s = {duration_s}\n\n'
            f"[route]\nleg_speeds_m_s = [{', '.join(['0.8'] * (len(points) - 1))}]\n{waypoints}\n"
            '[sim]\nseed = 7\nstart_utc = "2016-06-01T10:00:00+00:00"\n\n'
            "[sim.initial]\nnorth_m = -20.0\neast_m = 0.0\npsi_deg = 0.0\nu_m_s = 0.8\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--keep", help="directory to keep the logs in (default: a temporary one)")
    args = parser.parse_args()
    duration_s = 3600.0 * args.hours
    assert bundled_mission_path().exists()
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(args.keep or scratch)
        out.mkdir(parents=True, exist_ok=True)
        mission_path = out / "octagon-bench.toml"
        mission_path.write_text(long_mission_text(duration_s))
        mission = load_mission(mission_path)
        made = run_lockstep(mission, out / "hour.mcap", duration_s=duration_s)
        size_mb = made.log_path.stat().st_size / 1e6
        rows = []
        for controller in ("lqg", "pdpi"):
            start = time.perf_counter()
            recorded = load_recorded(made.log_path)
            load_s = time.perf_counter() - start
            result = replay_gateway(recorded, out / f"replay-{controller}.mcap",
                                    mission=recorded.mission.with_controller(controller))
            total_s = time.perf_counter() - start
            rows.append((controller, result.ticks, load_s, result.wall_seconds, total_s,
                         made.run_seconds / result.wall_seconds, made.run_seconds / total_s,
                         result.identical, result.max_rudder_difference_deg))
    print(f"log: {made.run_seconds:.0f} s simulated ({made.legs_completed}/{made.legs_total} legs, "
          f"finished: {made.finished}), {size_mb:.1f} MB, made by lockstep in "
          f"{made.wall_seconds:.1f} s wall\n")
    print("| controller | ticks | load s | replay s | load+replay s | speed (replay) | "
          "speed (load+replay) | identical | max rudder diff deg |")
    print("|---|---|---|---|---|---|---|---|---|")
    for controller, ticks, load_s, replay_s, total_s, speed, speed_total, same, diff in rows:
        print(f"| {controller} | {ticks} | {load_s:.2f} | {replay_s:.2f} | {total_s:.2f} | "
              f"{speed:.0f}x | {speed_total:.0f}x | {same} | {diff:.3g} |")
    worst = min(row[6] for row in rows)
    verdict = "meets" if worst >= REQUIRED_SPEEDUP else "MISSES"
    print(f"\nslowest load+replay {worst:.0f}x real time: {verdict} the {REQUIRED_SPEEDUP:.0f}x target")
    if rows[0][7] is not True:
        raise SystemExit("replay with the recorded configuration was not identical")


if __name__ == "__main__":
    main()
