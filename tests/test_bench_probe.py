"""The loop benchmark's machine probe (tests/bench/): the bare C loop runs and reports, and an
overrun is called the machine's only when the bare loops' stalls cover its excess over a period."""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pytest

from support import wait_until

sys.path.insert(0, str(Path(__file__).with_name("bench")))
from machine_probe import ProbeRun, build_probe, probing  # noqa: E402

MS = 1_000_000


def test_stalls_are_counted_once_where_cpus_overlap_and_clipped_to_the_window():
    run = ProbeRun(0.01, stalls=[(0, 100, 50), (1, 120, 60), (0, 300, 10)])
    assert run.stalled_ns_within(0, 1000) == 80 + 10       # [100, 180) and [300, 310)
    assert run.stalled_ns_within(130, 150) == 20
    assert run.stalled_ns_within(0, 100) == 0


def test_an_overrun_is_the_machines_only_when_the_stalls_cover_its_excess():
    # 20 ms period; a tick 56 ms late with 1 ms of execution: 37 ms beyond its period
    run = ProbeRun(0.02, stalls=[(0, -30 * MS, 25 * MS), (1, -56 * MS, 30 * MS)])
    assert run.explains(0, 56 * MS, 1 * MS)                 # 51 ms of the 57 ms window stalled
    assert not ProbeRun(0.02, stalls=[(0, -30 * MS, 25 * MS)]).explains(0, 56 * MS, 1 * MS)
    assert not ProbeRun(0.02).explains(0, 25 * MS, 0)       # no stall seen: the gateway's own
    assert run.overruns_between(-60 * MS, 0) == 2 and run.overruns_between(0, MS) == 0


@pytest.mark.realtime
@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="the probe is C and this machine has no compiler")
def test_the_bare_loop_runs_on_every_cpu_and_reports(tmp_path):
    binary = build_probe(tmp_path)
    with probing(binary, period_s=0.01, duration_s=0.3, priority=0) as run:
        # the probes end by themselves after 0.3 s (30 deadlines, fewer if skipped)
        wait_until(run.probes_finished, "the probes ending by themselves")
    assert set(run.ticks) == set(os.sched_getaffinity(0))
    assert all(1 <= ticks <= 30 for ticks in run.ticks.values()), run.ticks
    assert all(late > 0.001 * 1e9 for _, _, late in run.stalls)   # only stalls are reported
