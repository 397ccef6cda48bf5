"""Devices files (TOML): where the boat's DGPS, gyrocompass and actuator board are, how they speak,
and how actuator values map to PWM. docs/hil.md documents every field;
hil/config/missions/boat.devices.example.toml is a commented example.

::

    [dgps]                                   # NMEA 0183: GGA, RMC, GST
    endpoint = "/dev/ttyUSB0?baud=38400"     # drivers.endpoint forms: device path, socket://, udp://
    protocol = "nmea0183"
    sentences = ["GGA", "RMC", "GST"]        # the port's roles (this is the default)

    [gyro]                                   # NMEA 0183: HDT, THS, ROT
    endpoint = "udp://:10111"

    [actuators]                              # MAVLink 2 to an ArduPilot Rover board
    endpoint = "/dev/ttyACM0?baud=115200"    # pymavlink forms: udpin:, udpout:, tcp:, tcpin:, serial
    protocol = "mavlink2"
    link_timeout_s = 2.0
    [actuators.calibration]                  # drivers.calibration.ActuatorCalibration
    method = "rc_override"
    rudder = { channel = 1, min_us = 1100, trim_us = 1500, max_us = 1900, reversed = false }
    throttle = { channel = 3 }

    [loop]
    realtime_priority = 10                   # SCHED_FIFO priority asked for; 0: do not ask
    log_queue_records = 100000               # bound of the log writer's queue

    [log]                                    # what a kill or a power cut can lose
    chunk_s = 0.5                            # MCAP chunk length in log time
    reorder_window_s = 0.3                   # sort buffer (log-time order in the file)
    fsync_period_s = 1.0                     # 0: fsync after every chunk

Reading is strict, as for missions (hil.config.strict_toml): every value type- and range-checked, unknown keys
refused, and a bad file raises ConfigError naming file, dotted field and reason (one line, exit 2).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from drivers.calibration import METHODS, ActuatorCalibration, PwmChannel
from drivers.endpoint import Endpoint, parse_endpoint
from drivers.mavlink_signing import load_key
from drivers.nmea import SENTENCE_TYPES
from drivers.vehicle_profile import DEFAULT_PROFILE, PROFILES, profile
from hil.base.ranges import Range
from hil.config.strict_toml import ConfigError, Table, dataclass_from_table, load_toml

NMEA_SOURCES = ("dgps", "gyro")
"""The NMEA devices, named as hil.run.intake's sources."""
DEFAULT_ROLES = {"dgps": ("GGA", "RMC", "GST"), "gyro": ("HDT", "THS", "ROT")}
"""Sentence types each port provides unless its devices table lists ``sentences``: a type arriving
on a port not configured for it is counted and logged raw, never used (hil.run.intake). A GNSS
compass that sends position and heading on one port lists both roles there (and the other port
then lists the types it still sends, so no type has two ports)."""
NMEA_PROTOCOLS = ("nmea0183",)
ACTUATOR_PROTOCOLS = ("mavlink2",)
DEVICE_NAMES = (*NMEA_SOURCES, "actuators")


@dataclass(frozen=True)
class NmeaDevice:
    """A sensor speaking NMEA 0183 on one endpoint (drivers.endpoint); name is its intake source.
    allowed_senders: for udp:// endpoints, the only source addresses ("HOST" or "HOST:PORT")
    whose datagrams are read (empty: any); others are dropped and counted."""
    name: str
    endpoint: Endpoint
    protocol: str = "nmea0183"
    sentences: tuple[str, ...] = ()
    allowed_senders: tuple[str, ...] = ()


