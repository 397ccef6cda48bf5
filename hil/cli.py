"""The `hil` command line. Each subcommand returns an exit status; a bad file or option prints one
line naming what and where and exits with status 2, never a traceback."""
from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from hil.config import ConfigError
from hil.mcaplog import LogError

EXIT_USAGE = 2


class UsageError(Exception):
    """A bad command-line option; str() is the one-line message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not usage + message
        raise UsageError(f"{self.prog}: {message}")


def positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be > 0 seconds, got {text!r}")
    return value


def default_log_path(mission_name: str, logs_dir: Path) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    path = logs_dir / f"{mission_name}-{stamp}.mcap"
    n = 1
    while path.exists():
        n += 1
        path = logs_dir / f"{mission_name}-{stamp}-{n}.mcap"
    return path


def cmd_sim(args: argparse.Namespace) -> int:
    from hil.lockstep import run_lockstep
    from hil.mission import load_mission
    from hil.plots import write_plots
    from hil.report import format_report, load_run, summarize

    mission = load_mission(args.mission)
    if args.controller:
        mission = mission.with_controller(args.controller)
    log_path = Path(args.log) if args.log else default_log_path(mission.name, Path(args.logs_dir))
    result = run_lockstep(mission, log_path, duration_s=args.duration)
    run = load_run(result.log_path)
    summary = summarize(run)
    summary["wall_seconds"] = result.wall_seconds
    summary["speedup"] = result.sim_seconds / result.wall_seconds if result.wall_seconds else None
    summary["rejected_sentences"] = result.rejected
    summary["plots"] = [str(p) for p in write_plots(run)] if not args.no_plots else []
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_report(summary))
        print(f"\nsimulated {result.sim_seconds:.0f} s in {result.wall_seconds:.1f} s wall "
              f"({summary['speedup']:.0f}x real time); plots: {', '.join(summary['plots']) or 'none'}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from hil.plots import write_plots
    from hil.report import format_report, load_run, summarize

    start = time.perf_counter()
    run = load_run(args.log)
    summary = summarize(run)
    summary["plots"] = [str(p) for p in write_plots(run)] if not args.no_plots else []
    summary["wall_seconds"] = time.perf_counter() - start
    print(json.dumps(summary) if args.json else format_report(summary))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hil", description="Blue Lady hardware-in-the-loop gateway")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = commands.add_parser("sim", help="sail a mission on the simulated boat in lockstep")
    sim.add_argument("mission", nargs="?", help="mission TOML (default: the bundled silm-3leg)")
    sim.add_argument("--controller", choices=("lqg", "pdpi"), help="override the mission's controller")
    sim.add_argument("--duration", type=positive_seconds, help="stop after S simulated seconds")
    sim.add_argument("--json", action="store_true", help="print one JSON summary object")
    sim.add_argument("--log", help="log path (default: logs/<mission>-<UTC time>.mcap)")
    sim.add_argument("--logs-dir", default="logs", help="directory for logs (default: logs)")
    sim.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    sim.set_defaults(func=cmd_sim)

    report = commands.add_parser("report", help="quality indices and plots of a recorded log")
    report.add_argument("log", help="an MCAP log of a gateway run")
    report.add_argument("--json", action="store_true", help="print one JSON summary object")
    report.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    report.set_defaults(func=cmd_report)
    # the other command groups register themselves; imported here so `hil sim` loads none of them
    from hil import cli_hil, cli_ident, cli_replay
    for group in (cli_hil, cli_replay, cli_ident):
        group.register(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except (UsageError, ConfigError, LogError) as exc:
        print(f"hil: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("hil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
