"""The checks before a trial (``hil preflight DEVICES [MISSION]``, and ``hil run`` before it starts):
what the run's own transports and link deliver in a few seconds of listening, judged line by line.

:func:`listen` opens every device of the devices file exactly as the run does (drivers.transport
``LineReader`` for the NMEA ports, drivers.mavlink_link ``MavlinkActuatorLink`` for the actuators,
without its arm and mode requests and without a single command: it only listens, asks for the
feedback rate and, where the devices file says ``check_parameters``, reads the calibration
parameters) for :data:`LISTEN_S`, and keeps what came: the drivers' events, every line with its
arrival time, the link's state at the end. :func:`judge` decodes the lines with the run's own
intake (hil.run.intake, no second parser) and judges, each check a :class:`Check` with level
``ok``, ``warning`` or ``blocker`` and its reason:

- each NMEA port opens and is heard (blocker);
- each sentence the port is configured for (devices file ``sentences``) arrives, at an interval
  within the mission's ``[failsafe]`` timeout for position (``dgps_timeout_s``) and heading
  (``heading_timeout_s``): GGA and a heading (HDT or THS) are blockers, the others warnings;
- the fix is of a quality the mission steers on (hil.base.fix_quality, ``[failsafe]
  fix_qualities``) and inside the mission's operating area (hil.core.plausibility, the route +
  ``operating_margin_m``): blockers; the heading is valid (a THS mode the mission accepts);
- the vehicle: heartbeat (blocker), armed and in the mode the command method needs (blockers: the
  run would stop at once), the calibration parameters where checked (warning per mismatch),
  signing (with a key: no packet refused; without one: ok, unsigned), the feedback rate (at
  least half of ``feedback_rate_hz``: warning);
- free disk for the planned duration at :data:`LOG_MB_PER_HOUR`, beyond ``[failsafe]
  disk_min_free_mb`` (blocker: the run would raise ``disk.nearly_full``);
- the system clock against the GNSS time of day of the GGA/RMC (warning beyond
  :data:`CLOCK_TOLERANCE_S`: the log's epoch times come from the system clock).

:func:`preflight` is both; :func:`format_checks` the one table.
"""
from __future__ import annotations

import math
import shutil
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers.mavlink_link import LinkHealth, MavlinkActuatorLink
from drivers.transport import LineReader
from hil.base.samples import CourseSpeed, Heading, PositionFix, SensorInvalid
from hil.config.devices import Devices
from hil.config.mission import Mission
from hil.core.plausibility import OperatingArea
from hil.run.health import megabytes
from hil.run.intake import Intake

LISTEN_S = 3.0
"""How long the devices are listened to (s): two DGPS fixes at 1 Hz after a slow open, and the
feedback rate measured over the link's 2 s window after its request (sent at the first heartbeat)."""
LOG_MB_PER_HOUR = 25.0
"""The log's growth at full logging (MB per hour), for the disk check: docs/benchmarks.md's hour of
``hil run --sim`` wrote 24.2 MB (its 10.4 MB/h is the process's memory growth, not the log's)."""
CLOCK_TOLERANCE_S = 1.0
"""System clock against the GNSS time of day beyond this (s): a warning."""
OK, WARNING, BLOCKER = "ok", "warning", "blocker"
LEVELS = (OK, WARNING, BLOCKER)
POSITION_SENTENCE = "GGA"
HEADING_SENTENCES = ("HDT", "THS")


@dataclass(frozen=True)
class Check:
    """One line of the preflight table: what was checked, ok/warning/blocker, and why."""
    item: str
    level: str
    reason: str


@dataclass
class Heard:
    """What the devices delivered while listened to: the drivers' events (level, name, message),
    the lines by source (arrival s on the listen's clock, bytes), the link's state at the end."""
    listen_s: float
    events: list[tuple[str, str, str]] = field(default_factory=list)
    lines: dict[str, list[tuple[float, bytes]]] = field(default_factory=dict)
    link: LinkHealth | None = None
    mode_needed: str | None = None
    signing: bool = False
    check_parameters: bool = False
    feedback_asked_hz: float = 0.0
    epoch_at_start_s: float = 0.0   # the system clock (s since the epoch) at the listen's t = 0


