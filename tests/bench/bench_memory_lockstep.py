"""Where a run's memory goes, per hour of run time: the step and an in-process MCAP log under
tracemalloc, in lockstep (so an hour takes a minute or two).

The real-time run (`hil run`) writes its log in its own process (McapLog behind AsyncLogWriter),
so the step, the intake and the writer's growth per hour of log are what this measures: the log is
written by McapLog in this process (the lockstep's default writer, a child process, is replaced).
Snapshots every --every simulated seconds; the growth rate is the slope of the traced memory after
the first simulated minute, and the allocation sites that grew most between the first and last
snapshot are listed. Run it against another tree (PYTHONPATH=/work/main) to compare versions.

    PYTHONPATH=. .venv/bin/python tests/bench/bench_memory_lockstep.py --duration 3600
"""
from __future__ import annotations

import argparse
import inspect
import json
import sys
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np

import hil.run.lockstep as lockstep
from hil.config.mission import load_mission
from hil.log.mcaplog import McapLog

sys.path.insert(0, str(Path(__file__).parent))
from bench_long_run import long_mission, top_growth  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="simulated seconds")
    parser.add_argument("--every", type=float, default=300.0, help="snapshot period (sim s)")
    args = parser.parse_args()
    workdir = Path(tempfile.mkdtemp(prefix="bench-mem-"))
    mission = load_mission(long_mission(args.duration, workdir))
    tracemalloc.start(1)
    samples, snapshots = [], {}

    def progress(t_s: float) -> None:
        if t_s >= (len(samples) - 1) * args.every + (60.0 if samples else 0.0):
            samples.append((t_s, tracemalloc.get_traced_memory()[0] / 2**20))
            if len(samples) >= 2:   # the first after a minute, and the newest: still running
                snapshots["first" if len(samples) == 2 else "last"] = tracemalloc.take_snapshot()

    if "log_writer" in inspect.signature(lockstep.run_lockstep).parameters:
        result = lockstep.run_lockstep(mission, workdir / "m.mcap", args.duration, progress,
                                       log_writer=McapLog)
    else:  # an older tree: the writer is chosen by name inside the module
        lockstep.LogProcess = McapLog
        result = lockstep.run_lockstep(mission, workdir / "m.mcap", args.duration, progress)
    t, mb = np.array([s for s in samples if s[0] >= 60.0]).T
    print(json.dumps({"tree": str(Path(lockstep.__file__).parents[2]), "sim_s": result.run_seconds,
                      "traced_first_mb": samples[0][1], "traced_last_mb": samples[-1][1],
                      "traced_growth_mb_per_h": float(np.polyfit(t / 3600.0, mb, 1)[0]),
                      "log_mb": (workdir / "m.mcap").stat().st_size / 2**20,
                      "top_growth": top_growth(snapshots["first"], snapshots["last"], 8)},
                     indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
