"""Benchmark of the real-time loop: lateness and overruns at 10, 50 and 100 Hz with full logging,
on an idle machine and with a CPU hog on the other core. Prints a markdown table.

Each case is a real `hil run --sim` (the stand-in devices in their own process on ptys and UDP, the
gateway with every record logged through the off-thread MCAP writer) of the bundled mission with its
rate_hz set to the case's rate; the figures are read back from the run's /loop topic: lateness
(tick start − deadline) percentiles and maximum, overruns, and the 99th percentile of the tick's
execution time. The hog is a busy Python subprocess pinned to the last CPU; the gateway is not
pinned (the kernel keeps it off the busy core; SCHED_FIFO when permitted makes it preempt anyway).

    .venv/bin/python tests/bench/bench_loop.py                 # 10 minutes per case (the issue's)
    .venv/bin/python tests/bench/bench_loop.py --duration 60   # a quicker look

Target at 50 Hz: p99 <= 1 ms, p99.9 <= 3 ms, no overrun.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from hil.mcaplog import read_messages
from hil.mission import bundled_mission_path

HOG = "while True: pass"


@contextmanager
def cpu_hog(enabled: bool):
    """A busy subprocess on the last CPU while inside (nothing when not enabled)."""
    if not enabled:
        yield None
        return
    hog = subprocess.Popen([sys.executable, "-c", HOG])
    try:
        os.sched_setaffinity(hog.pid, {max(os.sched_getaffinity(0))})
        yield hog
    finally:
        hog.kill()
        hog.wait()


def mission_at(rate_hz: float, directory: Path) -> Path:
    """The bundled mission with its loop rate set to rate_hz."""
    text = bundled_mission_path().read_text()
    text, n = re.subn(r"(?m)^rate_hz\s*=.*$", f"rate_hz = {rate_hz!r}", text)
    if n != 1:
        raise RuntimeError("the bundled mission has no single rate_hz line to change")
    path = directory / f"bench-{rate_hz:g}hz.toml"
    path.write_text(text)
    return path


def run_case(rate_hz: float, hog: bool, duration_s: float, directory: Path) -> dict:
    log = directory / f"loop-{rate_hz:g}hz-{'hog' if hog else 'idle'}.mcap"
    with cpu_hog(hog):
        done = subprocess.run([sys.executable, "-m", "hil.cli", "run", str(mission_at(rate_hz, directory)),
                               "--sim", "--duration", repr(duration_s), "--json", "--no-plots",
                               "--no-status", "--log", str(log)],
                              capture_output=True, text=True, timeout=duration_s + 120.0)
    if done.returncode != 0:
        raise RuntimeError(f"hil run failed ({done.returncode}): {done.stderr.strip()[-500:]}")
    summary = json.loads(done.stdout)
    ticks = [m for _, _, m in read_messages(log, ["/loop"])]
    lateness_ms = np.array([m["latency_s"] for m in ticks]) * 1e3
    exec_ms = np.array([m["exec_s"] for m in ticks]) * 1e3
    return {"rate_hz": rate_hz, "load": "CPU hog" if hog else "idle", "ticks": len(ticks),
            "p50_ms": float(np.percentile(lateness_ms, 50)),
            "p99_ms": float(np.percentile(lateness_ms, 99)),
            "p999_ms": float(np.percentile(lateness_ms, 99.9)),
            "max_ms": float(lateness_ms.max()),
            "overruns": int(sum(bool(m["overrun"]) for m in ticks)),
            "exec_p99_ms": float(np.percentile(exec_ms, 99)),
            "dropped_records": summary["loop"]["dropped_records"],
            "scheduling": summary["loop"]["scheduling"]}


def markdown(rows: list[dict], duration_s: float, load_before: tuple[float, ...]) -> str:
    lines = ["| rate | load | ticks | lateness p50 | p99 | p99.9 | max | overruns | exec p99 |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['rate_hz']:g} Hz | {r['load']} | {r['ticks']} | {r['p50_ms']:.3f} ms | "
                     f"{r['p99_ms']:.3f} ms | {r['p999_ms']:.3f} ms | {r['max_ms']:.3f} ms | "
                     f"{r['overruns']} | {r['exec_p99_ms']:.3f} ms |")
    schedulings = sorted({r["scheduling"] for r in rows})
    lines.append("")
    lines.append(f"{duration_s:g} s per case, full logging; {'; '.join(schedulings)}; "
                 f"{os.cpu_count()} CPUs; load average before: "
                 f"{', '.join(f'{x:.2f}' for x in load_before)} (1, 5, 15 min)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="seconds per case (600)")
    parser.add_argument("--rates", default="10,50,100", help="loop rates in Hz (10,50,100)")
    parser.add_argument("--loads", default="idle,hog", help="idle, hog or both (idle,hog)")
    parser.add_argument("--json", action="store_true", help="also print the rows as JSON")
    args = parser.parse_args(argv)
    rates = [float(x) for x in args.rates.split(",")]
    loads = [x.strip() for x in args.loads.split(",")]
    rows, load_before = [], os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-loop-") as tmp:
        for load in loads:
            for rate in rates:
                started = time.perf_counter()
                rows.append(run_case(rate, load == "hog", args.duration, Path(tmp)))
                print(f"{rate:g} Hz {load}: {time.perf_counter() - started:.0f} s", file=sys.stderr)
    print(markdown(rows, args.duration, load_before))
    if args.json:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
