"""Stand-in devices: the simulated Blue Lady in real time, behind the endpoints real devices would use.

Usage::

    standins = StandinDevices(mission, plan_from_devices(load_devices("sim.toml")), truth_log=path)
    served = standins.start()        # {"dgps": {...path...}, "gyro": {...}, "actuators": {...}}
    standins.run(duration_s=60.0)    # the plant loop, on this thread, until stop() or the duration
    standins.close()

Plant: ``sim.plant.BlueLadyPlant`` advanced on the monotonic clock by a ``hil.run.realtime.RealtimeLoop``
every :data:`TICK_PERIOD_S` (or the mission's plant_step_s if finer): each tick integrates up to the
tick's deadline (plant time t = deadline − t₀, so an overrun advances the plant by the whole elapsed
time in one call, and simulated time never drifts from real time), polls the sensors, and writes
every sentence due. The tick is finer than the plant's default 0.05 s step so that a sentence leaves
within 20 ms of its emission time; the plant then takes one RK4 step per tick.

Sensors: ``sim.sensors.DgpsSim`` and ``GyroSim`` with the mission's settings and seeds (as
hil.run.lockstep builds them, so the noise sequence is the lockstep run's), their UTC time the wall clock
at t₀. Each stream goes to a ``drivers.transport.LineWriter``: a pseudo-terminal (its slave path
printed, and optionally a stable symlink such as the devices file names) or UDP datagrams, one
sentence per datagram. A sentence leaves at the first plant tick at or after its emission time, so
it is late by at most one tick (20 ms).

Byte budget: a serial line at B baud with 8N1 framing (start, 8 data, stop: 10 bits a byte) carries
B / 10 bytes/s. Each NMEA stream's rate is measured from the sensor model itself, by simulating
:data:`BUDGET_SIMULATION_S` of a full-rudder turn (every digit of heading, a signed rate of turn),
and a plan whose stream does not fit its line is refused (ConfigError, one line, exit 2). The
sensor defaults measure about 420 B/s for the DGPS (GGA + RMC + GST at 2 Hz) and 315 B/s for the
gyro (THS at 10 Hz, HDT at 1 Hz, ROT at 5 Hz): both fit 4 800 Bd (480 B/s), the DGPS with 12 %
to spare, so a 5 Hz DGPS on a 4 800 Bd line is refused; the stand-ins' own ptys run at 38 400 Bd.

Actuators: a ``sim.standins.vehicle.StandinVehicle`` with ArduPilot Rover's behaviour (MAVLink 2,
MAV_TYPE_SURFACE_BOAT, 1 Hz feedback until asked, RC dead zone, 3 s override timeout), armed in
MANUAL at start as an operator would (armed before its first heartbeat), whose on_command sets the
plant's command and whose feedback is the plant's actual rudder and the board's throttle *output*:
SERVO_OUTPUT_RAW carries the PWM the board sends the ESC, which is at trim the moment the stop is
commanded, not the shaft speed, which runs down with the propeller's time constant (reporting
that, every stop went unconfirmed: ~4 s to within 3 µs of trim).

Mirroring a devices file (:func:`plan_from_devices`): the stand-ins serve exactly what the gateway
opens. A device path ``P?baud=B`` becomes a pty with a symlink at P (never over a file that is not a
symlink: a real device is never shadowed); ``udp://H:P`` becomes ``udpout://H:P`` (all interfaces →
127.0.0.1); the MAVLink URL is turned around (udpout ↔ udpin, tcp ↔ tcpin). ``only`` serves a
subset, so real devices can replace stand-ins one by one.

Faults (optional, hil/run/faults.py): the sentences pass the injector's sentence filter before their
writer (a delayed one leaves at the first tick at or after its new time); ``actuator_link_down``
cuts the vehicle's cable (StandinVehicle.silent) and ``rudder_stuck`` replaces the rudder command.

Truth log (optional MCAP): ``/sim/truth`` and the actual ``/actuators/state`` at every tick
(50 Hz), ``/standin/command`` for each command the vehicle took, ``/events``; its clock is the
stand-in's monotonic run clock mapped to epoch time like the gateway's (hil.run.boat.epoch_ns_at),
so the two logs share one time axis on the same machine.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from drivers.calibration import ActuatorCalibration
from drivers.endpoint import Endpoint
from drivers.mavlink_link import parse_url
from drivers.transport import LineWriter
from hil.config.devices import DEVICE_NAMES, NMEA_SOURCES, Devices
from hil.config.mission import Mission
from hil.config.strict_toml import ConfigError
from hil.core.records import Record, event, quantize_s
from hil.log.mcaplog import McapLog
from hil.log.runmeta import run_metadata
from hil.run.faults import FaultInjector
from hil.run.lockstep import build_plant, truth_pose_record, truth_record
from hil.run.realtime import AsyncLogWriter, RealtimeLoop
from sim.sensors import DgpsSim, GyroSim
from sim.standins.vehicle import StandinVehicle

BITS_PER_BYTE_8N1 = 10
"""Start bit, 8 data bits, stop bit: a serial line at B baud carries B / 10 bytes/s."""
STANDIN_BAUD = 38400
"""Baud rate of a stand-in pty when no devices file names one (IEC 61162-2 high-speed rate)."""
DEFAULT_VEHICLE_URL = "udpin:127.0.0.1:14550"
"""Where the stand-in vehicle listens without a devices file (14550: MAVLink's customary GCS port)."""
TICK_PERIOD_S = 0.02
"""Longest interval between plant ticks (s): bounds how late a sentence leaves."""
BUDGET_SIMULATION_S = 20.0
"""Simulated seconds of sensor output measured for the byte budget (40 DGPS fixes, 200 headings)."""


# --- what to serve --------------------------------------------------------------------------------

@dataclass(frozen=True)
class NmeaStreamPlan:
    """One NMEA stream: to a pty (``link``: symlink path or None; ``baud``: the line's rate, the
    budget) or to UDP (``endpoint``: a udpout:// string; no baud budget)."""
    name: str
    kind: str                 # "pty" | "udpout"
    link: str | None = None
    baud: int | None = None
    endpoint: str = ""
    field: str = ""           # the devices-file field it mirrors, for messages


@dataclass(frozen=True)
class StandinPlan:
    """Everything to serve; vehicle_url None: no stand-in vehicle. source_path names the devices file."""
    nmea: tuple[NmeaStreamPlan, ...]
    vehicle_url: str | None
    calibration: ActuatorCalibration = ActuatorCalibration()
    source_path: str = ""


def _checked_only(only: Iterable[str]) -> set[str]:
    wanted = set(only)
    unknown = wanted - set(DEVICE_NAMES)
    if unknown:
        raise ValueError(f"unknown device {sorted(unknown)[0]!r} (expected {', '.join(DEVICE_NAMES)})")
    return wanted


def default_plan(only: Iterable[str] = DEVICE_NAMES) -> StandinPlan:
    """Without a devices file: unnamed ptys at 38 400 Bd and the vehicle on udpin:127.0.0.1:14550."""
    wanted = _checked_only(only)
    return StandinPlan(
        nmea=tuple(NmeaStreamPlan(name, "pty", baud=STANDIN_BAUD, field=f"{name}.endpoint")
                   for name in NMEA_SOURCES if name in wanted),
        vehicle_url=DEFAULT_VEHICLE_URL if "actuators" in wanted else None)


def plan_from_devices(devices: Devices, only: Iterable[str] = DEVICE_NAMES) -> StandinPlan:
    """Stand-ins serving what a devices file says the gateway opens (see the module docstring)."""
    wanted = _checked_only(only)
    path = devices.source_path or "devices"
    streams = []
    for device in devices.nmea:
        if device.name in wanted:
            streams.append(mirror_nmea(device.endpoint, device.name, path))
    vehicle_url = None
    if "actuators" in wanted:
        try:
            vehicle_url = mirror_mavlink_url(devices.actuators.endpoint)
        except ValueError as exc:
            raise ConfigError(path, "actuators.endpoint", str(exc)) from None
    return StandinPlan(nmea=tuple(streams), vehicle_url=vehicle_url,
                       calibration=devices.actuators.calibration, source_path=path)


def mirror_nmea(endpoint: Endpoint, name: str, path: str = "devices") -> NmeaStreamPlan:
    """The stream that feeds a gateway reading ``endpoint``; ConfigError when none can."""
    where = f"{name}.endpoint"
    if endpoint.kind == "serial":
        link = Path(endpoint.device)
        if (link.exists() or link.is_symlink()) and not link.is_symlink():
            raise ConfigError(path, where, f"{link} exists and is not a symlink: a real device is "
                                           "there; serve the others with --only")
        return NmeaStreamPlan(name, "pty", link=str(link), baud=endpoint.baud, field=where)
    if endpoint.kind == "udp":
        host = endpoint.host if endpoint.host not in ("", "0.0.0.0", "::") else "127.0.0.1"
        if endpoint.port == 0:
            raise ConfigError(path, where, "udp:// port 0 cannot be served: name the port")
        host_text = f"[{host}]" if ":" in host else host
        return NmeaStreamPlan(name, "udpout", endpoint=f"udpout://{host_text}:{endpoint.port}",
                              field=where)
    raise ConfigError(path, where, f"a stand-in cannot serve {endpoint.kind}:// "
                                   "(only device paths, which become ptys, and udp://)")


def mirror_mavlink_url(url: str) -> str:
    """The vehicle's side of a gateway's MAVLink URL: udpout ↔ udpin, tcp ↔ tcpin."""
    parse_url(url)
    turned = {"udpout:": "udpin:", "udpin:": "udpout:", "tcp:": "tcpin:", "tcpin:": "tcp:"}
    for prefix, other in turned.items():
        if url.startswith(prefix):
            host, _, port = url[len(prefix):].rpartition(":")
            if other in ("udpout:", "tcp:") and host in ("0.0.0.0", "::"):
                host = "127.0.0.1"
            return f"{other}{host}:{port}"
    raise ValueError(f"{url!r}: a stand-in vehicle on a serial line is not supported; use UDP or TCP")


# --- byte budget ----------------------------------------------------------------------------------

def build_sensors(mission: Mission, epoch_utc: datetime) -> dict[str, DgpsSim | GyroSim]:
    """The mission's DGPS and gyro, seeded as hil.run.lockstep seeds them."""
    seed = mission.sim.seed
    return {"dgps": DgpsSim(mission.sim.dgps, mission.frame, np.random.default_rng([seed, 1]),
                            epoch_utc),
            "gyro": GyroSim(mission.sim.gyro, np.random.default_rng([seed, 2]), epoch_utc)}


def measured_bytes_per_second(mission: Mission, duration_s: float = BUDGET_SIMULATION_S
                              ) -> dict[str, float]:
    """Mean bytes/s of each sensor's sentences (CR LF included) over duration_s of a full-rudder
    turn from the mission's initial state, measured on the sensor models themselves."""
    plant = build_plant(mission)
    plant.set_command(mission.sim.actuators.rudder_limit_deg, plant.state.propeller)
    sensors = build_sensors(mission, mission.sim.start_utc)
    total = {name: 0 for name in sensors}
    while plant.t_s < duration_s - 1e-9:
        plant.advance(mission.sim.plant_step_s)
        truth = plant.truth()
        for name, sensor in sensors.items():
            total[name] += sum(len(line) for _, line in sensor.poll(truth))
    return {name: count / duration_s for name, count in total.items()}


@dataclass(frozen=True)
class StreamBudget:
    """A stream's measured rate against its line (bytes/s); budget None for UDP."""
    name: str
    bytes_per_s: float
    budget_bytes_per_s: float | None

    @property
    def fits(self) -> bool:
        return self.budget_bytes_per_s is None or self.bytes_per_s <= self.budget_bytes_per_s


def check_budgets(mission: Mission, plan: StandinPlan) -> dict[str, StreamBudget]:
    """Each stream's budget; ConfigError for the first one that does not fit its baud rate."""
    if not plan.nmea:
        return {}
    rates = measured_bytes_per_second(mission)
    budgets = {}
    for stream in plan.nmea:
        budget = None if stream.baud is None else stream.baud / BITS_PER_BYTE_8N1
        budgets[stream.name] = StreamBudget(stream.name, rates[stream.name], budget)
        if not budgets[stream.name].fits:
            raise ConfigError(plan.source_path or "stand-in devices", stream.field,
                              f"the {stream.name} stream needs {rates[stream.name]:.0f} bytes/s but "
                              f"{stream.baud} baud carries {budget:.0f} (8N1: baud / 10); "
                              "raise the baud rate or lower the sensor's rate in the mission")
    return budgets


# --- the stand-ins --------------------------------------------------------------------------------

@dataclass
class _Stream:
    plan: NmeaStreamPlan
    writer: LineWriter | None
    budget: StreamBudget | None
    sentences: int = 0
    unplugged: bool = False
    retired_written: int = field(default=0)
    retired_dropped: int = field(default=0)


def _open_writer(plan: NmeaStreamPlan) -> LineWriter:
    if plan.kind == "pty":
        return LineWriter.new_pty(plan.link)
    return LineWriter(plan.endpoint)


class StandinDevices:
    """The simulated boat and its devices in real time (see the module docstring).

    ``clock``: monotonic seconds. ``on_event(level, name, message)`` gets every event also logged
    (vehicle watchdog, unplug/replug); it runs on the stand-ins' threads.
    """

    def __init__(self, mission: Mission, plan: StandinPlan, *, truth_log: str | Path | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 on_event: Callable[[str, str, str], None] | None = None,
                 faults: FaultInjector | None = None) -> None:
        from hil.run.boat import epoch_ns_at  # the one mapping of the run clock to epoch time

        self.mission = mission
        self.plan = plan
        self.budgets = check_budgets(mission, plan)
        self._clock = clock
        self._on_event = on_event
        self._t0 = clock()
        self.epoch_ns = epoch_ns_at(self._t0)
        epoch_utc = datetime.fromtimestamp(self.epoch_ns / 1e9, tz=UTC)
        self._plant = build_plant(mission)
        self._sensors = build_sensors(mission, epoch_utc)
        self._lock = threading.Lock()
        self._feedback_values = (self._plant.state.rudder_deg, self._plant.state.propeller)
        self._streams: dict[str, _Stream] = {}
        self._vehicle: StandinVehicle | None = None
        self._loop: RealtimeLoop | None = None
        self._stop_requested = threading.Event()
        self._log: AsyncLogWriter | None = None
        if truth_log is not None:
            self._log = AsyncLogWriter(McapLog(truth_log, run_metadata(mission, "standin", self.epoch_ns),
                                               epoch_ns=self.epoch_ns))
        self.truth_log = None if truth_log is None else Path(truth_log)
        self.commands = 0
        self.last_command: tuple[float, float] = (0.0, self._plant.state.propeller)
        self.faults = faults
        self._delayed: list[tuple[float, str, bytes]] = []  # sentences a fault holds back
        self.loop_stats = None

    # -- clock and events ----------------------------------------------------------------------
    def run_clock(self) -> float:
        """Seconds since the stand-ins were made (plant time, on the monotonic clock)."""
        return self._clock() - self._t0

    def _event(self, level: str, name: str, message: str) -> None:
        if self._log is not None:
            self._log.put(event(quantize_s(self.run_clock()), level, name, message))
        if self._on_event is not None:
            try:
                self._on_event(level, name, message)
            except Exception:  # noqa: BLE001 - a consumer's fault must not stop the boat
                pass

    # -- start ---------------------------------------------------------------------------------
    def start(self) -> dict[str, dict[str, Any]]:
        """Open every endpoint and start the vehicle; return what is served, by device name."""
        for stream_plan in self.plan.nmea:
            self._streams[stream_plan.name] = _Stream(stream_plan, _open_writer(stream_plan),
                                                      self.budgets.get(stream_plan.name))
        if self.plan.vehicle_url is not None:
            self._vehicle = StandinVehicle(self.plan.vehicle_url, self.plan.calibration,
                                           on_command=self._on_command, feedback=self._feedback,
                                           on_event=self._event, clock=self._clock,
                                           armed=True).start()
            # the operator arms the board in MANUAL before the run, as on the lake (a Rover board
            # boots disarmed; the gateway arms only when its devices file says request_arm): armed
            # before start, so its first heartbeat already says so (armed after start, the first
            # one could say "disarmed" and the gateway stop for it)
        return self.served()

    @property
    def vehicle(self) -> StandinVehicle | None:
        """The stand-in actuator board once started (None before, or when not served): the
        operator's side of it, arm(), disarm(), set_mode(), as someone at the boat would."""
        return self._vehicle

    def served(self) -> dict[str, dict[str, Any]]:
        """Per device: where it is served and, for NMEA, its rate against its line's budget."""
        served: dict[str, dict[str, Any]] = {}
        for name, stream in self._streams.items():
            entry: dict[str, Any] = {"kind": stream.plan.kind}
            if stream.plan.kind == "pty":
                entry["path"] = stream.writer.endpoint.device if stream.writer else None
                entry["link"] = stream.plan.link
                entry["baud"] = stream.plan.baud
                device = stream.plan.link or entry["path"]
                entry["gateway_endpoint"] = f"{device}?baud={stream.plan.baud}"
            else:
                entry["endpoint"] = stream.plan.endpoint
                entry["gateway_endpoint"] = "udp://" + stream.plan.endpoint.split("://", 1)[1]
            if stream.budget is not None:
                entry["bytes_per_s"] = round(stream.budget.bytes_per_s, 1)
                entry["budget_bytes_per_s"] = stream.budget.budget_bytes_per_s
            served[name] = entry
        if self._vehicle is not None:
            url = self.plan.vehicle_url
            served["actuators"] = {"kind": "mavlink", "endpoint": url,
                                   "gateway_endpoint": mirror_mavlink_url(url)}
        return served

    # -- the vehicle's side (its thread) --------------------------------------------------------
    def _on_command(self, rudder_cmd_deg: float, propeller_cmd: float) -> None:
        if self.faults is not None:
            stuck_deg = self.faults.stuck_rudder_deg(self.run_clock())
            if stuck_deg is not None:
                rudder_cmd_deg = stuck_deg
        with self._lock:
            self._plant.set_command(rudder_cmd_deg, propeller_cmd)
            self.commands += 1
            self.last_command = (rudder_cmd_deg, propeller_cmd)
        if self._log is not None:
            self._log.put(Record("/standin/command", quantize_s(self.run_clock()),
                                 {"rudder_cmd_deg": rudder_cmd_deg, "propeller_cmd": propeller_cmd}))

    def _feedback(self) -> tuple[float, float]:
        """(rudder deg, propeller units) on the vehicle's feedback: the plant's actual rudder and
        the throttle output last commanded (see the module docstring)."""
        with self._lock:
            throttle_output = self.last_command[1]
        return self._feedback_values[0], throttle_output

    # -- the plant loop ----------------------------------------------------------------------------
    def run(self, duration_s: float | None = None, manage_gc: bool = True) -> None:
        """Sail in real time on this thread until stop() or duration_s (s) has passed."""
        period_s = min(TICK_PERIOD_S, self.mission.sim.plant_step_s)
        self._loop = RealtimeLoop(1.0 / period_s, self._tick, clock=self._clock, manage_gc=manage_gc)
        if self._stop_requested.is_set():
            return
        self.loop_stats = self._loop.run(duration_s)

    def stop(self) -> None:
        """Ask run() to return (from any thread or a signal handler)."""
        self._stop_requested.set()
        if self._loop is not None:
            self._loop.stop()

    def _tick(self, _k: int, deadline_s: float) -> None:
        t_target_s = deadline_s - self._t0
        with self._lock:
            if t_target_s > self._plant.t_s:
                self._plant.advance(t_target_s - self._plant.t_s)
            truth = self._plant.truth()
        self._feedback_values = (truth.rudder_deg, truth.propeller)
        if self.faults is not None and self._vehicle is not None:
            self._vehicle.silent = self.faults.link_down(truth.t_s)
        for name, sensor in self._sensors.items():
            sentences = sensor.poll(truth)
            if self.faults is not None:
                self._delayed += [item for t_emit_s, line in sentences
                                  for item in self.faults.sentence_filter((t_emit_s, name, line))]
                sentences = []
            self._write(name, sentences)
        if self._delayed:
            due = [item for item in self._delayed if item[0] <= truth.t_s + 1e-9]
            self._delayed = [item for item in self._delayed if item[0] > truth.t_s + 1e-9]
            for t_s, name, line in sorted(due, key=lambda item: item[0]):
                self._write(name, [(t_s, line)])
        if self._log is not None:
            self._log.put(truth_record(truth))
            self._log.put(truth_pose_record(truth))
            self._log.put(Record("/actuators/state", quantize_s(truth.t_s),
                                 {"rudder_deg": truth.rudder_deg, "propeller": truth.propeller}))

    def _write(self, name: str, sentences: list[tuple[float, bytes]]) -> None:
        stream = self._streams.get(name)
        if stream is None or stream.writer is None:
            return
        for _t_emit_s, line in sentences:
            stream.writer.write(line)
            stream.sentences += 1

    # -- unplugging (tests, demonstrations) -------------------------------------------------------
    def unplug(self, name: str) -> None:
        """Close a stream's device (its pty and symlink vanish); the sensor keeps sampling."""
        stream = self._streams[name]
        writer, stream.writer = stream.writer, None
        if writer is not None:
            stream.retired_written += writer.written_bytes
            stream.retired_dropped += writer.dropped_bytes
            writer.close()
        stream.unplugged = True
        self._event("warning", f"standin.{name}.unplugged", f"{name} stream closed")

    def replug(self, name: str) -> str:
        """Open the stream again (a new pty behind the same symlink); return its device path."""
        stream = self._streams[name]
        if stream.writer is None:
            stream.writer = _open_writer(stream.plan)
        stream.unplugged = False
        path = stream.writer.device_path
        self._event("info", f"standin.{name}.replugged", f"{name} stream open again on {path}")
        return path

    # -- end -----------------------------------------------------------------------------------
    def close(self) -> dict[str, Any]:
        """Stop the vehicle, close every stream and the truth log; return the run's summary."""
        self.stop()
        if self._vehicle is not None:
            self._vehicle.stop()
        summary = self.summary()
        for stream in self._streams.values():
            if stream.writer is not None:
                stream.retired_written += stream.writer.written_bytes
                stream.retired_dropped += stream.writer.dropped_bytes
                stream.writer.close()
                stream.writer = None
        if self._log is not None:
            self._log.close()
            self._log = None
        return summary

    def summary(self) -> dict[str, Any]:
        """Counters so far: plant time, per stream sentences and bytes, the vehicle's counts."""
        elapsed_s = max(self._plant.t_s, 1e-9)
        streams = {}
        for name, stream in self._streams.items():
            written = stream.retired_written + (stream.writer.written_bytes if stream.writer else 0)
            dropped = stream.retired_dropped + (stream.writer.dropped_bytes if stream.writer else 0)
            streams[name] = {"sentences": stream.sentences, "written_bytes": written,
                             "dropped_bytes": dropped, "bytes_per_s": written / elapsed_s,
                             "budget_bytes_per_s": stream.budget.budget_bytes_per_s
                             if stream.budget else None}
        stats = self.loop_stats
        summary: dict[str, Any] = {
            "plant_seconds": round(self._plant.t_s, 3), "streams": streams, "commands": self.commands,
            "plant_overruns": stats.overruns if stats else 0,
            "truth_log": str(self.truth_log) if self.truth_log else None}
        if self._vehicle is not None:
            summary["vehicle"] = dict(self._vehicle.counts)
        return summary
