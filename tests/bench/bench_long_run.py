"""A long real-time run with full logging: memory growth, overrun streaks, a complete log.

What `hil run --sim` does (hil.cli.run.cmd_run: the stand-in devices in their own process on ptys
and UDP, the gateway's BoatRun with every record logged through the off-thread MCAP writer), done
in this process so that its memory can be watched while it sails:

- resident memory (VmRSS, /proc/self/status) every --sample seconds; the growth rate is the slope
  of a least-squares line through the samples after the first minute (start-up allocations, the
  interpreter's arenas filling), given in MB per hour;
- with --tracemalloc, Python's own allocations: snapshots after the first minute and at the end,
  and the allocation sites that grew most in between (file:line, KiB, count) — the question
  whether the growth is a leak (something that grows without bound per tick) or the log's index
  (one MCAP chunk index per closed chunk, kept for the summary written at close);
- from the log afterwards: ticks, overruns and the longest run of consecutive overrun ticks,
  skipped deadlines, dropped records, that the log opens with the indexed reader, that every
  message is in non-decreasing log time (hil.log.order) and that /loop has every tick.

    .venv/bin/python tests/bench/bench_long_run.py --duration 3600 --json out.json
    .venv/bin/python tests/bench/bench_long_run.py --duration 600 --tracemalloc

The machine is shared: note the load next to the figures (the script prints os.getloadavg()).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np

from hil.cli.run import StandinProcess
from hil.config.devices import load_devices
from hil.config.mission import load_mission
from hil.log.mcaplog import read_messages
from hil.run.boat import BoatRun
from hil.run.signals import stop_on_signals

WARM_UP_S = 60.0
RING_RADIUS_M = 500.0
RING_SIDES = 12          # 30 degree turns, legs of 259 m: the boat follows them (silm-3leg's note)


def long_mission(duration_s: float, directory: Path) -> Path:
    """The bundled mission with its route replaced by laps of a 12-sided ring (3.1 km a lap) long
    enough to sail for duration_s at 0.8 m/s, and max_duration_s to match."""
    from hil.config.mission import bundled_mission_path

    text = bundled_mission_path().read_text()
    head, rest = text.split("[route]", 1)
    sim = rest[rest.index("[sim]"):]
    lap_m = 2 * RING_SIDES * RING_RADIUS_M * np.sin(np.pi / RING_SIDES)
    laps = int(np.ceil(duration_s * 0.8 / lap_m)) + 1
    points = [(RING_RADIUS_M * np.sin(a), RING_RADIUS_M * (1 - np.cos(a)))
              for a in 2 * np.pi * np.arange(laps * RING_SIDES + 1) / RING_SIDES]
    route = f"[route]\nleg_speeds_m_s = [{', '.join(['0.8'] * (len(points) - 1))}]\n\n" + "".join(
        f"[[route.waypoint]]\nnorth_m = {n:.3f}\neast_m = {e:.3f}\nacceptance_radius_m = 30.0\n\n"
        for n, e in points)
    head = head.replace("max_duration_s = 1800.0", f"max_duration_s = {duration_s + 600.0:.1f}")
    path = directory / "long-ring.toml"
    path.write_text(head + route + sim)
    return path


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


class Sampler:
    """RSS (and the tracemalloc total) every period_s on a thread; tracemalloc snapshots kept
    at the end of the warm-up and at stop()."""

    def __init__(self, period_s: float, traced: bool) -> None:
        self.period_s, self.traced = period_s, traced
        self.samples: list[tuple[float, float, float]] = []   # (s since start, RSS MB, traced MB)
        self.warm_snapshot = self.end_snapshot = None
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="memory-sampler", daemon=True)

    def start(self) -> Sampler:
        self._thread.start()
        return self

    def _sample(self) -> None:
        t_s = time.monotonic() - self._t0
        traced = tracemalloc.get_traced_memory()[0] / 2**20 if self.traced else float("nan")
        self.samples.append((t_s, rss_mb(), traced))
        if self.traced and self.warm_snapshot is None and t_s >= WARM_UP_S:
            self.warm_snapshot = tracemalloc.take_snapshot()

    def _run(self) -> None:
        self._sample()
        while not self._stop.wait(self.period_s):
            self._sample()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
        self._sample()
        if self.traced:
            self.end_snapshot = tracemalloc.take_snapshot()


def growth_mb_per_h(samples: list[tuple[float, float, float]], column: int) -> float | None:
    rows = [(sample[0], sample[column]) for sample in samples if sample[0] >= WARM_UP_S]
    if len(rows) < 3:
        return None
    t, y = np.array(rows).T
    return float(np.polyfit(t / 3600.0, y, 1)[0])


def top_growth(warm, end, limit: int = 12) -> list[dict]:
    """The allocation sites that grew most between the two snapshots."""
    if warm is None or end is None:
        return []
    keep = [tracemalloc.Filter(False, tracemalloc.__file__), tracemalloc.Filter(False, "<frozen *>")]
    stats = end.filter_traces(keep).compare_to(warm.filter_traces(keep), "lineno")
    return [{"where": f"{s.traceback[0].filename.split('site-packages/')[-1].split('issue-10b/')[-1]}"
                      f":{s.traceback[0].lineno}",
             "grew_kib": s.size_diff / 1024, "count_diff": s.count_diff, "now_kib": s.size / 1024}
            for s in stats[:limit]]


def loop_figures(log_path: Path) -> dict:
    """Ticks, overruns and streaks from /loop; order and completeness of the whole log."""
    from hil.log.order import message_order  # here: bench_memory_lockstep imports this module
                                              # into older trees too
    ticks, overrun = [], []
    for _topic, _t, message in read_messages(log_path, ["/loop"]):
        ticks.append(message["tick"])
        overrun.append(bool(message["overrun"]))
    longest = current = streaks = 0
    for flag in overrun:
        current = current + 1 if flag else 0
        if current == 2:
            streaks += 1
        longest = max(longest, current)
    ticks_a = np.array(ticks)
    steps = np.diff(ticks_a) if ticks_a.size > 1 else np.array([1])
    order = message_order(log_path)
    control = sum(1 for _ in read_messages(log_path, ["/control"]))
    return {"loop_records": len(ticks), "control_records": control, "overruns": int(sum(overrun)),
            "longest_overrun_streak": longest, "streaks_of_2_or_more": streaks,
            "tick_numbers_skipped": int((steps - 1).sum()),
            "non_increasing_tick_numbers": int((steps <= 0).sum()),
            "messages": order.messages, "messages_back_in_time": order.backwards}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=600.0, help="run length (s)")
    parser.add_argument("--mission", help="mission TOML (default: the bundled silm-3leg's settings "
                                          "on laps of a ring long enough for --duration)")
    parser.add_argument("--sample", type=float, default=10.0, help="memory sample period (s)")
    parser.add_argument("--tracemalloc", action="store_true", help="trace Python allocations")
    parser.add_argument("--log", help="keep the log here (default: a temporary directory)")
    parser.add_argument("--json", help="write the figures to this JSON file too")
    args = parser.parse_args()

    workdir = Path(tempfile.mkdtemp(prefix="bench-long-"))
    mission = load_mission(args.mission or long_mission(args.duration, workdir))
    log_path = Path(args.log) if args.log else workdir / "long.mcap"
    truth_log = log_path.with_name(log_path.stem + "-truth.mcap")
    if args.tracemalloc:
        tracemalloc.start(1)
    load_before = os.getloadavg()
    standins = StandinProcess(mission, truth_log, args.duration)
    try:
        boat = BoatRun(mission, load_devices(standins.devices_path), log_path, mode="hil-sim",
                       metadata={"standins": {"truth_log": str(truth_log),
                                              "served": json.dumps(standins.served)}})
        sampler = Sampler(args.sample, args.tracemalloc).start()
        with stop_on_signals(boat.stop):
            result = boat.run(args.duration)
        sampler.stop()
    finally:
        standins.close()
    figures = {
        "duration_s": args.duration, "mission": mission.name, "rate_hz": mission.rate_hz,
        "stopped_by": result.stopped_by, "finished": result.finished, "ticks": result.ticks,
        "overruns": result.overruns, "skipped_deadlines": result.skipped_deadlines,
        "max_latency_ms": result.max_latency_s * 1e3, "max_exec_ms": result.max_exec_s * 1e3,
        "dropped_records": result.dropped_records, "scheduling": result.scheduling,
        "rss_first_mb": sampler.samples[0][1], "rss_last_mb": sampler.samples[-1][1],
        "rss_growth_mb_per_h": growth_mb_per_h(sampler.samples, 1),
        "traced_growth_mb_per_h": growth_mb_per_h(sampler.samples, 2) if args.tracemalloc else None,
        "log_mb": log_path.stat().st_size / 2**20, "log": str(log_path),
        "load_average_before": load_before, "load_average_after": os.getloadavg(),
        "memory_samples": sampler.samples,
        "top_growth": top_growth(sampler.warm_snapshot, sampler.end_snapshot),
    }
    figures.update(loop_figures(log_path))
    text = json.dumps(figures, indent=1)
    if args.json:
        Path(args.json).write_text(text)
    brief = {k: v for k, v in figures.items() if k != "memory_samples"}
    print(json.dumps(brief, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
