"""The machine's own share of the loop's lateness: bare fixed-rate loops (clock_probe.c) run beside
the gateway, one pinned to each CPU, and the gateway's overruns matched against their stalls.

A virtual machine can stop a vCPU (or all of them) for tens of ms; no user-space program, C or
Python, SCHED_FIFO or not, is woken during such a stop. The probe shows when it happened: a wake-up
of the bare loop later than the threshold is a stall [deadline, deadline + lateness] on that CPU.
A gateway overrun is the machine's when the bare loops' stalls (on any CPU: a thread holding the GIL
on a stopped CPU stops the loop too) cover at least the tick's excess over one period (lateness +
execution − period) of its window [start − lateness, start + execution]: without those stalls the
tick would have ended in time.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

PROBE_SOURCE = Path(__file__).with_name("clock_probe.c")
STALL_THRESHOLD_S = 0.001


@dataclass
class ProbeRun:
    """What the bare loops saw: stalls as (cpu, start_epoch_ns, lateness_ns) and per-CPU summaries."""
    period_s: float
    stalls: list[tuple[int, int, int]] = field(default_factory=list)
    ticks: dict[int, int] = field(default_factory=dict)
    processes: list[subprocess.Popen] = field(default_factory=list, repr=False)

    def probes_finished(self) -> bool:
        """True once every bare loop has ended by itself (its duration_s over)."""
        return all(process.poll() is not None for process in self.processes)

    def overruns_between(self, start_ns: int, end_ns: int) -> int:
        """Bare-loop overruns (a wake-up after the next deadline) in [start_ns, end_ns], all CPUs."""
        period_ns = self.period_s * 1e9
        return sum(1 for _, t, late in self.stalls if start_ns <= t <= end_ns and late > period_ns)

    def max_lateness_ns_between(self, start_ns: int, end_ns: int) -> int:
        return max((late for _, t, late in self.stalls if start_ns <= t <= end_ns), default=0)

    def stalled_ns_within(self, start_ns: int, end_ns: int) -> int:
        """How much of [start_ns, end_ns] some CPU's bare loop was stalled (the union, clipped)."""
        pieces = sorted((max(t, start_ns), min(t + late, end_ns)) for _, t, late in self.stalls
                        if t < end_ns and t + late > start_ns)
        covered, reach = 0, start_ns
        for lo, hi in pieces:
            lo = max(lo, reach)
            if hi > lo:
                covered += hi - lo
                reach = hi
        return covered

    def explains(self, tick_start_ns: int, lateness_ns: int, exec_ns: int) -> bool:
        """Whether the machine's stalls cover this overrun tick's excess over one period: the
        window from its deadline to its end, less the time some CPU was stalled, fits a period.
        Any CPU counts: a thread holding the GIL on a stopped CPU stops the loop as well."""
        excess_ns = lateness_ns + exec_ns - self.period_s * 1e9
        return self.stalled_ns_within(tick_start_ns - lateness_ns,
                                      tick_start_ns + exec_ns) >= excess_ns


def build_probe(directory: Path) -> Path | None:
    """Compile clock_probe.c with the system's C compiler; None when there is none."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return None
    binary = directory / "clock_probe"
    subprocess.run([compiler, "-O2", "-o", str(binary), str(PROBE_SOURCE)], check=True,
                   capture_output=True)
    return binary


@contextmanager
def probing(binary: Path | None, period_s: float, duration_s: float, priority: int
            ) -> Iterator[ProbeRun | None]:
    """Bare loops at period_s on every CPU this process may use, for at most duration_s; the
    ProbeRun is filled in when the block ends (the probes are stopped with SIGTERM)."""
    if binary is None:
        yield None
        return
    run = ProbeRun(period_s)
    processes = [subprocess.Popen([str(binary), repr(period_s), repr(duration_s), str(cpu),
                                   str(priority), repr(STALL_THRESHOLD_S)],
                                  stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
                 for cpu in sorted(os.sched_getaffinity(0))]
    run.processes = processes
    try:
        yield run
    finally:
        for process in processes:
            process.terminate()
        for process in processes:
            out, _ = process.communicate(timeout=10)
            for line in out.splitlines():
                kind, *numbers = line.split()
                values = [int(x) for x in numbers]
                if kind == "stall":
                    run.stalls.append((values[0], values[1], values[2]))
                elif kind == "summary":
                    run.ticks[values[0]] = values[1]
