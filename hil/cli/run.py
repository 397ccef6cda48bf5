"""The real-time subcommands of `hil`: ``run`` (the boat, or the stand-ins over their real endpoints)
and ``devices`` (the stand-ins alone). Registered by hil.cli.main.build_parser.

- ``hil run MISSION --devices boat.toml`` sails on the boat's devices, after ``hil preflight``'s
  checks (hil.run.preflight; the table on stderr): a blocker refuses the run with exit status 4
  unless ``--no-preflight``.
- ``hil run [MISSION] --sim`` starts ``hil devices`` as a subprocess (its own interpreter, so the
  simulated plant never competes with the loop for the GIL) on two ptys with stable symlinks and a
  UDP MAVLink port in a temporary directory, writes the matching devices file there, and connects
  to them exactly as on the boat. The stand-in writes the simulated truth to ``<log>-truth.mcap``
  beside the gateway's log; the summary's ``indices_truth`` come from it. The stand-ins' boat sails
  from their start, so the preflight, which would hold the gateway back for its 3 s while the boat
  drifts without commands (and shift every fault time), runs only with ``--preflight``.
- ``hil devices [MISSION] [--devices FILE] [--only dgps,gyro,actuators]`` serves the stand-ins a
  devices file names (or ptys and udpin:127.0.0.1:14550) and prints where they are.

All take ``--duration S`` and ``--json``. ``run --json`` prints the summary object of ``hil sim``
(hil.report.run_report.summarize of the written log) with the loop's statistics added; ``devices --json``
prints JSON lines: one ``{"ready": true, ...}`` object when the endpoints are up, one
``{"summary": ...}`` object at the end.
"""
from __future__ import annotations

import argparse
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hil.cli.common import EXIT_NO_FIX

if TYPE_CHECKING:
    from hil.run.result import RunResult

STANDIN_READY_TIMEOUT_S = 30.0
"""Longest wait for the stand-in subprocess to open its endpoints (interpreter start included)."""
FIRMWARE_READY_TIMEOUT_S = 300.0
"""With --autopilot ardupilot: the firmware's start (its EKF takes about 41 s of real time)."""
STANDIN_STOP_TIMEOUT_S = 10.0
STANDIN_BAUD = 38400
EXIT_SIGNAL_BASE = 128
EXIT_LOG_FAILED = 5
"""``hil run``'s status when writing the log failed (disk full, an I/O error): the run went on and
ended with its summary; what reached the disk is left for ``hil log recover``."""
DEVICE_NAMES = ("dgps", "gyro", "actuators")
"""hil.config.devices.DEVICE_NAMES: not imported, so that the parser imports no driver (pymavlink);
tests/test_cli_startup.py checks that the two agree."""


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``run`` and ``devices`` to the `hil` command's subparsers."""
    from hil.cli.common import LIVE_DEFAULT, live_address, positive_seconds

    run = commands.add_parser("run", help="sail a mission in real time on devices or stand-ins")
    run.add_argument("mission", nargs="?", help="mission TOML (with --sim default: silm-3leg)")
    source = run.add_mutually_exclusive_group()
    source.add_argument("--devices", help="devices TOML: the boat's endpoints and calibration")
    source.add_argument("--sim", action="store_true",
                        help="start the stand-in devices and connect to them over their endpoints")
    run.add_argument("--duration", type=positive_seconds, help="stop cleanly after S seconds")
    run.add_argument("--json", action="store_true", help="print one JSON summary object")
    run.add_argument("--log", help="log path (default: logs/<mission>-<UTC time>.mcap)")
    run.add_argument("--logs-dir", default="logs", help="directory for logs (default: logs)")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    run.add_argument("--no-status", action="store_true", help="no live status line on stderr")
    run.add_argument("--no-preflight", action="store_true",
                     help="start even when a preflight check is a blocker (see hil preflight)")
    run.add_argument("--preflight", action="store_true",
                     help="with --sim: check the stand-ins first too (their boat drifts meanwhile)")
    run.add_argument("--faults", metavar="FILE",
                     help="with --sim: the stand-ins inject the faults of this TOML file")
    run.add_argument("--autopilot", choices=("standin", "ardupilot"), default="standin",
                     help="with --sim: the actuator board, the stand-in vehicle (default) or ArduPilot "
                          "Rover SITL on the stand-ins' plant (ARDUPILOT_SITL; docs/ardupilot.md)")
    run.add_argument("--live", nargs="?", const=live_address(LIVE_DEFAULT), type=live_address,
                     metavar="[HOST:]PORT",
                     help="serve the log's channels live over the Foxglove WebSocket protocol "
                          f"(default {LIVE_DEFAULT}: loopback unless a host is given)")
    run.set_defaults(func=cmd_run, parser=run)

    devices = commands.add_parser("devices", help="the simulated boat's devices in real time")
    devices.add_argument("mission", nargs="?", help="mission TOML (default: the bundled silm-3leg)")
    devices.add_argument("--devices", help="serve the endpoints this devices file names")
    devices.add_argument("--only", type=_device_names, default=DEVICE_NAMES,
                         help="comma-separated subset of dgps,gyro,actuators to serve")
    devices.add_argument("--truth-log", help="write the simulated truth to this MCAP file")
    devices.add_argument("--duration", type=positive_seconds, help="stop after S seconds")
    devices.add_argument("--json", action="store_true", help="print JSON lines (ready, summary)")
    devices.add_argument("--faults", metavar="FILE", help="inject the faults of this TOML file")
    devices.add_argument("--autopilot", choices=("standin", "ardupilot"), default="standin",
                         help="ardupilot: ArduPilot Rover SITL steps the plant and is the board "
                              "(the DGPS and gyro stand-ins read its plant)")
    devices.add_argument("--until-stdin-closes", action="store_true",
                         help="also stop when standard input closes (a parent process ended)")
    devices.set_defaults(func=cmd_devices, parser=devices)


