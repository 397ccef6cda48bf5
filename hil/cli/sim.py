"""The lockstep subcommands of `hil`: ``sim`` (sail a mission on the simulated boat) and ``report``
(quality indices and plots of a recorded log)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from contextlib import ExitStack
from pathlib import Path

from hil.cli.common import (
    EXIT_NO_FIX,
    LIVE_DEFAULT,
    UsageError,
    check_output_dir,
    check_output_file,
    default_log_path,
    input_file,
    live_address,
    mission_file,
    positive,
    positive_seconds,
)

EXIT_PLOT_FAILED = 1
"""A figure could not be drawn (the summary was printed; each failure said in one line)."""


def cmd_sim(args: argparse.Namespace) -> int:
    mission_file(args.mission)  # a missing file before the imports
    from hil.config.mission import load_mission
    from hil.report.plot_process import PlotProcess, plot_paths

    mission = load_mission(args.mission)
    if args.controller:
        mission = mission.with_controller(args.controller)
    firmware = check_autopilot(args, mission)
    log_path = (check_output_file(args.log, "--log") if args.log else
                default_log_path(mission.name, check_output_dir(args.logs_dir, "--logs-dir")))
    if not args.no_plots:
        for path in plot_paths(log_path):
            check_output_file(path, "plot")
    warn_route_problems(mission)
    with ExitStack() as stack:
        # the figures' process imports matplotlib on the other core while the run goes
        plotter = None if args.no_plots else stack.enter_context(PlotProcess())
        result, summary, run = sail_and_summarize(args, mission, log_path, firmware)
        drawing = plotter is not None and summary["indices"] is not None
        if drawing:
            plotter.draw(run)
        if not args.json:
            print_sim_report(summary)  # while the figures are drawn
        plots, failures = plotter.wait() if drawing else ([], [])  # else the stack ends the child
    summary["plots"] = [str(p) for p in plots]
    if failures:
        summary["plot_errors"] = failures
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"\nsimulated {result.run_seconds:.0f} s in {result.wall_seconds:.1f} s wall "
              f"({summary['speedup']:.0f}x real time); plots: {', '.join(summary['plots']) or 'none'}")
        if result.no_fix_reason:
            print(result.no_fix_reason)
    for failure in failures:
        print(f"hil: error: {failure}", file=sys.stderr)
    return EXIT_NO_FIX if result.no_fix_reason else EXIT_PLOT_FAILED if failures else 0


def sail_and_summarize(args: argparse.Namespace, mission, log_path: Path, firmware: bool = False):
    """Sail the mission (faults, live view and pace as the options say; with the firmware in the
    loop if firmware, check_autopilot); (the RunResult, the
    summary of `hil sim --json` without its plots, the RunData it was made from: the records the
    run logged, kept as it went by a RunRecorder, not read back from the log)."""
    from hil.log.logprocess import LogProcess
    from hil.report.run_recorder import RunRecorder
    from hil.report.run_report import alarm_events, summarize
    from hil.run.lockstep import run_lockstep

    wires, faults = {}, []
    if args.faults:
        from hil.config.faults import load_faults
        from hil.run.faults import FaultInjector

        injector = FaultInjector(load_faults(args.faults), mission.frame)
        wires = {"sentence_filter": injector.sentence_filter, "actuator_wire": injector.wire()}
        faults = [fault.describe() for fault in injector.plan.faults]
    pace = args.pace if args.pace is not None else (1.0 if args.live is not None else None)
    recorder = RunRecorder()
    try:
        if firmware:
            result = run_with_firmware(mission, log_path, args.duration,
                                       dict(wires, log_writer=recorder.writer(LogProcess)))
        else:
            result = run_lockstep(mission, log_path, duration_s=args.duration, live=args.live,
                                  pace=pace, log_writer=recorder.writer(LogProcess), **wires)
    except live_errors(args.live) as exc:
        raise UsageError(f"--live: {exc}") from None
    run = recorder.run_data(route=mission.route)
    summary = summarize(run)
    if args.faults:
        summary["faults"] = faults
    summary["alarms"] = alarm_events(run)
    summary["wall_seconds"] = result.wall_seconds
    summary["speedup"] = result.run_seconds / result.wall_seconds if result.wall_seconds else None
    summary["rejected_sentences"] = result.rejected
    summary["sentences"] = result.sentences
    summary["plausibility"] = result.plausibility
    summary["no_usable_fix"] = result.no_fix_reason
    return result, summary, run


def print_sim_report(summary: dict) -> None:
    """Table 7 and the alarms of `hil sim` (the line of times and plots follows once they exist)."""
    from hil.report.run_report import format_report

    print(format_report(summary))
    if summary["alarms"]:
        print("\nalarms and failsafe actions:")
        for entry in summary["alarms"]:
            print(f"  {entry['t_s']:9.2f} s  {entry['name']}: {entry['message']}")


def live_errors(live: tuple[str, int] | None) -> tuple[type[Exception], ...]:
    """What a run watched live raises when its server cannot start (hil.log.live.LiveError); a run
    not watched raises none and imports no foxglove."""
    if live is None:
        return ()
    from hil.log.live import LiveError

    return (LiveError,)


def check_autopilot(args: argparse.Namespace, mission) -> bool:
    """True to sail with the firmware in the loop (--autopilot ardupilot); UsageError (one line)
    without ARDUPILOT_SITL, for a firmware controller without the firmware, or for options the
    firmware's own pace excludes."""
    from hil.config.mission import FIRMWARE_CONTROLLERS

    if args.autopilot != "ardupilot":
        if mission.controller in FIRMWARE_CONTROLLERS:
            raise UsageError(f"controller {mission.controller!r} is the firmware's own navigation: "
                             "it needs --autopilot ardupilot")
        return False
    from sim.sitl.firmware import FirmwareNotFound, firmware_path

    try:
        firmware_path()
    except FirmwareNotFound as exc:
        raise UsageError(f"--autopilot ardupilot: {exc}") from None
    for option in ("live", "pace"):
        if getattr(args, option) is not None:
            raise UsageError(f"--{option} cannot be used with --autopilot ardupilot (the firmware "
                             "sets the pace)")
    return True


