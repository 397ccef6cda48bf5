"""Benchmark helper (not a test): the step alone, on recorded inputs, in two trees.

    .venv/bin/python tests/bench/step_replay.py OLD_TREE NEW_TREE [--controller lqg|pdpi]
                                                [--seconds 900] [--callgrind]

Sails OLD_TREE's lockstep of tests/bench/bench_lockstep.py's long mission (paper's estimator) for
--seconds and records what each ``Gateway.step`` was given (the tick's time and samples). Then each
tree's own ``Gateway`` (a fresh interpreter per tree) is fed those same inputs, open loop, and a
SHA-256 of every command, record (topic, time as float.hex, message repr), guidance and mode it
returned is printed: equal digests mean the step is bit-identical on that run, in seconds rather
than compare_trees.py's minutes (which remains the check of the whole run). --callgrind also counts
each tree's instructions a step (valgrind's callgrind, the inclusive count of a C function every
step is called through; the garbage collector off, so that allocations elsewhere do not move it).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CAPTURE = r"""
import pickle, sys, tempfile
from pathlib import Path
tree, controller, seconds, out = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
sys.path[:0] = [tree, tree + "/tests/bench"]
from bench_lockstep import long_mission
import hil.run.lockstep as lockstep
import hil.core.step as step
calls, original = [], step.Gateway.step
def capture(self, t_s, samples):
    samples = list(samples)
    calls.append((t_s, samples))
    return original(self, t_s, samples)
step.Gateway.step = capture
mission = long_mission(controller, "paper")
with tempfile.TemporaryDirectory() as tmp:
    lockstep.run_lockstep(mission, Path(tmp, "run.mcap"), duration_s=seconds)
with open(out, "wb") as file:
    pickle.dump((mission, calls), file)
"""
"""Records the inputs of every step of OLD_TREE's run (the mission is pickled with them)."""

REPLAY = r"""
import gc, hashlib, pickle, sys
tree, path, mode = sys.argv[1], sys.argv[2], sys.argv[3]
sys.path[:0] = [tree]
from hil.core.step import Gateway
with open(path, "rb") as file:
    mission, calls = pickle.load(file)
gc.freeze()
gateway = Gateway(mission)
if mode == "count":  # every step through filter_next: callgrind's inclusive count of it
    gc.disable()
    for t_s, samples in calls:
        next(filter(lambda _: gateway.step(t_s, samples) or True, (0,)))
    print(len(calls))
    sys.exit(0)
digest = hashlib.sha256()
for t_s, samples in calls:
    r = gateway.step(t_s, samples)
    g = r.guidance
    digest.update(repr((
        (r.command.rudder_cmd_deg.hex(), r.command.propeller_cmd.hex()),
        [(record.topic, record.t_s.hex(), repr(record.message)) for record in r.records],
        None if g is None else (g.leg, g.legs_total, g.psi_k_deg, g.cross_track_m, g.speed_set_m_s,
                                g.distance_to_waypoint_m, g.switched, g.finished),
        r.finished, str(r.mode))).encode())
print(digest.hexdigest())
"""
"""Feeds the recorded inputs to TREE's Gateway: prints the digest of its outputs, or (count) only
runs them for callgrind."""


def digest_of(tree: str, inputs: str) -> str:
    return subprocess.run([sys.executable, "-c", REPLAY, tree, inputs, "digest"], capture_output=True,
                          text=True, check=True).stdout.strip()


def instructions_a_step(tree: str, inputs: str, tmp: str) -> float:
    out = str(Path(tmp, "callgrind.out"))
    done = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable,
                           "-c", REPLAY, tree, inputs, "count"], capture_output=True, text=True,
                          check=True, env={**os.environ, "PYTHONHASHSEED": "0"})
    steps = int(done.stdout.split()[-1])
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", out],
                          capture_output=True, text=True, check=True).stdout
    counts = [int(line.split()[0].replace(",", "")) for line in text.splitlines()
              if ":filter_next [" in line]
    return max(counts) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old_tree")
    parser.add_argument("new_tree")
    parser.add_argument("--controller", default="lqg", choices=("lqg", "pdpi"))
    parser.add_argument("--seconds", type=float, default=900.0)
    parser.add_argument("--callgrind", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        inputs = str(Path(tmp, "inputs.pickle"))
        subprocess.run([sys.executable, "-c", CAPTURE, args.old_tree, args.controller,
                        str(args.seconds), inputs], check=True)
        digests = {tree: digest_of(tree, inputs) for tree in (args.old_tree, args.new_tree)}
        for tree, digest in digests.items():
            count = (f", {instructions_a_step(tree, inputs, tmp):,.0f} instructions a step"
                     if args.callgrind else "")
            print(f"{tree}: {digest}{count}")
    same = len(set(digests.values())) == 1
    print(f"{args.controller}, {args.seconds:.0f} s of steps: {'identical' if same else 'DIFFERENT'}")
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
