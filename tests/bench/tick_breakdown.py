"""Benchmark (not a test): where a lockstep tick's time goes, by group of functions.

    .venv/bin/python tests/bench/tick_breakdown.py [--tree TREE] [--seconds 600] [--repeats 5]
    .venv/bin/python tests/bench/tick_breakdown.py --profile [--tree TREE] [--seconds 600]
    .venv/bin/python tests/bench/tick_breakdown.py --callgrind [--tree TREE] [--seconds 60]

Sails tests/bench/bench_lockstep.py's long mission (LQG, paper's estimator) in lockstep with full
logging, TREE's code (default: this tree), and splits the main process's time of a tick into
groups:

- plant: ``BlueLadyPlant.advance`` and ``truth`` (sim/plant.py, sim/blue_lady.py, ...);
- sensors: ``DgpsSim.poll``, ``GyroSim.poll`` (sim/sensors.py: sampling, noise, building sentences);
- decode: ``NmeaDecoder.decode`` (drivers/nmea.py, pynmeagps);
- intake: ``Intake.receive`` and ``after_tick`` without the decoding (raw records, counts);
- step: ``Gateway.step`` (hil/core: gates, filter, guidance, control, its records);
- log hand-off: the log writer's ``write_records`` in this process (batching, pickling, the pipe);
- loop: the rest of hil/run/lockstep.py and tick.py (arrivals, /sim/truth, /loop records).

Default mode: each group's functions wrapped in a perf_counter timer (its cost per call is
printed, not taken off), the best of --repeats runs per group; µs a tick and the share of the
run's wall time, and the log writer child's CPU time (resource.getrusage of children) for the same
run. --profile: cProfile's own time per group instead (builtins charged to their callers), µs a
tick under the profiler (which inflates call-heavy code: shares, not wall figures). --callgrind:
instructions a tick by group, counted by valgrind's callgrind (the same on a loaded machine as on
an idle one): each group's functions are called through a C function of their own (operator.call,
Context.run, ...) whose inclusive count callgrind reports, and two runs (10 s, and 10 s + --seconds)
are subtracted so that start-up and the first ticks drop out. The log writer child is not counted
(it runs natively beside); about three minutes for --seconds 60 on the idle machine.
"""
from __future__ import annotations

import argparse
import json
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GROUPS = ("plant", "sensors", "decode", "intake", "step", "log hand-off", "loop")

RUN_IMPORTS = r"""
sys.path[:0] = [tree, tree + "/tests/bench"]
from bench_lockstep import long_mission
import hil.run.lockstep as lockstep
import hil.log.logprocess as logprocess
import hil.run.intake as intake
import drivers.nmea as nmea
import sim.plant as plant
import sim.sensors as sensors
import hil.core.step as step
HOOKED = [(plant.BlueLadyPlant, "advance", "plant"), (plant.BlueLadyPlant, "truth", "plant"),
          (sensors.DgpsSim, "poll", "sensors"), (sensors.GyroSim, "poll", "sensors"),
          (nmea.NmeaDecoder, "decode", "decode"), (intake.Intake, "receive", "intake"),
          (intake.Intake, "after_tick", "intake"), (step.Gateway, "step", "step"),
          (logprocess.LogProcess, "write_records", "log hand-off")]
"""
"""The lines both runs below start with: the long mission, the modules whose methods are timed
or counted, and those methods with their groups."""

WRAPPED = r"""
import json, resource, sys, time
from pathlib import Path
tree, seconds, repeats, log_dir = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
""" + RUN_IMPORTS + r"""totals = {}
stack = []
def wrap(owner, name, group):
    original = getattr(owner, name)
    def timed(*args, **kwargs):
        start = time.perf_counter()
        stack.append(0.0)
        try:
            return original(*args, **kwargs)
        finally:
            elapsed = time.perf_counter() - start
            inner = stack.pop()
            totals[group] = totals.get(group, 0.0) + elapsed - inner
            if stack:
                stack[-1] += elapsed
    setattr(owner, name, timed)
for hooked in HOOKED:
    wrap(*hooked)
# the timer's own cost per call, taken off each group by its number of calls
calls = {}
def counting(group):
    def count(*args, **kwargs):
        calls[group] = calls.get(group, 0) + 1
    return count
def overhead_s():
    probe = {}
    def nothing():
        return None
    def timed():
        start = time.perf_counter()
        stack.append(0.0)
        try:
            return nothing()
        finally:
            elapsed = time.perf_counter() - start
            inner = stack.pop()
            probe["x"] = probe.get("x", 0.0) + elapsed - inner
    start = time.perf_counter()
    for _ in range(100000):
        timed()
    with_timer = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(100000):
        nothing()
    return (with_timer - (time.perf_counter() - start)) / 100000
mission = long_mission("lqg", "paper")
lockstep.run_lockstep(mission, Path(log_dir, "warm.mcap"), duration_s=20)
runs = []
for _ in range(repeats):
    totals.clear()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = lockstep.run_lockstep(mission, Path(log_dir, "run.mcap"), duration_s=seconds)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    child_s = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
    runs.append({"wall_s": result.wall_seconds, "ticks": result.ticks, "child_cpu_s": child_s,
                 "groups": dict(totals)})
print(json.dumps({"runs": runs, "timer_overhead_s": overhead_s()}))
"""