def _device_names(text: str) -> tuple[str, ...]:
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    unknown = [name for name in names if name not in DEVICE_NAMES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"expected names from {','.join(DEVICE_NAMES)}, got {text!r}")
    return names


# --- hil run -----------------------------------------------------------------------------------

def cmd_run(args: argparse.Namespace) -> int:
    from hil.cli.common import check_output_dir, check_output_file, default_log_path
    from hil.config.devices import load_devices
    from hil.config.mission import load_mission

    if not args.sim and not args.devices:
        args.parser.error("give --devices FILE (the boat) or --sim (the stand-in devices)")
    if args.devices and not args.mission:
        args.parser.error("MISSION is required with --devices")
    if args.faults and not args.sim:
        args.parser.error("--faults needs --sim (faults are injected by the stand-in devices)")
    mission = load_mission(args.mission)
    check_run_autopilot(args, mission)
    if args.faults:
        from hil.config.faults import load_faults
        load_faults(args.faults)  # a bad file: one line and status 2 here, not in the stand-in
    devices = load_devices(args.devices) if args.devices else None
    log_path = (check_output_file(args.log, "--log") if args.log else
                default_log_path(mission.name, check_output_dir(args.logs_dir, "--logs-dir")))
    wall_start = time.perf_counter()
    standins = truth_log = None
    try:
        metadata = {}
        if args.sim:
            truth_log = log_path.with_name(log_path.stem + "-truth.mcap")
            print("hil: starting the stand-in devices ...", file=sys.stderr, flush=True)
            try:
                standins = StandinProcess(mission, truth_log, args.duration, args.faults,
                                          args.autopilot)
            except RuntimeError as exc:
                print(f"hil: error: {exc}", file=sys.stderr)
                return 1
            devices = load_devices(standins.devices_path)
            metadata["standins"] = {"truth_log": str(truth_log),
                                    "served": json.dumps(standins.served)}
        if (args.preflight or not args.sim) and not args.no_preflight:
            refused = preflight_before_run(mission, devices, log_path, args.duration)
            if refused is not None:
                return refused
        result, live_port = sail(args, mission, devices, log_path, metadata)
    finally:
        standin_summary = standins.close() if standins is not None else None
    return finish_run(args, result, truth_log, live_port, standin_summary, wall_start)