@dataclass(frozen=True)
class ActuatorDevice:
    """The actuator board: a MAVLink 2 link (pymavlink URL), its calibration and link-lost timeout (s).

    target_system: the vehicle's MAVLink system id, or None to take the first vehicle heard (of the
    vehicle kind); the rest as drivers.mavlink_link.MavlinkActuatorLink's arguments (docs/hil.md).
    """
    endpoint: str
    calibration: ActuatorCalibration = ActuatorCalibration()
    protocol: str = "mavlink2"
    link_timeout_s: float = 2.0
    target_system: int | None = None
    target_component: int | None = None
    vehicle: str = DEFAULT_PROFILE
    feedback_rate_hz: float = 10.0
    feedback_timeout_s: float = 0.5
    request_mode: bool = False
    request_arm: bool = False
    check_parameters: bool = False
    signing_key_file: str | None = None
    signing_link_id: int = 0
    local_address: str | None = None

    def link_options(self) -> dict[str, Any]:
        """Keyword arguments of MavlinkActuatorLink (the signing key read from its file)."""
        key = None
        if self.signing_key_file is not None:
            key = load_key(self.signing_key_file)
        return dict(link_timeout_s=self.link_timeout_s, target_system=self.target_system,
                    target_component=self.target_component, vehicle=self.vehicle,
                    feedback_rate_hz=self.feedback_rate_hz,
                    feedback_timeout_s=self.feedback_timeout_s, request_mode=self.request_mode,
                    request_arm=self.request_arm, check_parameters=self.check_parameters,
                    signing_key=key, signing_link_id=self.signing_link_id,
                    local_address=self.local_address)


@dataclass(frozen=True)
class LoopSettings:
    """Real-time loop settings: the SCHED_FIFO priority asked for (0: stay SCHED_OTHER) and the bound
    of the log writer's queue (records; a full queue drops and counts, never blocks the loop)."""
    realtime_priority: int = 10
    log_queue_records: int = 100_000


@dataclass(frozen=True)
class LogSettings:
    """How much of the log may be in memory only (hil/log/mcaplog.py, docs/log-contract.md): a
    chunk closes after chunk_s of log time, a message waits reorder_window_s for earlier ones to
    be written in order, and the file is fsync'ed at most fsync_period_s apart (0: every chunk).
    chunk_s + reorder_window_s is what a killed gateway can lose: 0.8 s by default, 1 s at most."""
    chunk_s: Annotated[float, Range(0.05, 0.8, "a chunk closes often enough to lose < 1 s")] = 0.5
    reorder_window_s: Annotated[float, Range(0.0, 0.5, "longer than a tick, within the 1 s bound")] = 0.3
    fsync_period_s: Annotated[float, Range(0.0, 60.0, "0: after every chunk; a power cut loses "
                                                      "at most this much")] = 1.0


@dataclass(frozen=True)
class Devices:
    """A whole devices file, validated. ``source_text`` is logged as MCAP metadata."""
    dgps: NmeaDevice
    gyro: NmeaDevice
    actuators: ActuatorDevice
    loop: LoopSettings = LoopSettings()
    log: LogSettings = LogSettings()
    source_path: str = ""
    source_text: str = dataclasses.field(default="", repr=False)

    @property
    def nmea(self) -> tuple[NmeaDevice, NmeaDevice]:
        return self.dgps, self.gyro

    @property
    def roles(self) -> dict[str, tuple[str, ...]]:
        """Sentence types used from each NMEA port, by source name (hil.run.intake.Intake)."""
        return {device.name: device.sentences for device in self.nmea}


def load_devices(path: str | Path) -> Devices:
    """Read and validate a devices file; ConfigError naming file, field and reason if it is bad."""
    data, text = load_toml(path)
    devices = parse_devices(Table(data, path, ""))
    return dataclasses.replace(devices, source_path=str(path), source_text=text)


def parse_devices(root: Table) -> Devices:
    """Devices from a parsed TOML root table (unknown keys anywhere refused)."""
    dgps = _nmea_device(root, "dgps")
    gyro = _nmea_device(root, "gyro")
    shared = sorted(set(dgps.sentences) & set(gyro.sentences))
    if shared:
        raise root.table("gyro").error("sentences", f"{shared[0]} is also a dgps sentence; each "
                                                    "type comes from one port")
    actuators = _actuator_device(root.table("actuators"))
    loop = _loop_settings(root.table("loop"))
    log = dataclass_from_table(LogSettings, root.table("log"))
    if log.chunk_s + log.reorder_window_s > 1.0:
        raise ConfigError(root.path, "log", f"chunk_s + reorder_window_s must be <= 1 s (what a "
                                            f"kill can lose), got {log.chunk_s + log.reorder_window_s:g}")
    root.refuse_unknown()
    return Devices(dgps=dgps, gyro=gyro, actuators=actuators, loop=loop, log=log)


