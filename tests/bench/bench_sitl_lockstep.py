"""The whole chain with the firmware in the loop (`hil sim --autopilot ardupilot`, issue 23 part 4):
simulated seconds over wall seconds for the bundled route with LQG at a few SIM_RATE_HZ and
``--speedup`` settings; not in the suite.

    ARDUPILOT_SITL=/path/to/ardurover python tests/bench/bench_sitl_lockstep.py
        [--rates 100,200,400] [--speedups 1000] [--repeat 1] [--duration S] [--json OUT.json]

Each setting is one fresh process (its own network namespace where permitted) running
hil.run.sitl_lockstep.run_sitl_lockstep on the bundled mission: the firmware's start (EKF, arming;
the plant held) and then the route to its last waypoint (or ``--duration`` s of it). Printed per
setting (median over ``--repeat``): the route's simulated seconds, the wall seconds of the start
and of the route, route s / route wall s (the lockstep's pace), and the whole run's sim s (start
included, SITL's clock) over its wall s. ``--speedup 1000`` means "as fast as the two processes
go". The figures depend on the machine's load; docs/ardupilot.md gives the ones measured here.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def one_run(rate_hz: int, speedup: float, duration_s: float | None, out: Path) -> None:
    """In this process: one run of the bundled route; its figures as JSON at out."""
    from hil.config.mission import load_mission
    from hil.run.sitl_lockstep import run_sitl_lockstep

    mission = load_mission(None)
    ticks: list[float] = []   # wall time of the first and the latest tick

    def tick(_t_s: float) -> None:
        ticks[len(ticks) > 0:] = [time.perf_counter()]

    start = time.perf_counter()
    result = run_sitl_lockstep(mission, out.with_suffix(".mcap"), duration_s, progress=tick,
                               speedup=speedup, rate_hz=rate_hz)
    total_s = time.perf_counter() - start
    start_wall_s, route_wall_s = ticks[0] - start, ticks[-1] - ticks[0]
    out.write_text(json.dumps({
        "rate_hz": rate_hz, "speedup": speedup, "route_s": result.run_seconds,
        "finished": result.finished, "start_wall_s": start_wall_s, "route_wall_s": route_wall_s,
        "route_pace": result.run_seconds / route_wall_s, "wall_s": total_s}))


def run_setting(rate_hz: int, speedup: float, duration_s: float | None, workdir: Path) -> dict:
    out = workdir / f"run-{rate_hz}-{speedup:g}.json"
    command = [sys.executable, __file__, "--one", str(rate_hz), f"{speedup:g}", str(out)]
    if duration_s is not None:
        command += ["--duration", str(duration_s)]
    done = subprocess.run(command, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True,
                          text=True, timeout=3600)
    if done.returncode != 0:
        raise RuntimeError(f"run failed at {rate_hz} Hz, speedup {speedup}:\n{done.stderr[-2000:]}")
    return json.loads(out.read_text())


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", default="100,200,400")
    parser.add_argument("--speedups", default="1000")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--duration", type=float, help="sail only S s of the route")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--one", nargs=3, metavar=("RATE", "SPEEDUP", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        one_run(int(args.one[0]), float(args.one[1]), args.duration, Path(args.one[2]))
        return 0
    rows = []
    print("| SIM_RATE_HZ | --speedup | route s | start wall s | route wall s | route s / wall s |")
    print("|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory(prefix="bench-sitl-lockstep-") as workdir:
        for rate_hz in (int(r) for r in args.rates.split(",")):
            for speedup in (float(s) for s in args.speedups.split(",")):
                runs = [run_setting(rate_hz, speedup, args.duration, Path(workdir))
                        for _ in range(args.repeat)]
                row = {key: statistics.median(run[key] for run in runs)
                       for key in ("route_s", "start_wall_s", "route_wall_s", "route_pace", "wall_s")}
                row.update(rate_hz=rate_hz, speedup=speedup, finished=all(r["finished"] for r in runs))
                rows.append(row)
                print(f"| {rate_hz} | {speedup:g} | {row['route_s']:.0f} | {row['start_wall_s']:.1f} | "
                      f"{row['route_wall_s']:.1f} | {row['route_pace']:.1f} |", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