def check_run_autopilot(args: argparse.Namespace, mission: Any) -> None:
    """--autopilot ardupilot needs --sim and ARDUPILOT_SITL; the firmware's own navigation runs in
    lockstep only (`hil sim --autopilot ardupilot`). UsageError, one line, otherwise."""
    from hil.cli.common import UsageError
    from hil.config.mission import FIRMWARE_CONTROLLERS

    if mission.controller in FIRMWARE_CONTROLLERS:
        raise UsageError(f"controller {mission.controller!r} is the firmware's own navigation: sail it "
                         "with `hil sim --autopilot ardupilot`")
    if args.autopilot != "ardupilot":
        return
    if not args.sim:
        args.parser.error("--autopilot ardupilot needs --sim (the firmware on the stand-ins' plant)")
    from sim.sitl.firmware import FirmwareNotFound, firmware_path

    try:
        firmware_path()
    except FirmwareNotFound as exc:
        raise UsageError(f"--autopilot ardupilot: {exc}") from None


def preflight_before_run(mission: Any, devices: Any, log_path: Path,
                         duration_s: float | None) -> int | None:
    """hil preflight's checks, the table on stderr; the exit status when a blocker refuses the
    run (None: sail)."""
    from hil.cli.preflight import run_preflight
    from hil.run.preflight import LISTEN_S

    print(f"hil: preflight: listening to the devices for {LISTEN_S:g} s ...", file=sys.stderr,
          flush=True)
    status = run_preflight(mission, devices, log_path.parent, duration_s, LISTEN_S, out=sys.stderr)
    if status:
        print("hil: not starting: a preflight check is a blocker (see above; --no-preflight "
              "to start anyway)", file=sys.stderr, flush=True)
        return status
    return None


def sail(args: argparse.Namespace, mission: Any, devices: Any, log_path: Path,
         metadata: dict[str, dict[str, str]]) -> tuple[RunResult, int | None]:
    """The real-time run with its status line and signals; the result and the live view's port."""
    from hil.cli.common import UsageError
    from hil.log.live import LiveError
    from hil.run.boat import BoatRun
    from hil.run.signals import acknowledge_on_signal, stop_on_signals

    status = sys.stderr if sys.stderr.isatty() and not args.no_status else None
    keys = sys.stdin if status is not None and sys.stdin.isatty() else None
    boat = BoatRun(mission, devices, log_path, mode="hil-sim" if args.sim else "boat",
                   status=status, metadata=metadata, keys=keys, live=args.live,
                   notices=sys.stderr)
    with stop_on_signals(boat.stop), acknowledge_on_signal(boat.acknowledge):
        try:
            return boat.run(args.duration), boat.live_port
        except LiveError as exc:
            raise UsageError(f"--live: {exc}") from None


def finish_run(args: argparse.Namespace, result: RunResult, truth_log: Path | None,
               live_port: int | None, standin_summary: dict[str, Any] | None,
               wall_start: float) -> int:
    """Print the summary; the exit status (a signal's, log failed, no fix, or 0)."""
    summary = run_summary(result, truth_log, args.no_plots)
    summary["wall_seconds"] = time.perf_counter() - wall_start
    if args.live is not None:
        summary["live"] = {"host": args.live[0], "port": live_port}
    if standin_summary is not None:
        summary["standins"] = standin_summary
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_run(summary))
    signum = getattr(signal, result.stopped_by, None)
    if isinstance(signum, signal.Signals):
        return EXIT_SIGNAL_BASE + int(signum)
    if result.log_failure:
        return EXIT_LOG_FAILED
    return EXIT_NO_FIX if result.no_fix_reason else 0


def run_summary(result: RunResult, truth_log: Path | None, no_plots: bool) -> dict[str, Any]:
    """hil sim's summary object of the written log, plus the loop's statistics."""
    from hil.log.mcaplog import LogError
    from hil.report.plots import write_plots
    from hil.report.run_report import alarm_events, load_run, summarize

    try:
        run = load_run(result.log_path)
    except (LogError, OSError, ValueError) as exc:  # a failed disk: the log is cut or missing
        return unreadable_log_summary(result, truth_log, exc)
    if truth_log is not None and truth_log.exists():
        attach_truth(run, truth_log)
    try:
        summary = summarize(run)
    except LogError as exc:  # stopped before the route was sailed: no indices to report
        summary = {"log": str(result.log_path), "mission": run.metadata.get("mission", {}).get("name"),
                   "indices": None, "error": str(exc)}
    summary["plots"] = [] if no_plots or summary.get("indices") is None else [
        str(p) for p in write_plots(run)]
    summary["rejected_sentences"] = result.rejected
    summary["sentences"] = result.sentences
    summary["plausibility"] = result.plausibility
    summary["no_usable_fix"] = result.no_fix_reason
    summary["alarms"] = alarm_events(run)
    summary["stopped_by"] = result.stopped_by
    summary["truth_log"] = str(truth_log) if truth_log is not None else None
    summary["log_failure"] = result.log_failure
    summary["loop"] = loop_summary(result)
    return summary


