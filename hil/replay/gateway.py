"""Gateway-mode replay: the recorded raw sentences and actuator feedback fed through the same intake
and gateway step at their recorded times, with the recorded configuration or a changed one.

Ticks are the recorded /control times; a sentence is delivered at the first tick at or after its
log time, as the loop that recorded it did. Inputs with equal log times keep their recorded order
(the MCAP sequence number). Because every time on the run clock is quantized to whole nanoseconds
(hil.core.records.quantize_s), the replayed step sees bit-identical inputs: with the recorded
configuration it reproduces the recorded commands bit for bit. Each tick is hil.run.tick.run_tick,
the one lockstep and the real-time run call; the intake's /diagnostics are not made again (the
recorded log holds the run's own).

What the run observed outside the step (hil.core.alarms.EXTERNAL_ALARMS: the actuator link's alarms,
loop overruns, the log writer, the disk) and the operator's acknowledgements are not in those
inputs: the step logged each at the tick it took effect (an ``/events`` record under the alarm's
own name with the field ``observed``, true with the cause or false when it went,
docs/log-contract.md; ``failsafe.acknowledged``), and replay hands them to the fresh gateway
(``Gateway.observe``, ``Gateway.acknowledge``) before the step of that tick, so the observed alarms
and the actions they call for come at the run's ticks. With a changed configuration they are fed
all the same: they are the world's (a disarmed vehicle was disarmed whatever the mission says).

Logs written before the alarms had one name logged an observation as ``observed.<alarm>`` /
``observed.<alarm>.gone``: those are still read (:func:`legacy_observation`, a few lines), so old
logs replay as they did.
"""
from __future__ import annotations

import dataclasses
import time
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from hil.base.alarm_names import Alarm
from hil.base.samples import ActuatorState
from hil.config.devices import parse_devices
from hil.config.mission import Mission, parse_mission
from hil.config.strict_toml import ConfigError, Table
from hil.core.alarms import EXTERNAL_ALARMS, acknowledged_by, observation_of
from hil.core.records import Record
from hil.core.step import Gateway
from hil.log.loginfo import check_complete
from hil.log.logprocess import LogProcess
from hil.log.mcaplog import LogError, iter_log, read_metadata
from hil.log.runmeta import run_metadata
from hil.run.intake import Intake
from hil.run.tick import Sentence, run_tick

INPUT_TOPICS = ("/dgps/nmea", "/gyro/nmea", "/actuators/state", "/control")


@dataclass(frozen=True)
class RecordedRun:
    """What a log holds for replay: the mission, the clock, the inputs and the recorded commands."""
    path: Path
    mission: Mission
    epoch_ns: int
    tick_ns: list[int]
    recorded_commands: list[tuple[float, float]]
    # (log_time_ns, sequence, topic, message) for every sentence and actuator state, in order
    inputs: list[tuple[int, int, str, dict]]
    # the ports' sentence roles of the recorded devices file (None: a simulated run, the defaults)
    roles: dict[str, tuple[str, ...]] | None = None
    # the observations and acknowledgements the step logged, in log order
    observations: tuple[Observed | Acknowledged, ...] = ()


@dataclass(frozen=True)
class Observed:
    """An observation the run handed to the step: the alarm's condition appeared (cause) or went
    (None) at this log time (ns)."""
    log_time_ns: int
    alarm: Alarm
    cause: str | None


@dataclass(frozen=True)
class Acknowledged:
    """The operator's acknowledgement, by who, at this log time (ns)."""
    log_time_ns: int
    who: str


LEGACY_OBSERVED_PREFIX = "observed."
"""How logs before the one alarm name logged an observation: ``observed.<alarm>`` (the cause as
message) and ``observed.<alarm>.gone``."""


def legacy_observation(name: str, message: str) -> tuple[Alarm, str | None] | None:
    """An old log's ``observed.<alarm>[.gone]`` event as (alarm, cause or None); None otherwise."""
    if not name.startswith(LEGACY_OBSERVED_PREFIX):
        return None
    alarm = name[len(LEGACY_OBSERVED_PREFIX):]
    if alarm.endswith(".gone") and alarm[:-len(".gone")] in EXTERNAL_ALARMS:
        return Alarm(alarm[:-len(".gone")]), None
    return (Alarm(alarm), message) if alarm in EXTERNAL_ALARMS else None


def logged_input(log_time_ns: int, message: dict) -> Observed | Acknowledged | None:
    """An /events record read back as what the run handed the step (None for any other event, a
    foreign or damaged one included: skipped, never a crash)."""
    name, text = str(message.get("name", "")), str(message.get("message", ""))
    observation = observation_of(message) or legacy_observation(name, text)
    if observation is not None:
        return Observed(log_time_ns, *observation)
    who = acknowledged_by(name, text)
    return None if who is None else Acknowledged(log_time_ns, who)


def recorded_mission(path: Path, metadata: dict[str, dict[str, str]]) -> Mission:
    """The mission a log was recorded with, rebuilt from its TOML in the metadata."""
    text = metadata.get("mission", {}).get("toml")
    if not text:
        raise LogError(f"{path}: no mission metadata; not a log of this gateway")
    try:
        root = Table(tomllib.loads(text), f"{path} (recorded mission)", "")
        mission = parse_mission(root, path)
    except (tomllib.TOMLDecodeError, ConfigError) as exc:
        raise LogError(f"{path}: recorded mission unreadable ({exc})") from None
    return dataclasses.replace(mission, source_path=metadata["mission"].get("source_path", ""),
                               source_text=text)


