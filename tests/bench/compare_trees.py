"""Benchmark helper (not a test): do two source trees sail the same lockstep run, message for message?

    .venv/bin/python tests/bench/compare_trees.py OLD_TREE NEW_TREE [lqg|pdpi] [OLD_PYTHON NEW_PYTHON]

For changes made for speed that must not change a bit (OLD_TREE e.g. a `git worktree` of main).
Each tree's own code sails a 300 s lockstep of tests/bench/bench_lockstep.py's long mission with
full logging, twice: plain, and with wind, current, gusts, waves and a DGPS and a gyro outage. Every
message of every topic is compared (the /loop topic's wall-clock exec_s excepted), and the run's
summary. Exit status 0 when both runs are identical in both trees. OLD_PYTHON, NEW_PYTHON: the
interpreter of each tree (default: this one for both), to check that another interpreter's build
sails the same bits.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

SAIL = r"""
import dataclasses, json, sys
from pathlib import Path
tree, controller, variant, log_path = sys.argv[1:5]
sys.path[:0] = [tree, tree + "/tests/bench"]
from bench_lockstep import long_mission
from hil.run.lockstep import run_lockstep
from mcap.reader import make_reader
mission = long_mission(controller, "paper")
if variant == "weather":
    sim = mission.sim
    environment = dataclasses.replace(
        sim.environment, wind_speed_m_s=4.0, wind_from_deg=30.0, current_speed_m_s=0.05,
        current_to_deg=200.0, gust_sigma_m_s=1.0, wave_yaw_sigma_nm=20.0, wave_sway_sigma_n=10.0)
    mission = dataclasses.replace(mission, sim=dataclasses.replace(
        sim, environment=environment, dgps=dataclasses.replace(sim.dgps, outages=((100.0, 112.0),)),
        gyro=dataclasses.replace(sim.gyro, outages=((150.0, 152.0),))))
result = run_lockstep(mission, Path(log_path), duration_s=300)
messages = []
with open(log_path, "rb") as log:
    for _, channel, message in make_reader(log).iter_messages():
        data = message.data
        if channel.topic == "/loop":  # exec_s is the wall clock's
            fields = json.loads(data)
            fields.pop("exec_s", None)
            data = json.dumps(fields).encode()
        messages.append((channel.topic, message.log_time, data.hex()))
print(json.dumps({"summary": [result.ticks, result.finished, result.legs_completed, result.rejected,
                              result.sentences, result.plausibility], "messages": messages}))
"""
"""The run, with the tree's own code (a fresh interpreter per tree): its summary and messages."""


def sail(tree: str, controller: str, variant: str, directory: Path,
         python: str = sys.executable) -> dict:
    done = subprocess.run([python, "-c", SAIL, tree, controller, variant,
                           str(directory / f"{variant}.mcap")],
                          capture_output=True, text=True, cwd=directory)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise SystemExit(f"{tree}: the run failed ({last})")
    return json.loads(done.stdout.splitlines()[-1])


def first_difference(old: dict, new: dict) -> str | None:
    """Where the two runs part, or None when they are the same."""
    if old["summary"] != new["summary"]:
        return f"summary: {old['summary']} against {new['summary']}"
    for index, (a, b) in enumerate(zip(old["messages"], new["messages"])):
        if a != b:
            return (f"message {index}: {a[0]} at {a[1]} {bytes.fromhex(a[2])[:160]!r} against "
                    f"{b[0]} at {b[1]} {bytes.fromhex(b[2])[:160]!r}")
    if len(old["messages"]) != len(new["messages"]):
        return f"{len(old['messages'])} messages against {len(new['messages'])}"
    return None


def main() -> int:
    old_tree, new_tree = sys.argv[1], sys.argv[2]
    controller = sys.argv[3] if len(sys.argv) > 3 else "lqg"
    old_python, new_python = sys.argv[4:6] if len(sys.argv) > 5 else (sys.executable,) * 2
    same = True
    with tempfile.TemporaryDirectory() as tmp:
        for variant in ("plain", "weather"):
            old = sail(old_tree, controller, variant, Path(tmp), old_python)
            new = sail(new_tree, controller, variant, Path(tmp), new_python)
            difference = first_difference(old, new)
            print(f"{variant}: {len(old['messages'])} / {len(new['messages'])} messages, identical: "
                  f"{difference is None}" + (f"\n  first difference: {difference}" if difference else ""))
            same &= difference is None
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