def run_with_firmware(mission, log_path: Path, duration_s: float | None, options: dict):
    """The lockstep with the firmware in the loop (hil.run.sitl_lockstep, or hil.run.sitl_auto for
    the firmware's own navigation), options as theirs (wires, log_writer); a firmware failure is
    one line."""
    from hil.config.mission import FIRMWARE_CONTROLLERS
    from hil.run.sitl_lockstep import run_sitl_lockstep
    from hil.run.sitl_session import FirmwareError

    sail = run_sitl_lockstep
    if mission.controller in FIRMWARE_CONTROLLERS:
        from hil.run.sitl_auto import run_sitl_auto
        sail = run_sitl_auto
    try:
        return sail(mission, log_path, duration_s=duration_s, **options)
    except FirmwareError as exc:
        raise UsageError(f"--autopilot ardupilot: {exc}") from None


def warn_route_problems(mission) -> None:
    """What `hil mission check` would say of the mission, as warnings before it is sailed."""
    from hil.config.mission import route_problems

    for problem in route_problems(mission):
        print(f"hil: warning: mission {mission.name}: {problem.text} ({problem.level} of "
              "`hil mission check`)", file=sys.stderr)


def cmd_report(args: argparse.Namespace) -> int:
    input_file(args.log)  # a missing log before the imports
    from hil.log.loginfo import check_complete
    from hil.report.plot_process import PlotProcess, plot_paths
    from hil.report.run_report import format_report, load_run, summarize

    start = time.perf_counter()
    check_complete(args.log)
    if not args.no_plots:
        for path in plot_paths(Path(args.log)):
            check_output_file(path, "plot")
    with ExitStack() as stack:
        # matplotlib is imported in the figures' process while this one reads the log (one pass)
        plotter = None if args.no_plots else stack.enter_context(PlotProcess(route_from_log=True))
        run = load_run(args.log)
        summary = summarize(run)
        drawing = plotter is not None and summary["indices"] is not None
        if drawing:
            plotter.draw(run)
        plots, failures = plotter.wait() if drawing else ([], [])
    summary["plots"] = [str(p) for p in plots]
    if failures:
        summary["plot_errors"] = failures
    summary["wall_seconds"] = time.perf_counter() - start
    print(json.dumps(summary) if args.json else format_report(summary))
    for failure in failures:
        print(f"hil: error: {failure}", file=sys.stderr)
    return EXIT_NO_FIX if summary.get("missing") else EXIT_PLOT_FAILED if failures else 0


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``sim`` and ``report`` to the `hil` command's subparsers."""
    sim = commands.add_parser("sim", help="sail a mission on the simulated boat in lockstep")
    sim.add_argument("mission", nargs="?", help="mission TOML (default: the bundled silm-3leg)")
    sim.add_argument("--controller", choices=("lqg", "pdpi", "track-pilot", "ardupilot-auto"),
                     help="override the mission's controller (ardupilot-auto: the firmware's own "
                          "navigation in AUTO, with --autopilot ardupilot)")
    sim.add_argument("--autopilot", choices=("standin", "ardupilot"), default="standin",
                     help="the autopilot board: the stand-in vehicle (default) or ArduPilot Rover "
                          "SITL in the loop (the binary named by ARDUPILOT_SITL; docs/ardupilot.md)")
    sim.add_argument("--duration", type=positive_seconds, help="stop after S simulated seconds")
    sim.add_argument("--json", action="store_true", help="print one JSON summary object")
    sim.add_argument("--log", help="log path (default: logs/<mission>-<UTC time>.mcap)")
    sim.add_argument("--logs-dir", default="logs", help="directory for logs (default: logs)")
    sim.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    sim.add_argument("--faults", metavar="FILE", help="inject the faults of this TOML file "
                                                     "([[fault]] entries, docs/faults.md)")
    sim.add_argument("--live", nargs="?", const=live_address(LIVE_DEFAULT), type=live_address,
                     metavar="[HOST:]PORT",
                     help="serve the log's channels live over the Foxglove WebSocket protocol "
                          f"(default {LIVE_DEFAULT}) and pace the run (--pace, default 1)")
    sim.add_argument("--pace", type=positive, metavar="F",
                     help="run at F times real time (default: as fast as possible; 1 with --live)")
    sim.set_defaults(func=cmd_sim)

    report = commands.add_parser("report", help="quality indices and plots of a recorded log")
    report.add_argument("log", help="an MCAP log of a gateway run")
    report.add_argument("--json", action="store_true", help="print one JSON summary object")
    report.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    report.set_defaults(func=cmd_report)
