"""Benchmark (not a test): the lockstep log writer, both sides of its pipe, per tick.

    .venv/bin/python tests/bench/bench_log_writer.py [--trees TREE ...] [--seconds 300] [--repeats 5]
    .venv/bin/python tests/bench/bench_log_writer.py --callgrind [--trees TREE ...] [--seconds 60]

First sails tests/bench/bench_lockstep.py's long mission (LQG, paper's estimator) for --seconds
in lockstep with a log writer that only keeps each tick's records (this tree's code), so every
tree is fed the same records. Then each tree's own ``hil.log.logprocess.LogProcess`` (a fresh
interpreter per tree) is fed them as hil/run/lockstep.py does, one ``write_records`` a tick:

- default: interleaved runs (the trees' order alternating), medians of --repeats: the hand-off in
  the caller (µs a tick, wall, waits on a full pipe included, and its CPU time), and the child's
  CPU a tick (resource.getrusage of children, the CPU of a child fed no tick taken off: its
  start-up, shown apart). Noisy on a loaded machine;
- --callgrind: instructions a tick, counted by valgrind (the same on a loaded machine): the
  caller's whole process and, in a second run, the child's (valgrind put in front of its command),
  each as the difference of a run of 10 s and one of 10 s + --seconds, so start-up, close and the
  captured records' loading drop out. Some minutes per tree.
"""
from __future__ import annotations

import argparse
import json
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

THIS_TREE = str(Path(__file__).resolve().parents[2])

CAPTURE = r"""
import pickle, sys
from pathlib import Path
tree, seconds, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
sys.path[:0] = [tree, tree + "/tests/bench"]
from bench_lockstep import long_mission
from hil.run.lockstep import run_lockstep
ticks, opened = [], {}
class Keep:
    def __init__(self, path, metadata, epoch_ns):
        opened.update(metadata=metadata, epoch_ns=epoch_ns)
    def write_record(self, record):
        ticks.append([record])
    def write_records(self, records):
        ticks.append(list(records))
    def __enter__(self):
        return self
    def __exit__(self, *exc_info):
        pass
run_lockstep(long_mission("lqg", "paper"), Path(out + ".mcap"), duration_s=seconds, log_writer=Keep)
with open(out, "wb") as stream:
    pickle.dump((opened["metadata"], opened["epoch_ns"], ticks), stream)
"""
"""Each tick's records of a run, as its log writer was handed them."""

FEED = r"""
import json, pickle, resource, subprocess, sys, time
tree, captured, ticks_fed, log_path, child_prefix = sys.argv[1:6]
sys.path[:0] = [tree]
if child_prefix:  # e.g. valgrind in front of the child's command
    popen = subprocess.Popen
    subprocess.Popen = lambda args, **kwargs: popen(json.loads(child_prefix) + args, **kwargs)
from hil.log.logprocess import LogProcess
with open(captured, "rb") as stream:
    metadata, epoch_ns, ticks = pickle.load(stream)
ticks = ticks[:int(ticks_fed)]
before = resource.getrusage(resource.RUSAGE_CHILDREN)
wall_s = cpu_s = 0.0
with LogProcess(log_path, metadata, epoch_ns) as log:
    if child_prefix or "--count" in sys.argv:
        for records in ticks:
            log.write_records(records)
    else:
        for records in ticks:
            wall_start, cpu_start = time.perf_counter(), time.thread_time()
            log.write_records(records)
            wall_s += time.perf_counter() - wall_start
            cpu_s += time.thread_time() - cpu_start
after = resource.getrusage(resource.RUSAGE_CHILDREN)
child_s = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
print(json.dumps({"ticks": len(ticks), "wall_s": wall_s, "cpu_s": cpu_s, "child_s": child_s}))
"""
"""One tree's LogProcess fed the first ticks_fed ticks: the hand-off's time and the child's CPU."""


def capture(seconds: float, out: Path) -> int:
    subprocess.run([sys.executable, "-c", CAPTURE, THIS_TREE, str(seconds), str(out)], check=True)
    with open(out, "rb") as stream:
        return len(pickle.load(stream)[2])