PROFILED = r"""
import cProfile, sys
from pathlib import Path
tree, seconds, out, log_dir = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
sys.path[:0] = [tree, tree + "/tests/bench"]
from bench_lockstep import long_mission
from hil.run.lockstep import run_lockstep
mission = long_mission("lqg", "paper")
run_lockstep(mission, Path(log_dir, "warm.mcap"), duration_s=20)
profile = cProfile.Profile()
profile.enable()
result = run_lockstep(mission, Path(log_dir, "run.mcap"), duration_s=seconds)
profile.disable()
profile.dump_stats(out)
print(result.ticks)
"""


COUNTED = r"""
import contextvars, itertools, operator, sys
from pathlib import Path
tree, seconds, log_path = sys.argv[1], float(sys.argv[2]), sys.argv[3]
""" + RUN_IMPORTS + r"""context = contextvars.copy_context()
TRAMPOLINES = {
    "plant": lambda f, a, k: operator.call(f, *a, **k),
    "sensors": lambda f, a, k: context.run(f, *a, **k),
    "decode": lambda f, a, k: sys.call_tracing(f, a),
    "intake": lambda f, a, k: next(itertools.starmap(f, (a,))),
    "step": lambda f, a, k: through_filter(f, a, k),
    "log hand-off": lambda f, a, k: next(iter(lambda: f(*a, **k), object())),
}
def through_filter(f, a, k):
    result = []
    next(filter(lambda _: result.append(f(*a, **k)) or True, (0,)))
    return result[0]
def through(owner, name, group):
    original, trampoline = getattr(owner, name), TRAMPOLINES[group]
    setattr(owner, name, lambda *a, **k: trampoline(original, a, k))
for hooked in HOOKED:
    through(*hooked)
lockstep.run_lockstep(long_mission("lqg", "paper"), Path(log_path), duration_s=seconds)
"""
SYMBOLS = {"plant": "_operator_call", "sensors": "context_run", "decode": "sys_call_tracing",
           "intake": "starmap_next", "step": "filter_next", "log hand-off": "calliter_iternext"}


def callgrind_counts(tree: str, seconds: float, tmp: str) -> tuple[int, dict[str, int]]:
    """(all instructions, inclusive instructions by group) of a run of seconds under callgrind."""
    out = str(Path(tmp, f"callgrind.{seconds:.0f}"))
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable,
                    "-c", COUNTED, tree, str(seconds), str(Path(tmp, "run.mcap"))],
                   capture_output=True, check=True, cwd=tree)
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", out],
                          capture_output=True, text=True, check=True).stdout
    total, groups = 0, dict.fromkeys(SYMBOLS, 0)
    for line in text.splitlines():
        count, _, rest = line.strip().partition(" ")
        if rest.endswith("PROGRAM TOTALS"):
            total = int(count.replace(",", ""))
        for group, symbol in SYMBOLS.items():
            if f":{symbol} [" in rest:   # the function itself, not its inlined parts
                groups[group] = max(groups[group], int(count.replace(",", "")))
    return total, groups


