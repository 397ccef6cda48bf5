"""`hil replay LOG --mode gateway|sim|wire`, `hil log info LOG`, `hil log events LOG` and `hil log
recover LOG`: the replay and log subcommands.

``register(subparsers)`` adds them to the `hil` parser (hil/cli/main.py). Errors are ConfigError or
LogError, which the CLI prints as one line with exit status 2.

JSON of ``--mode gateway``: "identical", "max_rudder_difference_deg", "max_propeller_difference",
"log" (the new log of the replayed outputs), "recorded_log", "ticks", "wall_seconds", "speedup",
"controller" {"recorded", "replayed"}, "comparison" {"recorded": indices, "replayed": indices,
"rudder": {rms_difference_deg, correlation}}: the quality indices of hil.report.run_report (Table 7) of the
recorded run and of the replayed outputs, both on the same recorded sensor data (so with another
controller the indices of the state are the recorded boat's, and δ_E and the rudder comparison
show what the other controller would have commanded).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hil.cli.common import check_output_file, input_file, non_negative, positive
from hil.config.strict_toml import ConfigError

MODES = ("gateway", "sim", "wire")
LINEARIZED = "linearized"
"""--nomoto's name for the simulator's own linearized Nomoto model (hil.replay.sim.linearized_nomoto)."""


def _progress(args: argparse.Namespace, label: str):
    from hil.log.loginfo import ProgressBar
    return None if args.no_progress else ProgressBar(label)


def _output_path(args: argparse.Namespace, suffix: str) -> Path:
    """The replay's log, checked writable (hil.cli.common.check_output_file)."""
    if args.out:
        return check_output_file(args.out, "--out")
    log = Path(args.log)
    return check_output_file(log.with_name(f"{log.stem}-replay-{suffix}.mcap"), "replay log")


def _mission(args: argparse.Namespace, recorded):
    """The configuration to replay with: --mission (else the recorded one), then --controller."""
    from hil.config.mission import load_mission
    mission = load_mission(args.mission) if args.mission else recorded
    if args.controller:
        mission = mission.with_controller(args.controller)
    return mission


def _indices(path: Path) -> dict | None:
    from hil.log.mcaplog import LogError
    from hil.report.run_report import load_run, quality_indices
    try:
        return quality_indices(load_run(path))
    except LogError:  # e.g. the route was never sailed in the recorded span
        return None


def gateway_report(recorded, result, mission) -> dict:
    """The JSON object of --mode gateway (module docstring)."""
    import numpy as np

    recorded_rudder = np.array([c[0] for c in recorded.recorded_commands])
    replayed_rudder = np.array([c[0] for c in result.replayed_commands])
    n = min(recorded_rudder.size, replayed_rudder.size)
    difference = replayed_rudder[:n] - recorded_rudder[:n]
    spread = recorded_rudder[:n].std() * replayed_rudder[:n].std()
    correlation = (float(np.corrcoef(recorded_rudder[:n], replayed_rudder[:n])[0, 1])
                   if n > 1 and spread > 0 else None)
    sim_seconds = (recorded.tick_ns[-1] - recorded.tick_ns[0]) / 1e9
    return {
        "identical": result.identical,
        "max_rudder_difference_deg": result.max_rudder_difference_deg,
        "max_propeller_difference": result.max_propeller_difference,
        "log": str(result.log_path), "recorded_log": str(recorded.path), "mode": "gateway",
        "ticks": result.ticks, "wall_seconds": result.wall_seconds,
        "speedup": sim_seconds / result.wall_seconds if result.wall_seconds > 0 else None,
        "controller": {"recorded": recorded.mission.controller, "replayed": mission.controller},
        "comparison": {
            "recorded": _indices(recorded.path), "replayed": _indices(result.log_path),
            "rudder": {"rms_difference_deg": float(np.sqrt(np.mean(difference ** 2))) if n else 0.0,
                       "correlation": correlation}},
    }