def loop_summary(result: RunResult) -> dict[str, Any]:
    return {"ticks": result.ticks, "overruns": result.overruns,
            "skipped_deadlines": result.skipped_deadlines,
            "max_latency_s": result.max_latency_s, "max_exec_s": result.max_exec_s,
            "dropped_records": result.dropped_records, "restamped": result.restamped,
            "scheduling": result.scheduling}


def unreadable_log_summary(result: RunResult, truth_log: Path | None,
                           exc: Exception) -> dict[str, Any]:
    """The summary of a run whose log cannot be read back (writing it failed): the run's own
    figures, and how to recover what reached the disk."""
    return {"log": str(result.log_path), "indices": None, "plots": [],
            "error": f"{exc}; recover what reached the disk with "
                     f"`hil log recover {result.log_path}`",
            "rejected_sentences": result.rejected, "sentences": result.sentences,
            "plausibility": result.plausibility, "no_usable_fix": result.no_fix_reason,
            "alarms": [], "stopped_by": result.stopped_by, "log_failure": result.log_failure,
            "truth_log": str(truth_log) if truth_log is not None else None,
            "loop": loop_summary(result)}


def attach_truth(run: Any, truth_log: Path) -> None:
    """Put the stand-in's /sim/truth into a gateway run's signals, on the run's time axis.

    Both logs map the machine's monotonic clock to epoch time (hil.run.boat.epoch_ns_at), so a truth
    log time and a gateway log time are the same instant to within microseconds.
    """
    import numpy as np

    from hil.log.mcaplog import read_messages

    t0_ns = next(t for _topic, t, _message in read_messages(run.path, ["/control"]))
    rows = [(t, message) for _topic, t, message in read_messages(truth_log, ["/sim/truth"])]
    if not rows:
        return
    columns = {"t_s": np.array([(t - t0_ns) * 1e-9 for t, _ in rows])}
    for name in rows[0][1]:
        columns[name] = np.array([message[name] for _, message in rows], dtype=float)
    run.signals["/sim/truth"] = columns


def format_run(summary: dict[str, Any]) -> str:
    from hil.report.run_report import format_report

    loop = summary["loop"]
    head = (format_report(summary) if summary.get("indices") is not None
            else f"log: {summary['log']}\n{summary.get('error') or summary.get('missing', '')}")
    if summary.get("alarms"):
        head += "\n\nalarms and failsafe actions:\n" + "\n".join(
            f"  {entry['t_s']:9.2f} s  {entry['name']}: {entry['message']}"
            for entry in summary["alarms"])
    if summary.get("log_failure"):
        head += f"\n\nlog failure: {summary['log_failure']}"
    return (f"{head}\n\nstopped by {summary['stopped_by']}; {loop['ticks']} ticks, "
            f"{loop['overruns']} overruns, max lateness {loop['max_latency_s'] * 1e3:.2f} ms, "
            f"max execution {loop['max_exec_s'] * 1e3:.2f} ms, {loop['dropped_records']} log "
            f"records dropped; {loop['scheduling']}"
            + (f"\n{summary['no_usable_fix']}" if summary.get("no_usable_fix") else ""))