def recorded_roles(path: Path, metadata: dict[str, dict[str, str]]) -> dict[str, tuple[str, ...]] | None:
    """The port roles of the devices file a boat run was recorded with (None without one)."""
    text = metadata.get("devices", {}).get("toml")
    if not text:
        return None
    try:
        return parse_devices(Table(tomllib.loads(text), f"{path} (recorded devices)", "")).roles
    except (tomllib.TOMLDecodeError, ConfigError) as exc:
        raise LogError(f"{path}: recorded devices file unreadable ({exc})") from None


def load_recorded(path: str | Path) -> RecordedRun:
    """The mission, clock, inputs and commands of a gateway log; LogError (one line) if the file is
    missing, truncated, not MCAP, not ours, or lacks the topics replay needs."""
    path = check_complete(path)
    metadata = read_metadata(path)
    mission = recorded_mission(path, metadata)
    try:
        epoch_ns = int(metadata.get("run", {})["epoch_ns"])
    except (KeyError, ValueError):
        raise LogError(f"{path}: no run clock (metadata run.epoch_ns); log too old to replay") from None
    rows, observations = [], []
    for row in iter_log(path, INPUT_TOPICS + ("/events",)):
        if row[0] != "/events":
            rows.append(row)
        elif isinstance(row[3], dict) and (logged := logged_input(row[1], row[3])) is not None:
            observations.append(logged)
    rows.sort(key=lambda row: (row[1], row[2]))
    controls = [row for row in rows if row[0] == "/control"]
    if not controls:
        raise LogError(f"{path}: no /control messages; nothing to replay")
    if not any(row[0].endswith("/nmea") for row in rows):
        raise LogError(f"{path}: no /dgps/nmea or /gyro/nmea sentences; nothing to replay")
    return RecordedRun(path=path, mission=mission, epoch_ns=epoch_ns,
                       tick_ns=[row[1] for row in controls],
                       recorded_commands=[(row[3]["rudder_cmd_deg"], row[3]["propeller_cmd"])
                                          for row in controls],
                       inputs=[(t, seq, topic, msg) for topic, t, seq, msg in rows
                               if topic != "/control"],
                       roles=recorded_roles(path, metadata), observations=tuple(observations))


def feed_back(gateway: Gateway, logged: Observed | Acknowledged, epoch_ns: int) -> None:
    """One logged observation or acknowledgement handed to the gateway as the run handed it."""
    if isinstance(logged, Observed):
        gateway.observe(logged.alarm, logged.cause)
    else:
        gateway.acknowledge((logged.log_time_ns - epoch_ns) / 1e9, logged.who)


def recorded_arrivals(recorded: RecordedRun) -> Iterator[list[Sentence | ActuatorState]]:
    """The arrivals of each recorded tick, in recorded order: an input is the first tick's at or
    after its log time (the tick rule of the run that recorded it, hil.run.arrivals)."""
    inputs, n_inputs, next_input = recorded.inputs, len(recorded.inputs), 0
    epoch_ns = recorded.epoch_ns
    for tick_ns in recorded.tick_ns:
        arrivals: list[Sentence | ActuatorState] = []
        while next_input < n_inputs and inputs[next_input][0] <= tick_ns:
            log_time_ns, _, topic, message = inputs[next_input]
            next_input += 1
            t_s = (log_time_ns - epoch_ns) / 1e9
            if topic == "/actuators/state":
                arrivals.append(ActuatorState(t_s, message["rudder_deg"], message["propeller"]))
            else:
                arrivals.append((t_s, topic.split("/")[1],
                                 message["sentence"].encode("ascii", "replace")))
        yield arrivals


@dataclass(frozen=True)
class ReplayResult:
    log_path: Path
    ticks: int
    identical: bool
    max_rudder_difference_deg: float
    max_propeller_difference: float
    wall_seconds: float
    replayed_commands: list[tuple[float, float]]


def replay_gateway(recorded: RecordedRun, out_path: str | Path, mission: Mission | None = None,
                   progress: Callable[[int, int], None] | None = None) -> ReplayResult:
    """Feed the recorded inputs through a fresh gateway (the recorded mission unless given)."""
    mission = mission or recorded.mission
    gateway, intake = Gateway(mission), Intake(recorded.roles)
    epoch_ns = recorded.epoch_ns
    wall_start = time.perf_counter()
    replayed: list[tuple[float, float]] = []
    observations, next_observation = recorded.observations, 0
    with LogProcess(out_path, run_metadata(mission, "replay-gateway", epoch_ns),
                    epoch_ns=epoch_ns) as log:
        # first: the log is written in log-time order (hil/log/mcaplog.py), and this is at t = 0
        log.write_record(Record("/replay/source", 0.0, {"log": str(recorded.path)}))
        for k, (tick_ns, arrivals) in enumerate(zip(recorded.tick_ns, recorded_arrivals(recorded))):
            while (next_observation < len(observations)
                   and observations[next_observation].log_time_ns <= tick_ns):
                feed_back(gateway, observations[next_observation], epoch_ns)
                next_observation += 1
            result, records = run_tick(gateway, intake, (tick_ns - epoch_ns) / 1e9, arrivals,
                                       diagnostics=False)
            log.write_records(records)
            replayed.append((result.command.rudder_cmd_deg, result.command.propeller_cmd))
            if progress is not None and k % 1000 == 0:
                progress(k, len(recorded.tick_ns))
    pairs = list(zip(recorded.recorded_commands, replayed))
    return ReplayResult(
        log_path=Path(out_path), ticks=len(replayed),
        identical=len(replayed) == len(recorded.recorded_commands)
        and all(a == b for a, b in pairs),
        max_rudder_difference_deg=max((abs(a[0] - b[0]) for a, b in pairs), default=0.0),
        max_propeller_difference=max((abs(a[1] - b[1]) for a, b in pairs), default=0.0),
        wall_seconds=time.perf_counter() - wall_start, replayed_commands=replayed)