def listen(devices: Devices, listen_s: float = LISTEN_S,
           clock: Callable[[], float] = time.monotonic) -> Heard:
    """Open every device as the run does, listen for listen_s (s), close; what came."""
    t0 = clock()
    heard = Heard(listen_s=listen_s, lines={device.name: [] for device in devices.nmea},
                  feedback_asked_hz=devices.actuators.feedback_rate_hz,
                  epoch_at_start_s=time.time())
    lock = threading.Lock()

    def on_event(level: str, name: str, message: str) -> None:
        with lock:
            heard.events.append((level, name, message))

    def sink(source: str) -> Callable[[float, bytes], None]:
        lines = heard.lines[source]
        return lambda t_s, line: lines.append((t_s, line))

    run_clock = lambda: clock() - t0  # noqa: E731 - the run's clock: seconds since the start
    readers = [LineReader(device.endpoint, device.name, sink(device.name), on_event,
                          clock=run_clock, allowed_senders=device.allowed_senders)
               for device in devices.nmea]
    options = devices.actuators.link_options() | {"request_arm": False, "request_mode": False}
    link = MavlinkActuatorLink(devices.actuators.endpoint, devices.actuators.calibration,
                               lambda *_: None, on_event, clock=run_clock, **options)
    try:
        for reader in readers:
            reader.start()
        link.start()
        threading.Event().wait(listen_s)
        heard.link = link.health()
    finally:
        link.stop()
        for reader in readers:
            reader.stop()
    method = link.calibration.method
    needed = link.profile.mode_for_method.get(method)
    heard.mode_needed = None if needed is None else link.profile.mode_name(needed)
    heard.signing = options.get("signing_key") is not None
    heard.check_parameters = link.check_parameters
    return heard


def preflight(mission: Mission, devices: Devices, log_dir: Path, duration_s: float | None,
              listen_s: float = LISTEN_S) -> list[Check]:
    """Listen to the devices, then judge what came (see the module docstring)."""
    heard = listen(devices, listen_s)
    return judge(mission, devices, heard, log_dir, duration_s)


def judge(mission: Mission, devices: Devices, heard: Heard, log_dir: Path,
          duration_s: float | None) -> list[Check]:
    """Every check of the module docstring on what was heard."""
    intake = Intake(devices.roles)
    all_samples: list[Any] = []
    checks: list[Check] = []
    for device in devices.nmea:
        arrivals: dict[str, list[float]] = {role: [] for role in devices.roles[device.name]}
        for t_s, line in heard.lines[device.name]:
            sample, _records = intake.receive(device.name, t_s, line)
            if sample is not None:
                all_samples.append(sample)
            kind = line[3:6].decode("ascii", errors="replace")
            if kind in arrivals and sample is not None and not isinstance(sample, SensorInvalid):
                arrivals[kind].append(t_s)
        checks += port_checks(device.name, heard)
        if heard.lines[device.name]:
            checks += sentence_checks(device.name, arrivals, heard.listen_s, mission)
    checks.append(fix_check(mission, all_samples))
    checks.append(heading_check(mission, all_samples))
    checks += vehicle_checks(heard)
    checks.append(disk_check(mission, log_dir, duration_s))
    checks.append(clock_check(all_samples, heard.epoch_at_start_s))
    return checks


def port_checks(name: str, heard: Heard) -> list[Check]:
    """The port opened, and lines came."""
    failed = [message for _level, event, message in heard.events
              if event in (f"{name}.open_failed", f"{name}.lost")]
    opened = any(event in (f"{name}.opened", f"{name}.reopened")
                 for _level, event, _message in heard.events)
    lines = heard.lines[name]
    if not opened:
        reason = failed[0].split("; retrying")[0] if failed else f"not opened within {heard.listen_s:g} s"
        return [Check(f"{name} port", BLOCKER, reason)]
    if not lines:
        return [Check(f"{name} port", BLOCKER,
                      f"opened, but nothing heard in {heard.listen_s:g} s (cable, baud rate, power?)")]
    return [Check(f"{name} port", OK, f"{len(lines)} lines in {heard.listen_s:g} s")]