def format_gateway_report(report: dict) -> str:
    controllers = report["controller"]
    lines = [f"replayed {report['recorded_log']} ({report['ticks']} ticks, "
             f"{report['wall_seconds']:.2f} s wall, {report['speedup'] or 0:.0f}x real time)",
             f"controller: recorded {controllers['recorded']}, replayed {controllers['replayed']}",
             f"identical: {'yes' if report['identical'] else 'no'}; largest difference: rudder "
             f"{report['max_rudder_difference_deg']:.4g} deg, propeller "
             f"{report['max_propeller_difference']:.4g}",
             f"new log: {report['log']}", "",
             f"{'':10}{'v_E m/s':>10}{'r_E deg/s':>11}{'psi_E deg':>11}{'e_yE m':>9}{'delta_E deg':>13}"]
    for label in ("recorded", "replayed"):
        i = report["comparison"][label]
        lines.append(f"{label:10}" + ("  (route not sailed)" if i is None else
                     f"{i['v_E']:10.4f}{i['r_E']:11.4f}{i['psi_E']:11.4f}{i['e_yE']:9.4f}"
                     f"{i['delta_E']:13.4f}"))
    rudder = report["comparison"]["rudder"]
    corr = rudder["correlation"]
    lines.append(f"rudder command: RMS difference {rudder['rms_difference_deg']:.3f} deg, "
                 f"correlation {'-' if corr is None else f'{corr:.3f}'}")
    return "\n".join(lines)


