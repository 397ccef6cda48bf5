"""`hil batch`: a sweep of missions on Dask (hil.batch).

    hil batch SWEEP.toml [--scheduler tcp://HOST:8786 | --workers N] [--logs-dir DIR | --no-logs]
                         [--out DIR] [--json]

Without --scheduler the cases run on a LocalCluster of N worker processes (default: one per core).
The grouped summary is printed; with --json the whole result follows as one JSON object on the
last line. A bad sweep file or scheduler address is one line on stderr and exit status 2; a case
that fails is a row with its error and the batch goes on (exit status 0, "failed" counts them).
"""
from __future__ import annotations

import argparse
import json
from datetime import UTC, datetime
from pathlib import Path

from hil.cli.common import check_output_dir, input_file, positive_int, positive_seconds

SCHEDULER_TIMEOUT_S = 10.0  # as hil.batch.engine's; not imported here so `hil --help` stays light


def cmd_batch(args: argparse.Namespace) -> int:
    from hil.batch.engine import EngineError, check_scheduler_address, dask_client

    try:
        if args.scheduler is not None:
            check_scheduler_address(args.scheduler)
    except EngineError as exc:
        args.command_parser.error(str(exc))
    input_file(args.sweep)  # a missing sweep file before the imports
    from hil.batch.sweep import load_sweep
    from hil.batch.sweep_run import format_result, run_sweep
    from hil.log.loginfo import ProgressBar

    sweep = load_sweep(args.sweep)  # ConfigError: one line, exit 2 (hil.cli.main)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    out_dir = (check_output_dir(args.out, "--out") if args.out else
               check_output_dir(Path("logs") / f"{sweep.path.stem}-{stamp}", parents=True))
    logs_dir = (None if args.no_logs else
                check_output_dir(args.logs_dir, "--logs-dir") if args.logs_dir else out_dir)
    try:
        with dask_client(args.scheduler, args.workers, args.connect_timeout) as client, \
                ProgressBar(f"{len(sweep.cases)} cases", force=args.progress) as bar:
            result = run_sweep(sweep, client, out_dir, logs_dir, progress=bar)
    except EngineError as exc:
        args.command_parser.error(str(exc))
    print(format_result(result))
    if args.json:
        print(json.dumps(result))
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``batch`` to the `hil` command's subparsers."""
    batch = commands.add_parser("batch", help="a sweep of missions (Monte Carlo) on Dask")
    batch.add_argument("sweep", help="sweep TOML: a base mission and the axes to vary (docs/batch.md)")
    where = batch.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler, e.g. tcp://127.0.0.1:8786 "
                            "(default: a LocalCluster on this machine)")
    where.add_argument("--workers", type=positive_int, metavar="N",
                       help="LocalCluster worker processes (default: one per core)")
    logs = batch.add_mutually_exclusive_group()
    logs.add_argument("--logs-dir", metavar="DIR",
                      help="where each case's log and mission go (default: the output directory)")
    logs.add_argument("--no-logs", action="store_true", help="keep no logs (summaries only)")
    batch.add_argument("--out", metavar="DIR",
                       help="results directory (default: logs/<sweep>-<UTC time>)")
    batch.add_argument("--connect-timeout", type=positive_seconds, default=SCHEDULER_TIMEOUT_S,
                       metavar="S",
                       help=f"give up on --scheduler after S s (default {SCHEDULER_TIMEOUT_S:g})")
    batch.add_argument("--json", action="store_true",
                       help="print the whole result as one JSON object (the last line)")
    batch.add_argument("--progress", action="store_true",
                       help="draw the progress bar even when stderr is not a terminal")
    batch.set_defaults(func=cmd_batch, command_parser=batch)
