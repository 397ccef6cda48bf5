"""A sweep sailed on Dask: its cases as tasks, then the table, the grouped summary and the plots.

Into the output directory go ``results.csv`` (and ``results.parquet`` when pyarrow is installed),
``boxplots.png`` and ``results.json`` (the object `hil batch --json` prints). With logs kept, each
case writes ``case-NNN.mcap`` and its whole mission ``case-NNN.toml`` into the logs directory:
``hil sim case-NNN.toml --duration D`` sails the same case alone, bit for bit. Every log carries the
sweep file, the software version, the case's axes and its seed in its "batch" metadata (and the
seed in "run"); so do the results.
"""
from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil import __version__
from hil.batch.engine import CaseTask, run_cases, worker_count
from hil.batch.results import (
    format_summary,
    grouped_summary,
    table_rows,
    write_box_plots,
    write_csv,
    write_parquet,
)
from hil.batch.sweep import Case, Sweep


def case_metadata(sweep: Sweep, case: Case) -> dict[str, dict[str, str]]:
    """The "batch" metadata record of a case's log."""
    return {"batch": {"sweep_path": str(sweep.path.resolve()), "sweep_toml": sweep.text,
                      "case": str(case.index), "axes": json.dumps(case.axes),
                      "seed": str(case.seed), "software_version": __version__}}


def case_tasks(sweep: Sweep, logs_dir: Path | None, log_writer: str = "inline") -> list[CaseTask]:
    """The sweep's cases as tasks; with a logs directory, each case's mission file written there
    (paths absolute: a worker may run elsewhere, on a shared file system)."""
    tasks = []
    if logs_dir is not None:
        logs_dir = logs_dir.resolve()
        logs_dir.mkdir(parents=True, exist_ok=True)
    for case in sweep.cases:
        if logs_dir is not None:
            mission_path = logs_dir / f"{case.name}.toml"
            mission_path.write_text(case.mission_text, encoding="utf-8")
            log_path: str | None = str(logs_dir / f"{case.name}.mcap")
        else:
            mission_path, log_path = Path(f"{sweep.path}#{case.name}"), None
        tasks.append(CaseTask(case.index, case.axes, case.seed, case.mission_text,
                              str(mission_path), sweep.duration_s, log_path,
                              case_metadata(sweep, case), log_writer, case.faults, case.autopilot))
    return tasks


def run_sweep(sweep: Sweep, client: Any, out_dir: Path, logs_dir: Path | None,
              progress: Callable[[int, int], None] | None = None,
              log_writer: str = "inline") -> dict[str, Any]:
    """Sail every case on the client's workers and write the results; the JSON object."""
    start = time.perf_counter()
    tasks = case_tasks(sweep, logs_dir, log_writer)
    cases = run_cases(client, tasks, progress)
    wall_seconds = time.perf_counter() - start
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = table_rows(cases, sweep.axis_names)
    summary = grouped_summary(cases, sweep.group_by)
    plot = write_box_plots(cases, sweep.group_by, out_dir / "boxplots.png",
                           title=f"{sweep.path.name}: {len(cases)} cases")
    result = {
        "sweep": str(sweep.path), "sweep_toml": sweep.text, "software_version": __version__,
        "mission": str(sweep.mission_path), "duration_s": sweep.duration_s,
        "workers": worker_count(client), "axes": list(sweep.axis_names),
        "cases": cases, "summary": summary,
        "failed": sum(1 for c in cases if c["error"] is not None),
        "table": str(write_csv(rows, out_dir / "results.csv")),
        "parquet": _str_or_none(write_parquet(rows, out_dir / "results.parquet")),
        "plots": [str(plot)] if plot else [],
        "wall_seconds": wall_seconds,
        "cases_per_minute": 60.0 * len(cases) / wall_seconds if wall_seconds > 0 else None,
    }
    (out_dir / "results.json").write_text(json.dumps(result), encoding="utf-8")
    return result


def format_result(result: dict[str, Any]) -> str:
    """The text `hil batch` prints: the grouped summary, the failures, where things went."""
    lines = [format_summary(result["summary"]), ""]
    for case in result["cases"]:
        if case["error"] is not None:
            lines.append(f"case {case['case']} ({json.dumps(case['axes'])}) failed: {case['error']}")
    lines.append(f"{len(result['cases'])} cases ({result['failed']} failed) on "
                 f"{result['workers']} workers in {result['wall_seconds']:.1f} s "
                 f"({result['cases_per_minute']:.1f} cases/min)")
    lines.append(f"table: {result['table']}" + (f", {result['parquet']}" if result["parquet"] else
                                                 " (no Parquet: pyarrow is not installed)"))
    lines.append(f"plots: {', '.join(result['plots']) or 'none'}")
    return "\n".join(lines)


def _str_or_none(path: Path | None) -> str | None:
    return str(path) if path is not None else None