def print_counted(tree: str, seconds: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        short_total, short = callgrind_counts(tree, 10.0, tmp)
        long_total, long = callgrind_counts(tree, 10.0 + seconds, tmp)
    ticks = round(seconds * 10)
    per_tick = {group: (long[group] - short[group]) / ticks for group in SYMBOLS}
    per_tick["intake"] -= per_tick["decode"]   # the decoder runs inside Intake.receive
    total = (long_total - short_total) / ticks
    print(f"tree {tree}: instructions a tick (callgrind), {seconds:.0f} s simulated after 10 s, "
          "the main process")
    print("| group | instructions a tick | share |")
    print("|---|---:|---:|")
    for group, count in per_tick.items():
        print(f"| {group} | {count:,.0f} | {count / total:.0%} |")
    rest = total - sum(per_tick.values())
    print(f"| loop and the rest | {rest:,.0f} | {rest / total:.0%} |")
    print(f"| **a tick** | {total:,.0f} | |")


def group_of(filename: str, function: str) -> str | None:
    """The group a profiled function belongs to (None: a builtin, charged to its callers)."""
    if filename == "~":
        return None
    path = filename.replace("\\", "/")
    if "/sim/sensors.py" in path:
        return "sensors"
    if "/sim/" in path:
        return "plant"
    if "/drivers/nmea.py" in path or "pynmeagps" in path:
        return "decode"
    if "/hil/run/intake.py" in path or "/hil/config/devices.py" in path:
        return "intake"
    if "/hil/core/" in path or "/hil/base/" in path:
        return "step"
    if "/hil/log/" in path or "pickle" in path or "subprocess" in path:
        return "log hand-off"
    return "loop"


def profiled_groups(stats_path: str) -> dict[str, float]:
    """Own time per group (s); a builtin's own time goes to its callers in proportion."""
    stats = pstats.Stats(stats_path).stats
    totals = dict.fromkeys(GROUPS, 0.0)
    for (filename, _line, function), (_cc, _nc, own_s, _cum, callers) in stats.items():
        group = group_of(filename, function)
        if group is not None:
            totals[group] += own_s
            continue
        caller_s = sum(entry[2] for entry in callers.values()) or 1.0
        for (caller_file, _l, caller_function), entry in callers.items():
            share = own_s * entry[2] / caller_s
            totals[group_of(caller_file, caller_function) or "loop"] += share
    return totals


def print_wrapped(tree: str, seconds: float, repeats: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        done = subprocess.run([sys.executable, "-c", WRAPPED, tree, str(seconds), str(repeats), tmp],
                              capture_output=True, text=True, check=True, cwd=tree)
    measured = json.loads(done.stdout.splitlines()[-1])
    runs, overhead_s = measured["runs"], measured["timer_overhead_s"]
    ticks = runs[0]["ticks"]
    best = {group: min(run["groups"].get(group, 0.0) for run in runs) for group in GROUPS[:-1]}
    wall_s = min(run["wall_s"] for run in runs)
    print(f"tree {tree}: {seconds:.0f} s simulated, {ticks} ticks, best of {len(runs)} runs; "
          f"timer cost {overhead_s * 1e6:.2f} µs a call (not taken off)")
    print("| group | µs a tick | share of the wall time |")
    print("|---|---:|---:|")
    for group, group_s in best.items():
        print(f"| {group} | {group_s / ticks * 1e6:.1f} | {group_s / wall_s:.0%} |")
    rest_s = wall_s - sum(best.values())
    print(f"| loop and the rest | {rest_s / ticks * 1e6:.1f} | {rest_s / wall_s:.0%} |")
    print(f"| **a tick, wall (with the timers)** | {wall_s / ticks * 1e6:.1f} | "
          f"{seconds / wall_s:.0f}x |")
    child_s = min(run["child_cpu_s"] for run in runs)
    print(f"| log writer child, CPU | {child_s / ticks * 1e6:.1f} | |")


def print_profiled(tree: str, seconds: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp, "profile.out"))
        done = subprocess.run([sys.executable, "-c", PROFILED, tree, str(seconds), out, tmp],
                              capture_output=True, text=True, check=True, cwd=tree)
        ticks = int(done.stdout.splitlines()[-1])
        totals = profiled_groups(out)
    total_s = sum(totals.values())
    print(f"tree {tree}: cProfile own time, {seconds:.0f} s simulated, {ticks} ticks")
    print("| group | µs a tick (profiled) | share |")
    print("|---|---:|---:|")
    for group, group_s in totals.items():
        print(f"| {group} | {group_s / ticks * 1e6:.1f} | {group_s / total_s:.0%} |")
    print(f"| all | {total_s / ticks * 1e6:.1f} | |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", default=str(Path(__file__).resolve().parents[2]))
    parser.add_argument("--seconds", type=float, default=None,
                        help="simulated seconds (default 600; 60 with --callgrind)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--callgrind", action="store_true")
    args = parser.parse_args()
    start = time.perf_counter()
    if args.seconds is None:
        args.seconds = 60.0 if args.callgrind else 600.0
    if args.callgrind:
        print_counted(args.tree, args.seconds)
    elif args.profile:
        print_profiled(args.tree, args.seconds)
    else:
        print_wrapped(args.tree, args.seconds, args.repeats)
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