def feed(tree: str, captured: Path, ticks: int, log_path: Path, prefix: list[str] | None = None,
         count: bool = False) -> dict:
    command = [sys.executable, "-c", FEED, tree, str(captured), str(ticks), str(log_path),
               json.dumps(prefix) if prefix else ""] + (["--count"] if count else [])
    # from the tree's root: a tree whose log child is started without -P imports from there
    done = subprocess.run(command, capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(done.stdout.splitlines()[-1])


def print_timed(trees: list[str], captured: Path, ticks: int, repeats: int, tmp: Path) -> None:
    runs: dict[str, list[dict]] = {tree: [] for tree in trees}
    idle: dict[str, list[float]] = {tree: [] for tree in trees}
    for repeat in range(repeats):
        order = trees if repeat % 2 == 0 else trees[::-1]
        for tree in order:
            runs[tree].append(feed(tree, captured, ticks, tmp / "run.mcap"))
            idle[tree].append(feed(tree, captured, 0, tmp / "idle.mcap")["child_s"])
    print(f"{ticks} ticks of the long mission (LQG), medians of {repeats} interleaved runs")
    print("| tree | hand-off µs a tick (wall) | hand-off CPU µs a tick | child CPU µs a tick "
          "| child start-up CPU ms |")
    print("|---|---:|---:|---:|---:|")
    for tree in trees:
        start_s = statistics.median(idle[tree])
        wall = statistics.median(run["wall_s"] for run in runs[tree]) / ticks * 1e6
        cpu = statistics.median(run["cpu_s"] for run in runs[tree]) / ticks * 1e6
        child = statistics.median(run["child_s"] - start_s for run in runs[tree]) / ticks * 1e6
        print(f"| {tree} | {wall:.1f} | {cpu:.1f} | {child:.1f} | {start_s * 1e3:.0f} |")


def instructions(out: Path) -> int:
    """The program total of a callgrind output file."""
    text = subprocess.run(["callgrind_annotate", "--threshold=100", str(out)],
                          capture_output=True, text=True, check=True).stdout
    for line in text.splitlines():
        count, _, rest = line.strip().partition(" ")
        if rest.endswith("PROGRAM TOTALS"):
            return int(count.replace(",", ""))
    raise RuntimeError(f"{out}: no PROGRAM TOTALS")


def counted(tree: str, captured: Path, ticks: int, tmp: Path, side: str) -> int:
    out = tmp / f"callgrind.{side}.{ticks}"
    valgrind = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}"]
    if side == "child":
        feed(tree, captured, ticks, tmp / "run.mcap", prefix=valgrind)
    else:
        subprocess.run(valgrind + [sys.executable, "-c", FEED, tree, str(captured), str(ticks),
                                   str(tmp / "run.mcap"), "", "--count"],
                       capture_output=True, check=True, cwd=tree)
    return instructions(out)


def print_counted(trees: list[str], captured: Path, ticks: int, tmp: Path) -> None:
    short = 100
    print(f"instructions a tick (callgrind), {ticks - short} ticks of the long mission (LQG) "
          f"after {short}")
    print("| tree | caller (hand-off and feeding) | child |")
    print("|---|---:|---:|")
    for tree in trees:
        per_tick = {side: (counted(tree, captured, ticks, tmp, side)
                           - counted(tree, captured, short, tmp, side)) / (ticks - short)
                    for side in ("caller", "child")}
        print(f"| {tree} | {per_tick['caller']:,.0f} | {per_tick['child']:,.0f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trees", nargs="+", default=[THIS_TREE])
    parser.add_argument("--seconds", type=float, default=None,
                        help="simulated seconds fed (default 300; 60 with --callgrind)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--callgrind", action="store_true")
    args = parser.parse_args()
    start = time.perf_counter()
    seconds = args.seconds or (60.0 if args.callgrind else 300.0)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        captured = tmp / "ticks.pickle"
        if args.callgrind:
            ticks = capture(seconds + 10.0, captured)
            print_counted(args.trees, captured, ticks, tmp)
        else:
            ticks = capture(seconds, captured)
            print_timed(args.trees, captured, ticks, args.repeats, tmp)
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