def _nmea_device(root: Table, name: str) -> NmeaDevice:
    table = root.table(name)
    text = table.string("endpoint")
    try:
        endpoint = parse_endpoint(text)
    except ValueError as exc:
        raise table.error("endpoint", str(exc)) from None
    if endpoint.kind == "udpout":
        raise table.error("endpoint", f"{text!r} sends; the gateway listens for a sensor "
                                      "(udp://HOST:PORT)")
    protocol = table.string("protocol", "nmea0183", choices=NMEA_PROTOCOLS)
    sentences = _sentence_types(table, name)
    senders = table.raw("allowed_senders", [])
    if not isinstance(senders, list) or not all(isinstance(x, str) and x for x in senders):
        raise table.error("allowed_senders", f"must be an array of \"HOST\" or \"HOST:PORT\" "
                                             f"strings, got {senders!r}")
    if senders and endpoint.kind != "udp":
        raise table.error("allowed_senders", "only a udp:// endpoint has senders")
    table.refuse_unknown()
    return NmeaDevice(name=name, endpoint=endpoint, protocol=protocol, sentences=sentences,
                      allowed_senders=tuple(senders))


def _sentence_types(table: Table, name: str) -> tuple[str, ...]:
    """The port's roles: NMEA sentence types without talker, from SENTENCE_TYPES, no repeats."""
    if not table.has("sentences"):
        return DEFAULT_ROLES[name]
    value = table.raw("sentences")
    if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
        raise table.error("sentences", f"must be an array of sentence types such as \"GGA\", "
                                       f"got {value!r}")
    for item in value:
        if item not in SENTENCE_TYPES:
            raise table.error("sentences", f"{item!r} is not a sentence type the gateway uses "
                                           f"({', '.join(SENTENCE_TYPES)}; no talker ID)")
    if len(set(value)) != len(value):
        raise table.error("sentences", f"lists a type twice: {value!r}")
    return tuple(value)


def _boolean(table: Table, key: str, default: bool) -> bool:
    value = table.raw(key, default)
    if not isinstance(value, bool):
        raise table.error(key, f"must be true or false, got {value!r}")
    return value


def _actuator_device(table: Table) -> ActuatorDevice:
    # here, not at the top: drivers.mavlink_transport brings pymavlink, which a lockstep run (whose
    # intake reads this module's sentence roles) never needs
    from drivers.mavlink_transport import parse_url

    url = table.string("endpoint")
    try:
        parse_url(url)
    except ValueError as exc:
        raise table.error("endpoint", str(exc)) from None
    protocol = table.string("protocol", "mavlink2", choices=ACTUATOR_PROTOCOLS)
    link_timeout_s = table.number("link_timeout_s", 2.0, minimum=1.0, exclusive_minimum=True,
                                  maximum=60.0)
    target_system = (table.integer("target_system", minimum=1) if table.has("target_system")
                     else None)
    if target_system is not None and target_system > 255:
        raise table.error("target_system", f"must be a MAVLink system id 1..255, got {target_system}")
    target_component = (table.integer("target_component", minimum=1) if table.has("target_component")
                        else None)
    if target_component is not None and (target_component > 255 or target_system is None):
        raise table.error("target_component", "must be 1..255 and comes with target_system")
    vehicle = table.string("vehicle", DEFAULT_PROFILE, choices=tuple(PROFILES))
    kind = profile(vehicle)
    feedback_rate_hz = table.number("feedback_rate_hz", 10.0, minimum=0.0, exclusive_minimum=True,
                                    maximum=100.0)
    feedback_timeout_s = table.number("feedback_timeout_s", max(0.5, 3.0 / feedback_rate_hz),
                                      minimum=0.0, exclusive_minimum=True, maximum=60.0)
    key_file = table.raw("signing_key_file")
    if key_file is not None:
        if not isinstance(key_file, str) or not key_file:
            raise table.error("signing_key_file", f"must be a file name, got {key_file!r}")
        key_path = Path(key_file) if Path(key_file).is_absolute() else \
            Path(table.path).parent / key_file
        try:
            load_key(key_path)
        except (OSError, ValueError) as exc:
            raise table.error("signing_key_file", f"cannot read a key from {key_path}: {exc}") from None
        key_file = str(key_path)
    signing_link_id = table.integer("signing_link_id", 0, minimum=0)
    if signing_link_id > 255:
        raise table.error("signing_link_id", f"must be 0..255, got {signing_link_id}")
    local_address = table.raw("local_address")
    if local_address is not None and (not isinstance(local_address, str) or not local_address):
        raise table.error("local_address", f"must be an IP address string, got {local_address!r}")
    calibration = _calibration(table.table("calibration"), kind.default_dead_zone_us)
    if calibration.method not in kind.methods:
        raise table.error("calibration.method", f"vehicle {vehicle!r} does not implement "
                                                f"{calibration.method!r} (only "
                                                f"{', '.join(kind.methods)})")
    options = dict(target_component=target_component, vehicle=vehicle,
                   feedback_rate_hz=feedback_rate_hz, feedback_timeout_s=feedback_timeout_s,
                   request_mode=_boolean(table, "request_mode", False),
                   request_arm=_boolean(table, "request_arm", False),
                   check_parameters=_boolean(table, "check_parameters", False),
                   signing_key_file=key_file, signing_link_id=signing_link_id,
                   local_address=local_address)
    table.refuse_unknown()
    return ActuatorDevice(endpoint=url, calibration=calibration, protocol=protocol,
                          link_timeout_s=link_timeout_s, target_system=target_system, **options)


