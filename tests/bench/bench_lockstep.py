"""Benchmark (not a test): lockstep speed-up and the gateway step's CPU time.

    .venv/bin/python tests/bench/bench_lockstep.py [--minutes 30]

1. A 30-minute mission (the bundled route sailed on and back, full logging to MCAP) in lockstep:
   simulated seconds per wall second (issue 2 target >= 300).
2. The gateway step alone, fed the recorded inputs of that log: CPU time per step
   (time.thread_time_ns, median and p99; target median <= 0.5 ms), for each controller/estimator.
3. The same lockstep run (LQG, paper's estimator) with every record thrown away instead of logged:
   what the closed loop alone (plant, sensors, decoding, step) reaches, the ceiling any log writer
   leaves below it.
Before and after: the machine's own speed, as the time of a fixed pure-Python loop. This VM's
speed drifts by up to 1.6x over minutes with nothing else running; the figures are only comparable
between runs at the same loop time.
Prints markdown tables.

    .venv/bin/python tests/bench/bench_lockstep.py --trees OLD_TREE NEW_TREE [--minutes 30] [--repeats 5]
        [--pythons OLD_PYTHON NEW_PYTHON]

Two source trees against each other instead (e.g. /work/baseline and this one): each repeat sails
the long mission with full logging (LQG, then PDPI, paper's estimator) in a fresh interpreter with
each tree's own code, the trees' order alternating from one repeat to the next, so the machine's
drift falls on both; the median and the best speed-up of each tree, and the median of the
per-repeat ratios new/old. --pythons: the interpreter each side is sailed with (default: this
one); the same tree twice with two interpreters measures what the interpreter's build is worth.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hil.base.samples import ActuatorState
from hil.config.mission import load_mission
from hil.core.guidance import Route
from hil.core.step import Gateway
from hil.replay.gateway import load_recorded
from hil.run.intake import Intake
from hil.run.lockstep import run_lockstep

# The bundled route and back along a parallel line: about 1 460 m, 30 minutes at 0.8 m/s.
LONG_ROUTE = ((0.0, 0.0), (400.0, 0.0), (600.0, 120.0), (700.0, 400.0), (500.0, 500.0), (200.0, 450.0))


def long_mission(controller: str, estimator: str):
    mission = load_mission().with_controller(controller)
    route = Route(waypoints_m=LONG_ROUTE, acceptance_radii_m=(30.0,) * len(LONG_ROUTE),
                  leg_speeds_m_s=(0.8,) * (len(LONG_ROUTE) - 1))
    return dataclasses.replace(mission, route=route, estimator=estimator, max_duration_s=1e9)


def step_cpu_times_ns(log_path: Path, mission) -> list[int]:
    """CPU time of each Gateway.step over the recorded inputs (decoding excluded)."""
    recorded = load_recorded(log_path)
    gateway, intake = Gateway(mission), Intake()
    inputs, i, times = recorded.inputs, 0, []
    for tick_ns in recorded.tick_ns:
        samples = []
        while i < len(inputs) and inputs[i][0] <= tick_ns:
            log_time_ns, _, topic, message = inputs[i]
            i += 1
            t_s = (log_time_ns - recorded.epoch_ns) / 1e9
            if topic == "/actuators/state":
                samples.append(ActuatorState(t_s, message["rudder_deg"], message["propeller"]))
            else:
                sample, _ = intake.receive(topic.split("/")[1], t_s, message["sentence"].encode())
                if sample is not None:
                    samples.append(sample)
        start = time.thread_time_ns()
        gateway.step((tick_ns - recorded.epoch_ns) / 1e9, samples)
        times.append(time.thread_time_ns() - start)
    return times


def python_loop_s() -> float:
    """Wall time of a fixed pure-Python loop (2 million multiply-adds), best of three (s)."""
    best = math.inf
    for _ in range(3):
        start, total = time.perf_counter(), 0
        for i in range(2_000_000):
            total += i * i
        best = min(best, time.perf_counter() - start)
    return best


class DiscardRecords:
    """A log writer that keeps nothing (run_lockstep's LogWriter interface): bench part 3 only."""

    def __init__(self, path: Path, metadata: dict, epoch_ns: int) -> None:
        pass

    def __enter__(self) -> DiscardRecords:
        return self

    def __exit__(self, *exc_info: object) -> None:
        pass

    def write_record(self, record) -> None:
        pass

    def write_records(self, records) -> None:
        pass


SAIL = r"""
import json, sys
from pathlib import Path
tree, controller, seconds, log_path = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
sys.path[:0] = [tree, tree + "/tests/bench"]
from bench_lockstep import long_mission
from hil.run.lockstep import run_lockstep
result = run_lockstep(long_mission(controller, "paper"), Path(log_path), duration_s=seconds)
print(json.dumps(result.run_seconds / result.wall_seconds))
"""
"""One lockstep run with a tree's own code: its speed-up (simulated s / wall s, full logging)."""


def sail_tree(tree: str, controller: str, duration_s: float, log_path: Path,
              python: str = sys.executable) -> float:
    # in the tree: a tree whose log child is started without -P imports from the working directory
    done = subprocess.run([python, "-c", SAIL, tree, controller, str(duration_s),
                           str(log_path)], capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(done.stdout.splitlines()[-1])


def compare_trees(old: str, new: str, duration_s: float, repeats: int,
                  pythons: tuple[str, str] = (sys.executable, sys.executable)) -> None:
    """Interleaved runs of two trees, medians and the ratio new/old (see the module docstring);
    pythons: the interpreter each tree is sailed with (its log writer child runs on the same), so
    that one tree given twice with two interpreters compares the interpreters."""
    loop_before_s = python_loop_s()
    sides = {"old": (old, pythons[0]), "new": (new, pythons[1])}
    speedups = {(side, c): [] for side in sides for c in ("lqg", "pdpi")}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(repeats):
            for side in (("old", "new") if repeat % 2 == 0 else ("new", "old")):
                tree, python = sides[side]
                for controller in ("lqg", "pdpi"):
                    speedups[side, controller].append(sail_tree(
                        tree, controller, duration_s, Path(tmp, "run.mcap"), python))
    print(f"{duration_s:.0f} s simulated with full logging, {repeats} interleaved repeats")
    print("| side | tree | interpreter | controller | speed-up median | best | all |")
    print("|---|---|---|---|---:|---:|---|")
    for (side, controller), runs in speedups.items():
        tree, python = sides[side]
        print(f"| {side} | {tree} | {python} | {controller} | {statistics.median(runs):.0f} | "
              f"{max(runs):.0f} | {', '.join(f'{x:.0f}' for x in runs)} |")
    for controller in ("lqg", "pdpi"):
        ratios = [b / a for a, b in zip(speedups["old", controller], speedups["new", controller])]
        print(f"\n{controller}: new/old per repeat, median {statistics.median(ratios):.2f} "
              f"({', '.join(f'{x:.2f}' for x in ratios)})")
    print(f"\nMachine speed (python_loop_s, lower is faster): {loop_before_s:.3f} s before, "
          f"{python_loop_s():.3f} s after")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--repeats", type=int, default=3,
                        help="lockstep runs per configuration (the filterpy one runs once); the "
                             "median and the best are shown, the order interleaved")
    parser.add_argument("--trees", nargs=2, metavar=("OLD", "NEW"),
                        help="compare two source trees instead, interleaved (module docstring)")
    parser.add_argument("--pythons", nargs=2, metavar=("OLD_PYTHON", "NEW_PYTHON"),
                        default=(sys.executable, sys.executable),
                        help="with --trees: the interpreter of each (default: this one for both); "
                             "the same tree twice with two interpreters compares the interpreters")
    args = parser.parse_args()
    duration_s = args.minutes * 60.0
    if args.trees:
        compare_trees(*args.trees, duration_s, args.repeats, tuple(args.pythons))
        return
    loop_before_s = python_loop_s()
    configurations = (("lqg", "paper"), ("pdpi", "paper"), ("lqg", "filterpy"))
    speedups = {configuration: [] for configuration in configurations}
    alone_speedups = []
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for controller, estimator in configurations:
                if estimator == "filterpy" and repeat > 0:
                    continue
                mission = long_mission(controller, estimator)
                log = Path(tmp, f"{controller}-{estimator}.mcap")
                result = run_lockstep(mission, log, duration_s=duration_s)
                speedups[controller, estimator].append(result.run_seconds / result.wall_seconds)
                if repeat == 0:
                    cpu = sorted(step_cpu_times_ns(log, mission))
                    rows.append((controller, estimator, result.run_seconds, log.stat().st_size / 1e6,
                                 statistics.median(cpu) / 1e6, cpu[int(0.99 * (len(cpu) - 1))] / 1e6))
            alone = run_lockstep(long_mission("lqg", "paper"), Path(tmp, "unused.mcap"),
                                 duration_s=duration_s, log_writer=DiscardRecords)
            alone_speedups.append(alone.run_seconds / alone.wall_seconds)
    print("| controller | estimator | simulated s | runs | speed-up median (sim s / wall s) "
          "| best | log MB | step CPU median ms | step CPU p99 ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for c, e, sim_s, mb, median_ms, p99_ms in rows:
        runs = speedups[c, e]
        print(f"| {c} | {e} | {sim_s:.0f} | {len(runs)} | {statistics.median(runs):.0f} | "
              f"{max(runs):.0f} | {mb:.1f} | {median_ms:.3f} | {p99_ms:.3f} |")
    print()
    print("| lqg, paper: records | runs | speed-up median | best |")
    print("|---|---|---|---|")
    logged = speedups["lqg", "paper"]
    print(f"| logged (full logging, above) | {len(logged)} | {statistics.median(logged):.0f} | "
          f"{max(logged):.0f} |")
    print(f"| thrown away (the closed loop alone) | {len(alone_speedups)} | "
          f"{statistics.median(alone_speedups):.0f} | {max(alone_speedups):.0f} |")
    print(f"\nMachine speed (python_loop_s, lower is faster): {loop_before_s:.3f} s before, "
          f"{python_loop_s():.3f} s after")


if __name__ == "__main__":
    main()
