"""How a run went: one result for every way to run the gateway (lockstep, the real-time run)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class RunResult:
    """How a run went. Times in s (``run_seconds`` on the run clock: the last tick's time;
    ``wall_seconds`` on the wall clock); counts since the start.

    The real-time loop's figures (overruns, skipped deadlines, latency, execution time, dropped
    records, re-stamped arrivals, scheduling) stay at zero or empty in lockstep, which has no
    deadlines and writes every record.
    """
    log_path: Path
    run_seconds: float
    wall_seconds: float
    ticks: int
    finished: bool
    legs_completed: int
    legs_total: int
    stopped_by: str                                    # "finished", "duration", "SIGINT", ...
    rejected: dict[str, int]
    sentences: dict = field(default_factory=dict)      # hil.run.intake.Intake.summary()
    plausibility: dict = field(default_factory=dict)   # hil.core.plausibility.Plausibility.counts()
    no_fix_reason: str | None = None                   # set when the DGPS never gave a usable fix
    overruns: int = 0
    skipped_deadlines: int = 0
    max_latency_s: float = 0.0
    max_exec_s: float = 0.0
    dropped_records: int = 0
    restamped: int = 0
    scheduling: str = ""
    log_failure: str | None = None                     # writing the log failed (disk full, I/O)
