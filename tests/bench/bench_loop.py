"""Benchmark of the real-time loop: lateness and overruns at 10, 50 and 100 Hz with full logging,
on an idle machine and with a CPU hog on the other core. Prints a markdown table.

Each case is a real `hil run --sim` (the stand-in devices in their own process on ptys and UDP, the
gateway with every record logged through the off-thread MCAP writer) of the bundled mission with its
rate_hz set to the case's rate; the figures are read back from the run's /loop topic: lateness
(tick start − deadline) percentiles and maximum, overruns, and the 99th percentile of the tick's
execution time. The hog is a busy Python subprocess pinned to the last CPU; the gateway is not
pinned (the kernel keeps it off the busy core; SCHED_FIFO when permitted makes it preempt anyway).

Beside every case a bare C loop at the same rate runs on each CPU (machine_probe.py, clock_probe.c,
one SCHED_FIFO priority above the gateway so the gateway never delays it): its own overruns and
worst lateness are what the machine alone allows, and each gateway overrun is checked against its
stalls ("machine's" = a bare-loop stall covers the tick's excess over one period). Without a C
compiler those columns are left out.

    .venv/bin/python tests/bench/bench_loop.py                 # 10 minutes per case (the issue's)
    .venv/bin/python tests/bench/bench_loop.py --duration 60   # a quicker look
    .venv/bin/python tests/bench/bench_loop.py --rates 50 --loads idle,viewer,stalled --duration 120

Loads: ``idle``; ``hog`` (the CPU hog); ``viewer``: the run serves ``--live`` and a Foxglove
WebSocket client (tests/live_client.py) subscribed to every channel reads all of it; ``stalled``: the
same client subscribes to everything and then stops reading, its socket left open.

Target at 50 Hz: p99 <= 1 ms, p99.9 <= 3 ms, no overrun.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: the live client

from machine_probe import build_probe, probing

from hil.config.mission import bundled_mission_path
from hil.log.mcaplog import read_messages
from live_client import LiveClient  # noqa: E402
from support import free_port  # noqa: E402

PROBE_PRIORITY = 11     # above the gateway's SCHED_FIFO 10: the gateway's own work never delays it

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


def run_gateway(command: list[str], viewer: str | None, timeout_s: float) -> tuple[dict, int]:
    """Run `hil run ...`; with viewer "viewer" or "stalled", serve --live and connect a client.
    Returns the run's summary and the messages the client received."""
    client, received = None, 0
    if viewer is not None:
        port = free_port(socket.SOCK_STREAM)
        command = command + ["--live", f"127.0.0.1:{port}"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        if viewer is not None:
            client = LiveClient(f"ws://127.0.0.1:{port}", connect_timeout_s=120.0,
                                stall_after_s=5.0 if viewer == "stalled" else None)
        out, err = process.communicate(timeout=timeout_s)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
        if client is not None:
            received = sum(len(m) for m in client.close().messages.values())
    if process.returncode != 0:
        raise RuntimeError(f"hil run failed ({process.returncode}): {err.strip()[-500:]}")
    return json.loads(out), received


def run_case(rate_hz: float, load: str, duration_s: float, directory: Path,
             probe: Path | None, explain: bool = False) -> dict:
    log = directory / f"loop-{rate_hz:g}hz-{load}.mcap"
    viewer = load if load in ("viewer", "stalled") else None
    with cpu_hog(load == "hog"), probing(probe, 1.0 / rate_hz, duration_s + 120.0,
                                         PROBE_PRIORITY) as bare:
        summary, received = run_gateway(
            [sys.executable, "-m", "hil.cli", "run", str(mission_at(rate_hz, directory)),
             "--sim", "--duration", repr(duration_s), "--json", "--no-plots", "--no-status",
             "--log", str(log)], viewer, duration_s + 180.0)
    stamped = [(t, m) for _, t, m in read_messages(log, ["/loop"])]
    ticks = [m for _, m in stamped]
    lateness_ms = np.array([m["latency_s"] for m in ticks]) * 1e3
    exec_ms = np.array([m["exec_s"] for m in ticks]) * 1e3
    machine = {}
    if bare is not None:
        first_ns, last_ns = stamped[0][0], stamped[-1][0]
        machine = {"machine_overruns": sum(bare.explains(t, round(m["latency_s"] * 1e9),
                                                         round(m["exec_s"] * 1e9))
                                           for t, m in stamped if m["overrun"]),
                   "bare_overruns": bare.overruns_between(first_ns, last_ns),
                   "bare_max_ms": bare.max_lateness_ns_between(first_ns, last_ns) / 1e6,
                   "bare_cpus": len(bare.ticks)}
        if explain:
            print_overruns(stamped, bare)
    load_name = {"hog": "CPU hog", "viewer": "live viewer subscribed to all",
                 "stalled": "live viewer stalled"}.get(load, load)
    return machine | {"rate_hz": rate_hz, "load": load_name, "ticks": len(ticks),
            "live_messages_received": received,
            "p50_ms": float(np.percentile(lateness_ms, 50)),
            "p99_ms": float(np.percentile(lateness_ms, 99)),
            "p999_ms": float(np.percentile(lateness_ms, 99.9)),
            "max_ms": float(lateness_ms.max()),
            "overruns": int(sum(bool(m["overrun"]) for m in ticks)),
            "exec_p99_ms": float(np.percentile(exec_ms, 99)),
            "dropped_records": summary["loop"]["dropped_records"],
            "scheduling": summary["loop"]["scheduling"]}


def print_overruns(stamped: list[tuple[int, dict]], bare) -> None:
    """Each overrun tick beside how long the bare loops were stalled in its window (to stderr)."""
    for t, m in stamped:
        if not m["overrun"]:
            continue
        lateness_ns, exec_ns = round(m["latency_s"] * 1e9), round(m["exec_s"] * 1e9)
        stalled_ns = bare.stalled_ns_within(t - lateness_ns, t + exec_ns)
        print(f"  overrun at tick {m['tick']}: late {lateness_ns / 1e6:.1f} ms, exec "
              f"{exec_ns / 1e6:.1f} ms; bare loops stalled {stalled_ns / 1e6:.1f} ms of it; "
              f"the machine's: {bare.explains(t, lateness_ns, exec_ns)}", file=sys.stderr)


def markdown(rows: list[dict], duration_s: float, load_before: tuple[float, ...]) -> str:
    probed = all("bare_overruns" in r for r in rows)
    head = ("| rate | load | ticks | lateness p50 | p99 | p99.9 | max | overruns | exec p99 | "
            "log records dropped | live messages received |")
    rule = "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    if probed:
        head += " overruns during a machine stall | bare C loop: overruns | max |"
        rule += "---:|---:|---:|"
    lines = [head, rule]
    for r in rows:
        line = (f"| {r['rate_hz']:g} Hz | {r['load']} | {r['ticks']} | {r['p50_ms']:.3f} ms | "
                f"{r['p99_ms']:.3f} ms | {r['p999_ms']:.3f} ms | {r['max_ms']:.3f} ms | "
                f"{r['overruns']} | {r['exec_p99_ms']:.3f} ms | {r['dropped_records']} | "
                f"{r['live_messages_received']} |")
        if probed:
            line += (f" {r['machine_overruns']} of {r['overruns']} | {r['bare_overruns']} | "
                     f"{r['bare_max_ms']:.3f} ms |")
        lines.append(line)
    schedulings = sorted({r["scheduling"] for r in rows})
    lines.append("")
    lines.append(f"{duration_s:g} s per case, full logging; {'; '.join(schedulings)}; "
                 f"{os.cpu_count()} CPUs; load average before: "
                 f"{', '.join(f'{x:.2f}' for x in load_before)} (1, 5, 15 min)")
    if probed:
        lines.append("")
        lines.append(f"bare C loop (tests/bench/clock_probe.c) at the case's rate on each of "
                     f"{rows[0]['bare_cpus']} CPUs, SCHED_FIFO {PROBE_PRIORITY}, memory locked; its "
                     f"columns count the gateway's run only (first to last tick)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="seconds per case (600)")
    parser.add_argument("--rates", default="10,50,100", help="loop rates in Hz (10,50,100)")
    parser.add_argument("--loads", default="idle,hog",
                        help="comma-separated idle, hog, viewer, stalled (idle,hog)")
    parser.add_argument("--json", action="store_true", help="also print the rows as JSON")
    parser.add_argument("--explain", action="store_true",
                        help="list each overrun beside the bare loop's stalls (stderr)")
    args = parser.parse_args(argv)
    rates = [float(x) for x in args.rates.split(",")]
    loads = [x.strip() for x in args.loads.split(",")]
    rows, load_before = [], os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-loop-") as tmp:
        probe = build_probe(Path(tmp))
        for load in loads:
            for rate in rates:
                started = time.perf_counter()
                rows.append(run_case(rate, load, args.duration, Path(tmp), probe,
                                     args.explain))
                print(f"{rate:g} Hz {load}: {time.perf_counter() - started:.0f} s", file=sys.stderr)
    print(markdown(rows, args.duration, load_before))
    if args.json:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