def sentence_checks(name: str, times: dict[str, list[float]], listen_s: float,
                    mission: Mission) -> list[Check]:
    """Each sentence type the port is configured for (times: the valid ones' arrivals, s, by
    type): heard, at an interval within its timeout."""
    failsafe = mission.failsafe
    headings = [role for role in times if role in HEADING_SENTENCES]
    steering = max(headings, key=lambda role: len(times[role])) if headings else None
    checks = []
    for role, arrivals in times.items():
        if role == POSITION_SENTENCE:
            checks.append(rate_check(f"{name} {role}", arrivals, listen_s,
                                     failsafe.dgps_timeout_s, True))
        elif role == steering:  # the heading the gateway steers on: the fastest of HDT and THS
            checks.append(rate_check(f"{name} {role}", arrivals, listen_s,
                                     failsafe.heading_timeout_s, True))
        else:
            checks.append(rate_check(f"{name} {role}", arrivals, listen_s, None, False))
    return checks


def rate_check(item: str, arrivals: list[float], listen_s: float, timeout_s: float | None,
               needed: bool) -> Check:
    """Heard, and the median interval within timeout_s (s; None: any rate)."""
    if not arrivals:
        return Check(item, BLOCKER if needed else WARNING,
                     f"no valid sentence in {listen_s:g} s" + ("" if needed else " (not needed)"))
    if len(arrivals) < 2:
        return Check(item, WARNING if timeout_s is not None else OK, "heard once")
    interval_s = statistics.median(b - a for a, b in zip(arrivals, arrivals[1:]))
    rate = f"{1.0 / interval_s:.1f} Hz" if interval_s > 0 else "a burst"
    if timeout_s is not None and interval_s > timeout_s:
        return Check(item, BLOCKER if needed else WARNING,
                     f"{rate}: slower than the mission's timeout of {timeout_s:g} s")
    return Check(item, OK, rate)


def fix_check(mission: Mission, samples: list[Any]) -> Check:
    """The last fix: a quality the mission steers on, inside its operating area."""
    fixes = [sample for sample in samples if isinstance(sample, PositionFix)]
    if not fixes:
        invalid = [s for s in samples if isinstance(s, SensorInvalid) and s.source == "dgps"]
        return Check("fix", BLOCKER, "no fix" + (f" ({invalid[-1].reason})" if invalid else ""))
    fix = fixes[-1]
    acceptance = mission.failsafe.acceptance()
    if not acceptance.fix_usable(fix.quality):
        return Check("fix", BLOCKER, f"quality {fix.quality}; the mission steers on "
                                     f"{acceptance.usable_text()} ([failsafe] fix_qualities)")
    north_m, east_m = mission.frame.to_local(fix.lat_deg, fix.lon_deg)
    area = OperatingArea.around(mission.route.waypoints_m, mission.plausibility.operating_margin_m)
    if not (math.isfinite(north_m) and area.contains(north_m, east_m)):
        return Check("fix", BLOCKER, f"({fix.lat_deg:.6f}, {fix.lon_deg:.6f}) is "
                                     f"{math.hypot(north_m, east_m) / 1000:.1f} km from the origin, "
                                     "outside the mission's operating area")
    return Check("fix", OK, f"quality {fix.quality}, {north_m:.0f} m N {east_m:.0f} m E of the "
                            "origin: in the operating area")


def heading_check(mission: Mission, samples: list[Any]) -> Check:
    """The last heading: valid, of a mode the mission accepts."""
    headings = [sample for sample in samples if isinstance(sample, Heading)]
    if not headings:
        return Check("heading", BLOCKER, "no valid heading")
    heading = headings[-1]
    if not mission.failsafe.acceptance().heading_usable(heading.mode):
        return Check("heading", BLOCKER, f"mode {heading.mode!r} not accepted ([failsafe] heading_modes)")
    return Check("heading", OK, f"{heading.heading_deg:.1f}°" + (f" mode {heading.mode}"
                                                               if heading.mode else ""))


def vehicle_checks(heard: Heard) -> list[Check]:
    """Heartbeat, armed, mode, parameters, signing, feedback rate of the actuator link."""
    health = heard.link
    if health is None or not health.link_up:
        opened = [message for _level, name, message in heard.events if name == "mavlink.open_failed"]
        reason = (opened[0].split("; retrying")[0] if opened
                  else f"no vehicle heartbeat in {heard.listen_s:g} s")
        return [Check("vehicle heartbeat", BLOCKER, reason)]
    checks = [Check("vehicle heartbeat", OK, f"vehicle {health.vehicle[0]}:{health.vehicle[1]}, "
                                             f"{health.counts.get('heartbeats_in', 0)} heartbeats")]
    checks.append(Check("vehicle armed", OK, "armed") if health.armed else
                  Check("vehicle armed", BLOCKER, "disarmed: arm it before the run (or devices "
                                                  "file request_arm)"))
    if heard.mode_needed is not None and health.mode != heard.mode_needed:
        checks.append(Check("vehicle mode", BLOCKER, f"{health.mode}, the command method needs "
                                                     f"{heard.mode_needed}"))
    else:
        checks.append(Check("vehicle mode", OK, health.mode))
    checks.append(parameter_check(heard))
    refused = health.counts.get("unsigned_refused", 0) + health.counts.get("bad_signature", 0)
    if heard.signing:
        checks.append(Check("signing", BLOCKER if refused else OK,
                            f"{refused} packets refused" if refused else "signed both ways"))
    else:
        checks.append(Check("signing", OK, "not configured (no signing_key_file)"))
    checks.append(feedback_check(health, heard))
    return checks