class StandinProcess:
    """``hil devices`` in a subprocess serving two ptys (stable symlinks) and a UDP MAVLink port in a
    temporary directory, with the devices file that reaches them (``devices_path``).

    It runs in a session of its own, so a Ctrl-C meant for the gateway does not stop the boat before
    the gateway has commanded midships and stop; close() then ends it with SIGTERM. It also stops
    when its standard input closes, so it never outlives a gateway that was killed.
    """

    def __init__(self, mission: Any, truth_log: Path, duration_s: float | None,
                 faults: str | None = None, autopilot: str = "standin") -> None:
        from hil.base.own_process import module_command
        from hil.config.devices import devices_toml

        self.workdir = Path(tempfile.mkdtemp(prefix="hil-sim-"))
        port = _free_udp_port()
        self.devices_path = self.workdir / "devices.toml"
        self.devices_path.write_text(devices_toml(
            dgps=f"{self.workdir / 'dgps'}?baud={STANDIN_BAUD}",
            gyro=f"{self.workdir / 'gyro'}?baud={STANDIN_BAUD}",
            actuators=f"udpout:127.0.0.1:{port}",
            comment="written by `hil run --sim`: the stand-in devices' endpoints"))
        command, env = module_command("hil.cli", "devices", str(mission.source_path),
                                      "--devices", str(self.devices_path), "--truth-log",
                                      str(truth_log), "--json", "--until-stdin-closes")
        if faults is not None:
            command += ["--faults", str(Path(faults).resolve())]
        if duration_s is not None:  # a safety net only: close() ends it first
            command += ["--duration", repr(duration_s + 60.0)]
        if autopilot == "ardupilot":  # the firmware boots and its EKF converges in real time first
            command += ["--autopilot", "ardupilot"]
        self._process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         text=True, env=env, start_new_session=True)
        try:
            ready = self._read_line(STANDIN_READY_TIMEOUT_S if autopilot == "standin"
                                    else FIRMWARE_READY_TIMEOUT_S)
            if not ready.get("ready"):
                raise RuntimeError(f"stand-in devices did not start: {ready}")
        except BaseException:
            self.close()
            raise
        self.served: dict[str, Any] = ready["served"]
        if autopilot == "ardupilot":  # the firmware's port is known only now
            self.devices_path.write_text(ready["gateway_devices_toml"])

    def _read_line(self, timeout_s: float) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        stream = self._process.stdout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise RuntimeError(f"stand-in devices not ready within {timeout_s:g} s")
            readable, _, _ = select.select([stream], [], [], remaining)
            if readable:
                line = stream.readline()
                if not line:
                    code = self._process.wait(STANDIN_STOP_TIMEOUT_S)
                    raise RuntimeError(f"stand-in devices exited with status {code} before ready")
                if line.strip():
                    return json.loads(line)

    def close(self) -> dict[str, Any] | None:
        """SIGTERM, wait, and return the stand-in's summary (None if it gave none)."""
        process = self._process
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
        try:
            out, _ = process.communicate(timeout=STANDIN_STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            out, _ = process.communicate()
        shutil.rmtree(self.workdir, ignore_errors=True)
        for line in reversed((out or "").splitlines()):
            if line.startswith("{"):
                return json.loads(line).get("summary")
        return None


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# --- hil devices -------------------------------------------------------------------------------

def cmd_devices(args: argparse.Namespace) -> int:
    from hil.cli.common import input_file, mission_file

    mission_file(args.mission)  # missing files, in the order they are read, before the imports
    if args.devices:
        input_file(args.devices)
    from hil.config.devices import load_devices
    from hil.config.mission import load_mission
    from hil.run.signals import stop_on_signals
    from hil.run.standins import StandinDevices, default_plan, plan_from_devices

    mission = load_mission(args.mission)
    only = args.only if args.autopilot == "standin" else tuple(n for n in args.only if n != "actuators")
    plan = (plan_from_devices(load_devices(args.devices), only) if args.devices
            else default_plan(only))
    faults = None
    if args.faults:
        from hil.config.faults import load_faults
        from hil.run.faults import FaultInjector
        faults = FaultInjector(load_faults(args.faults), mission.frame)
    if args.autopilot == "ardupilot":
        return firmware_devices(args, mission, plan, faults)
    standins = StandinDevices(mission, plan, truth_log=args.truth_log, faults=faults)
    try:
        served = standins.start()
        gateway_toml = None if args.devices else _gateway_devices_text(served)
        if args.json:
            print(json.dumps({"ready": True, "served": served, "gateway_devices_toml": gateway_toml}),
                  flush=True)
        else:
            print(format_served(served, gateway_toml), flush=True)
        if args.until_stdin_closes:
            threading.Thread(target=_stop_at_eof, args=(standins,), daemon=True).start()
        with stop_on_signals(lambda _name: standins.stop()):
            standins.run(args.duration)
    finally:
        summary = standins.close()
    print(json.dumps({"summary": summary}) if args.json else format_standin_summary(summary),
          flush=True)
    return 0


def firmware_devices(args: argparse.Namespace, mission: Any, plan: Any, faults: Any) -> int:
    """``hil devices --autopilot ardupilot``: the DGPS and gyro stand-ins on the plant ArduPilot SITL
    steps in real time (hil.run.sitl_standins); ready once the firmware is armed in MANUAL."""
    from hil.cli.common import UsageError
    from hil.run.signals import stop_on_signals
    from hil.run.sitl_session import FirmwareError
    from hil.run.sitl_standins import FirmwareStandins
    from sim.sitl.firmware import FirmwareNotFound

    workdir = Path(tempfile.mkdtemp(prefix="hil-devices-sitl-"))
    try:
        standins = FirmwareStandins(mission, plan, workdir, truth_log=args.truth_log, faults=faults)
    except FirmwareNotFound as exc:
        raise UsageError(f"--autopilot ardupilot: {exc}") from None
    if args.until_stdin_closes:  # from the start: the firmware's start takes its 42 s
        threading.Thread(target=_stop_at_eof, args=(standins,), daemon=True).start()
    try:
        with stop_on_signals(lambda _name: standins.stop()):
            served = standins.start()
            gateway_toml = standins.gateway_devices_toml()
            print(json.dumps({"ready": True, "served": served, "gateway_devices_toml": gateway_toml})
                  if args.json else format_served(served, gateway_toml), flush=True)
            standins.run(args.duration)
    except FirmwareError as exc:
        print(f"hil: error: {exc}", file=sys.stderr)
        return 1
    finally:
        summary = standins.close()
        shutil.rmtree(workdir, ignore_errors=True)
    print(json.dumps({"summary": summary}) if args.json else
          f"sailed {summary['plant_seconds']:.1f} s on ArduPilot SITL instance {summary['sitl_instance']}",
          flush=True)
    return 0


def _stop_at_eof(standins: Any) -> None:
    try:
        while os.read(sys.stdin.fileno(), 4096):
            pass
    except OSError:
        pass
    standins.stop()


def _gateway_devices_text(served: dict[str, Any]) -> str | None:
    from hil.config.devices import devices_toml

    if not all(name in served for name in DEVICE_NAMES):
        return None
    return devices_toml(served["dgps"]["gateway_endpoint"], served["gyro"]["gateway_endpoint"],
                        served["actuators"]["gateway_endpoint"])


def format_served(served: dict[str, Any], gateway_toml: str | None) -> str:
    lines = []
    for name, entry in served.items():
        if entry["kind"] == "pty":
            link = f" (link {entry['link']})" if entry.get("link") else ""
            lines.append(f"{name}: {entry['path']}{link} at {entry['baud']} baud, "
                         f"{entry['bytes_per_s']:.0f} of {entry['budget_bytes_per_s']:.0f} bytes/s")
        elif entry["kind"] == "udpout":
            lines.append(f"{name}: UDP datagrams to {entry['endpoint']}, "
                         f"{entry['bytes_per_s']:.0f} bytes/s")
        else:
            lines.append(f"{name}: MAVLink vehicle on {entry['endpoint']} "
                         f"(gateway: {entry['gateway_endpoint']})")
    if gateway_toml:
        lines += ["", "devices file for `hil run MISSION --devices FILE`:", gateway_toml]
    return "\n".join(lines)


def format_standin_summary(summary: dict[str, Any]) -> str:
    streams = ", ".join(f"{name} {s['sentences']} sentences ({s['bytes_per_s']:.0f} bytes/s)"
                        for name, s in summary["streams"].items())
    return (f"sailed {summary['plant_seconds']:.1f} s; {streams or 'no NMEA streams'}; "
            f"{summary['commands']} actuator commands taken")