def _calibration(table: Table, dead_zone_us: int = 0) -> ActuatorCalibration:
    defaults = ActuatorCalibration()
    rudder = _channel(table.table("rudder"), dataclasses.replace(defaults.rudder,
                                                                 dead_zone_us=dead_zone_us))
    throttle = _channel(table.table("throttle"), dataclasses.replace(defaults.throttle,
                                                                     dead_zone_us=dead_zone_us))
    outputs = {}
    for name, command in (("rudder_output", rudder), ("throttle_output", throttle)):
        if table.has(name):
            outputs[name] = _channel(table.table(name), command.without_dead_zone())
            if outputs[name].dead_zone_us:
                raise table.error(f"{name}.dead_zone_us", "a servo output has no dead zone")
    method = table.string("method", defaults.method, choices=METHODS)
    rudder_limit_deg = table.number("rudder_limit_deg", defaults.rudder_limit_deg,
                                    minimum=0.0, exclusive_minimum=True, maximum=90.0)
    propeller_max = table.number("propeller_max", defaults.propeller_max, minimum=0.0,
                                 exclusive_minimum=True, maximum=2000.0)
    propeller_min = table.number("propeller_min", defaults.propeller_min, minimum=-2000.0,
                                 maximum=0.0)
    control_group = table.integer("control_group", defaults.control_group, minimum=0, maximum=255)
    table.refuse_unknown()
    try:
        return ActuatorCalibration(method=method, rudder=rudder, throttle=throttle,
                                   rudder_limit_deg=rudder_limit_deg, propeller_max=propeller_max,
                                   propeller_min=propeller_min, control_group=control_group,
                                   **outputs)
    except ValueError as exc:  # cross-field checks (shared channel, channel beyond the method's)
        raise ConfigError(table.path, table.where, str(exc)) from None


def _channel(table: Table, default: PwmChannel) -> PwmChannel:
    try:
        return dataclass_from_table(PwmChannel, table, base=default)
    except ValueError as exc:  # PwmChannel's own checks: range, trim inside it, 1-based channel
        raise ConfigError(table.path, table.where, str(exc)) from None


def _loop_settings(table: Table) -> LoopSettings:
    settings = LoopSettings(
        realtime_priority=table.integer("realtime_priority", LoopSettings.realtime_priority,
                                        minimum=0),
        log_queue_records=table.integer("log_queue_records", LoopSettings.log_queue_records,
                                        minimum=100, maximum=10_000_000))
    if settings.realtime_priority > 99:
        raise table.error("realtime_priority", "must be a SCHED_FIFO priority 1..99 (0: do not "
                                               f"ask), got {settings.realtime_priority}")
    table.refuse_unknown()
    return settings


def devices_toml(dgps: str, gyro: str, actuators: str, *, realtime_priority: int = 10,
                 comment: str = "") -> str:
    """The text of a devices file naming three endpoints with default calibration (for --sim)."""
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    return (f"{header}[dgps]\nendpoint = {_quoted(dgps)}\nprotocol = \"nmea0183\"\n\n"
            f"[gyro]\nendpoint = {_quoted(gyro)}\nprotocol = \"nmea0183\"\n\n"
            f"[actuators]\nendpoint = {_quoted(actuators)}\nprotocol = \"mavlink2\"\n\n"
            f"[actuators.calibration]\nmethod = \"rc_override\"\n\n"
            f"[loop]\nrealtime_priority = {realtime_priority}\n")


def _quoted(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