def parameter_check(heard: Heard) -> Check:
    if not heard.check_parameters:
        return Check("parameters", OK, "not checked (devices file check_parameters false)")
    texts = [(level, message) for level, name, message in heard.events
             if name == "mavlink.parameters_checked"]
    if not texts:
        return Check("parameters", WARNING, f"not all read within {heard.listen_s:g} s")
    level, message = texts[-1]
    return Check("parameters", WARNING if level == "warning" else OK, message)


def feedback_check(health: LinkHealth, heard: Heard) -> Check:
    """The actuator feedback at least half the rate the devices file asks for."""
    asked_hz, rate = heard.feedback_asked_hz, health.feedback_rate_hz
    if rate < 0.5 * asked_hz:
        return Check("feedback rate", WARNING, f"{rate:.1f} Hz, asked for {asked_hz:g} Hz "
                                               "(the run raises actuator.feedback_missing)")
    return Check("feedback rate", OK, f"{rate:.1f} Hz (asked for {asked_hz:g} Hz)")


def disk_check(mission: Mission, log_dir: Path, duration_s: float | None) -> Check:
    """Free space where the log goes for the planned duration (the mission's max without one)."""
    planned_s = duration_s if duration_s is not None else mission.max_duration_s
    needed_mb = LOG_MB_PER_HOUR * planned_s / 3600.0
    directory = log_dir
    while not directory.exists() and directory != directory.parent:
        directory = directory.parent
    try:
        free_mb = shutil.disk_usage(directory).free / 1e6
    except OSError as exc:
        return Check("disk", BLOCKER, f"free space of {log_dir} unknown ({exc.strerror or exc})")
    limit_mb = mission.failsafe.disk_min_free_mb
    text = (f"{megabytes(free_mb)} MB free; {planned_s:.0f} s of log take ~{megabytes(needed_mb)} MB, "
            f"the alarm is below {limit_mb:g} MB ({directory})")
    return Check("disk", BLOCKER if free_mb - needed_mb < limit_mb else OK, text)


def clock_check(samples: list[Any], epoch_at_start_s: float) -> Check:
    """The system clock's time of day at the arrival of the last GNSS time of day (GGA or RMC)
    against it; epoch_at_start_s: the system clock at the listen's t = 0 (s since the epoch)."""
    times = [sample for sample in samples if isinstance(sample, (PositionFix, CourseSpeed))
             and sample.utc_s is not None]
    if not times:
        return Check("clock", WARNING, "no GNSS time heard: the system clock is not checked")
    last = times[-1]
    system_s = (epoch_at_start_s + last.t_s) % 86400.0
    difference_s = (system_s - last.utc_s + 43200.0) % 86400.0 - 43200.0
    if abs(difference_s) > CLOCK_TOLERANCE_S:
        return Check("clock", WARNING, f"system clock {difference_s:+.1f} s from GNSS time "
                                       "(the log's times come from the system clock)")
    return Check("clock", OK, f"within {abs(difference_s):.1f} s of GNSS time")


def blockers(checks: list[Check]) -> list[Check]:
    return [check for check in checks if check.level == BLOCKER]


def format_checks(checks: list[Check]) -> str:
    """The one table: item, level, reason; a last line counting blockers and warnings."""
    width = max(len(check.item) for check in checks)
    lines = [f"{check.item:<{width}}  {check.level:<7}  {check.reason}" for check in checks]
    counts = {level: sum(check.level == level for check in checks) for level in LEVELS}
    lines.append(f"preflight: {counts[BLOCKER]} blockers, {counts[WARNING]} warnings, "
                 f"{counts[OK]} ok")
    return "\n".join(lines)