def cmd_replay_gateway(args: argparse.Namespace) -> dict:
    input_file(args.log)  # a missing log before the imports
    from hil.replay.gateway import load_recorded, replay_gateway

    recorded = load_recorded(args.log)
    mission = _mission(args, recorded.mission)
    bar = _progress(args, "replay")
    try:
        result = replay_gateway(recorded, _output_path(args, "gateway"), mission=mission, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    report = gateway_report(recorded, result, mission)
    return report


def format_sim_report(report: dict) -> str:
    lines = [f"re-simulated {report['log']} ({report['loop']} loop, plant {report['plant']}, "
             f"initial state from {report['initial_state_from']}, {report['sim_seconds']:.1f} s "
             f"in {report['wall_seconds']:.2f} s wall)"]
    if report.get("nomoto"):
        lines.append(f"Nomoto: {report['nomoto']}")
    lines += ["", f"{'against':10}{'track fit %':>12}{'max m':>9}{'heading fit %':>15}{'max deg':>9}"
                  f"{'r fit %':>9}{'max deg/s':>11}"]
    for name, c in report["comparison"].items():
        lines.append(f"{name:10}{c['track']['fit_percent']:12.2f}{c['track']['max_deviation_m']:9.3f}"
                     f"{c['heading']['fit_percent']:15.2f}{c['heading']['max_deviation_deg']:9.3f}"
                     f"{c['yaw_rate']['fit_percent']:9.2f}{c['yaw_rate']['max_deviation_deg_s']:11.4f}")
    if report["plots"]:
        lines.append(f"plots: {', '.join(report['plots'])}")
    return "\n".join(lines)


def cmd_replay_sim(args: argparse.Namespace) -> dict:
    if args.nomoto and args.plant != "nomoto":
        raise ConfigError("--nomoto", "", "needs --plant nomoto")
    if args.plant == "nomoto" and not args.nomoto and args.loop == "open":
        raise ConfigError("--plant nomoto", "", "needs --nomoto ID.json (as printed by `hil "
                          "identify --json`) or --nomoto linearized (the simulator's model)")
    input_file(args.log)  # the options and a missing log before the imports
    from hil.replay.sim import load_signals, nomoto_from_json, replay_sim

    signals = load_signals(args.log)
    mission = _mission(args, signals.mission)
    nomoto = None
    if args.nomoto == LINEARIZED:
        from hil.replay.sim import linearized_nomoto
        nomoto = linearized_nomoto(signals.mission, args.order)
    elif args.nomoto:
        nomoto = nomoto_from_json(args.nomoto)
    bar = _progress(args, "re-simulate")
    try:
        result = replay_sim(signals, _output_path(args, "sim"), loop=args.loop, plant=args.plant,
                            mission=mission, nomoto=nomoto, plots=not args.no_plots, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    report = result.to_json_dict()
    report["recorded_log"] = str(signals.path)
    return report


def format_wire_report(report: dict) -> str:
    counts = ", ".join(f"{n} {source}" for source, n in report["sentences"].items())
    return (f"played {report['log']}: {counts} sentences, {report['recorded_seconds']:.1f} s "
            f"recorded in {report['wall_seconds']:.1f} s at {report['speed']:g}x; largest lateness "
            f"{1000 * report['max_late_s']:.1f} ms; {report['dropped_bytes']} bytes dropped"
            + ("" if not report["actuators"] else
               f"; actuator stand-in: {report['actuators'].get('feedback_out', 0)} feedback messages, "
               f"{report['commands_received']} commands received")
            + (" (stopped)" if report["stopped"] else ""))


def cmd_replay_wire(args: argparse.Namespace) -> dict:
    input_file(args.log)  # a missing log before the imports
    from hil.replay.wire import WirePlayer, load_wire_recording

    recording = load_wire_recording(args.log, start_s=args.start, duration_s=args.duration)
    outputs = {"dgps": args.dgps, "gyro": args.gyro}
    try:
        player = WirePlayer(recording, outputs, speed=args.speed, actuators_url=args.actuators)
    except (OSError, ValueError) as exc:  # a device that cannot be opened, a busy port
        raise ConfigError("replay --mode wire", "", f"cannot open the outputs ({exc})") from None
    with player:
        for source, where in player.endpoints.items():
            print(f"{source}: {where}", file=sys.stderr, flush=True)
        if args.actuators:
            print(f"actuators: MAVLink stand-in on {args.actuators}", file=sys.stderr, flush=True)
        bar = _progress(args, "play")
        try:
            result = player.play(start_delay_s=args.start_delay, progress=bar)
        except KeyboardInterrupt:
            player.stop()
            raise
        finally:
            if bar is not None:
                bar.close()
    return result.to_json_dict()


def cmd_replay(args: argparse.Namespace) -> int:
    if args.mode != "sim" and (args.loop != "open" or args.plant != "blue-lady" or args.nomoto):
        raise ConfigError("replay", "--loop/--plant/--nomoto", f"apply to --mode sim, not {args.mode}")
    if args.mode == "wire" and (args.mission or args.controller):
        raise ConfigError("replay", "--mission/--controller", "do not apply to --mode wire (the "
                          "consumer at the other end has its own configuration)")
    if args.mode != "wire":
        _output_path(args, args.mode)  # the new log checked writable before the log is read
    run = {"gateway": (cmd_replay_gateway, format_gateway_report),
           "sim": (cmd_replay_sim, format_sim_report),
           "wire": (cmd_replay_wire, format_wire_report)}[args.mode]
    report = run[0](args)
    print(json.dumps(report) if args.json else run[1](report))
    return 0


def cmd_log_info(args: argparse.Namespace) -> int:
    input_file(args.log)  # a missing log before the imports
    from hil.log.loginfo import ProgressBar, format_log_info, log_info

    with ProgressBar("scan") as bar:
        info = log_info(args.log, progress=None if args.no_progress else bar)
    print(json.dumps(info.to_json_dict()) if args.json else format_log_info(info))
    return 0


def cmd_log_events(args: argparse.Namespace) -> int:
    input_file(args.log)  # a missing log before the imports
    from hil.log.events import events_json, format_events, read_events, select

    rows = select(read_events(args.log), level=args.level, pattern=args.name)
    print(json.dumps(events_json(rows)) if args.json else format_events(rows, args.log))
    return 0


def cmd_log_recover(args: argparse.Namespace) -> int:
    if args.output:
        check_output_file(args.output, "--output")
    input_file(args.log)  # a missing log before the imports
    from hil.log.recover import format_recovery, recover_log

    recovery = recover_log(args.log, args.output)
    print(json.dumps(recovery.to_json_dict()) if args.json else format_recovery(recovery))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `replay` and `log` to the `hil` command line."""
    _register_replay(subparsers)
    _register_log(subparsers)


def _register_replay(subparsers: argparse._SubParsersAction) -> None:
    replay = subparsers.add_parser("replay", help="replay a recorded log: through the gateway, "
                                   "the simulator, or onto the wire")
    replay.add_argument("log", help="an MCAP log of a gateway run")
    replay.add_argument("--mode", choices=MODES, default="gateway",
                        help="gateway: recorded sensors through the gateway step (default); sim: "
                             "re-simulate from the recorded initial state; wire: play the NMEA "
                             "(and actuator feedback) out over ptys/UDP")
    replay.add_argument("--mission", help="replay with this mission's configuration instead of the "
                                          "recorded one (gateway, sim closed loop)")
    replay.add_argument("--controller", choices=("lqg", "pdpi"), help="override the controller")
    replay.add_argument("--json", action="store_true", help="print one JSON object")
    replay.add_argument("--out", help="log of the replay (default: beside LOG, "
                                      "<LOG>-replay-<mode>.mcap)")
    replay.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    _add_sim_options(replay.add_argument_group("--mode sim"))
    _add_wire_options(replay.add_argument_group("--mode wire"))
    replay.set_defaults(func=cmd_replay)


def _add_sim_options(sim: argparse._ArgumentGroup) -> None:
    sim.add_argument("--loop", choices=("open", "closed"), default="open",
                     help="open: recorded commands drive the plant (default); closed: the "
                          "simulator with the gateway")
    sim.add_argument("--plant", choices=("blue-lady", "nomoto"), default="blue-lady",
                     help="the simulator's model (default) or a Nomoto yaw model with the "
                          "recorded surge")
    sim.add_argument("--nomoto", help="Nomoto parameters for --plant nomoto (required with it): "
                                      "JSON as printed by `hil identify --json`, or 'linearized' "
                                      "for the simulator's linearization")
    sim.add_argument("--order", type=int, choices=(1, 2), default=1,
                     help="order of the model of --nomoto linearized (default 1)")
    sim.add_argument("--no-plots", action="store_true", help="skip the PNG plot")


def _add_wire_options(wire: argparse._ArgumentGroup) -> None:
    wire.add_argument("--dgps", default="pty", help="where the DGPS sentences go: pty, pty:LINK, a "
                      "serial device, udpout://HOST:PORT (default: a new pty)")
    wire.add_argument("--gyro", default="pty", help="where the gyro sentences go (same forms; the "
                      "same value as --dgps multiplexes both onto one stream)")
    wire.add_argument("--actuators", help="serve the recorded actuator feedback from a MAVLink "
                      "stand-in on this pymavlink URL, e.g. udpin:127.0.0.1:14551")
    wire.add_argument("--speed", type=positive, default=1.0, help="N times the recorded timing "
                                                                   "(default 1)")
    wire.add_argument("--start", type=non_negative, default=0.0,
                      help="begin S seconds after the first sentence")
    wire.add_argument("--duration", type=positive, help="play only S recorded seconds")
    wire.add_argument("--start-delay", type=non_negative, default=1.0,
                      help="wait S seconds after opening the outputs, for the consumer to "
                           "connect (default 1)")


EVENT_LEVELS = ("debug", "info", "warning", "error", "fatal")
"""hil.log.events.LEVELS' names, lowest first: not imported, so that `hil --help` imports no mcap
(tests/test_cli_startup.py checks that the two agree)."""


def _register_events(log_commands: argparse._SubParsersAction) -> None:
    events = log_commands.add_parser("events", help="the events and alarms of a log as a table: "
                                                    "time, level, name, how long each alarm held, "
                                                    "message")
    events.add_argument("log", help="an MCAP log")
    events.add_argument("--level", choices=EVENT_LEVELS, metavar="L",
                        help=f"only events at level L or above ({', '.join(EVENT_LEVELS)})")
    events.add_argument("--name", metavar="PATTERN",
                        help="only events whose name matches the shell-style PATTERN "
                             "(e.g. 'alarm.*', '*cross_track*')")
    events.add_argument("--json", action="store_true", help="print one JSON array of the rows")
    events.set_defaults(func=cmd_log_events)


def _register_log(subparsers: argparse._SubParsersAction) -> None:
    log = subparsers.add_parser("log", help="inspect MCAP logs")
    # type(log): the CLI's own parser class, whose errors are one line
    log_commands = log.add_subparsers(dest="log_command", required=True, parser_class=type(log))
    info = log_commands.add_parser("info", help="topics, counts, rates, duration, gaps, software "
                                                "version and mission of a log")
    info.add_argument("log", help="an MCAP log")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    info.set_defaults(func=cmd_log_info)
    _register_events(log_commands)
    recover = log_commands.add_parser("recover", help="rebuild a readable, indexed MCAP log from "
                                                      "one cut short (a killed run): every "
                                                      "complete record kept")
    recover.add_argument("log", help="the damaged MCAP log (never written to)")
    recover.add_argument("--output", help="the recovered log (default: <LOG>-recovered.mcap)")
    recover.add_argument("--json", action="store_true", help="print one JSON object")
    recover.set_defaults(func=cmd_log_recover)
