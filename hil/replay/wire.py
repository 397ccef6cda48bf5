"""Wire-mode replay: a log's recorded NMEA sentences played out over pseudo-terminals, serial ports
or UDP at their recorded timing (or N times faster), and its recorded actuator feedback served by a
MAVLink stand-in autopilot, so the gateway (`hil run`) or any outside NMEA consumer, such as a
chart plotter, runs against real recorded data.

Timing: sentence i, recorded at run time t_i, is written at wall time
start + (t_i − t_first) / speed on a monotonic clock (absolute deadlines, so lateness never
accumulates); sentences recorded at the same instant go out back to back, in recorded order. Each
sentence is written with CR LF, one write (one UDP datagram) per sentence, by drivers.transport's
LineWriter: a pseudo-terminal (``pty`` or ``pty:LINK`` for a symlink at LINK, as udev names a USB
adapter), a serial device or pyserial URL, or ``udpout://HOST:PORT``. The DGPS and the gyro may
share one endpoint (one multiplexed NMEA stream, as chart plotters take it).

Actuator feedback: the recorded /actuators/state (the rudder and propeller the boat had) is served
by sim.standins.vehicle.StandinVehicle on a pymavlink URL (e.g. ``udpin:127.0.0.1:14551``) as
SERVO_OUTPUT_RAW, converted to PWM by the calibration (hence quantized to 1 µs of PWM); its value
at any moment is the last recorded state at or before the replay's run time. Commands the gateway
sends are accepted and counted, and change nothing: the recording decides what the boat did.
"""
from __future__ import annotations

import bisect
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from drivers.calibration import ActuatorCalibration
from drivers.transport import LineWriter
from hil.log.loginfo import Progress, check_complete
from hil.log.mcaplog import LogError, iter_log, read_metadata

NMEA_TOPICS = {"/dgps/nmea": "dgps", "/gyro/nmea": "gyro"}
ACTUATOR_TOPIC = "/actuators/state"
# Longest single sleep, s: keeps stop() prompt.
MAX_SLEEP_S = 0.1


@dataclass(frozen=True)
class WireRecording:
    """Sentences (run time s, source, bytes with CR LF) and actuator states (t_s, rudder_deg,
    propeller) of a log, in recorded order."""
    path: Path
    sentences: list[tuple[float, str, bytes]]
    actuator_t_s: list[float]
    actuator_states: list[tuple[float, float]]

    @property
    def t_first_s(self) -> float:
        return self.sentences[0][0]

    @property
    def duration_s(self) -> float:
        return self.sentences[-1][0] - self.sentences[0][0]


def load_wire_recording(path: str | Path, start_s: float = 0.0,
                        duration_s: float | None = None) -> WireRecording:
    """The NMEA and actuator streams of a log; start_s/duration_s (s from the first sentence)
    select a window. LogError if the log has no sentences."""
    path = check_complete(path)
    metadata = read_metadata(path)
    epoch_ns = int(metadata.get("run", {}).get("epoch_ns", "0") or 0)
    sentences, actuator_t, actuator = [], [], []
    rows = sorted(iter_log(path, [*NMEA_TOPICS, ACTUATOR_TOPIC]), key=lambda row: (row[1], row[2]))
    for topic, log_time_ns, _sequence, message in rows:
        t_s = (log_time_ns - epoch_ns) / 1e9
        if topic == ACTUATOR_TOPIC:
            actuator_t.append(t_s)
            actuator.append((float(message["rudder_deg"]), float(message["propeller"])))
        else:
            text = message.get("sentence")
            if not isinstance(text, str):
                raise LogError(f"{path}: {topic} message without a sentence string")
            sentences.append((t_s, NMEA_TOPICS[topic], text.encode("ascii", "replace") + b"\r\n"))
    if not sentences:
        raise LogError(f"{path}: no /dgps/nmea or /gyro/nmea sentences; nothing to play")
    first = sentences[0][0] + start_s
    last = first + duration_s if duration_s is not None else float("inf")
    window = [s for s in sentences if first - 1e-9 <= s[0] <= last + 1e-9]
    if not window:
        raise LogError(f"{path}: no sentences between {start_s:g} s and "
                       f"{start_s + (duration_s or 0):g} s")
    return WireRecording(path, window, actuator_t, actuator)


def open_writer(spec: str) -> LineWriter:
    """A LineWriter for ``pty``, ``pty:LINK`` or any drivers.endpoint sending form."""
    if spec == "pty":
        return LineWriter.new_pty()
    if spec.startswith("pty:"):
        return LineWriter.new_pty(spec[4:])
    return LineWriter(spec)


class RecordedActuators:
    """The recorded actuator state at the replay's current run time (sample and hold)."""

    def __init__(self, recording: WireRecording, run_time: Callable[[], float]) -> None:
        self._t, self._states = recording.actuator_t_s, recording.actuator_states
        self._run_time = run_time
        self.commands = 0

    def feedback(self) -> tuple[float, float]:
        i = bisect.bisect_right(self._t, self._run_time()) - 1
        return self._states[max(i, 0)] if self._states else (0.0, 0.0)

    def on_command(self, rudder_cmd_deg: float, propeller_cmd: float) -> None:
        self.commands += 1


@dataclass
class WireReplayResult:
    log: str
    endpoints: dict[str, str]
    speed: float
    sentences: dict[str, int]
    written_bytes: int
    dropped_bytes: int
    wall_seconds: float
    recorded_seconds: float
    max_late_s: float
    start_monotonic_s: float
    stopped: bool
    actuators: dict | None = None
    commands_received: int = 0
    sent: list[tuple[float, str]] = field(default_factory=list, repr=False)

    def to_json_dict(self) -> dict:
        return {"log": self.log, "mode": "wire", "endpoints": self.endpoints, "speed": self.speed,
                "sentences": self.sentences, "written_bytes": self.written_bytes,
                "dropped_bytes": self.dropped_bytes, "wall_seconds": self.wall_seconds,
                "recorded_seconds": self.recorded_seconds, "max_late_s": self.max_late_s,
                "stopped": self.stopped, "actuators": self.actuators,
                "commands_received": self.commands_received}


class WirePlayer:
    """Plays a WireRecording onto writers, one per source (the same writer may serve both).

    Use: ``player = WirePlayer(recording, {"dgps": "pty", "gyro": "udpout://127.0.0.1:10111"})``,
    read :attr:`endpoints` (the device paths to give the consumer), then :meth:`play` (blocking;
    :meth:`stop` from another thread ends it) and :meth:`close`.
    """

    def __init__(self, recording: WireRecording, outputs: dict[str, str], speed: float = 1.0,
                 actuators_url: str | None = None,
                 calibration: ActuatorCalibration | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not speed > 0 or speed == float("inf"):
            raise ValueError(f"speed must be a finite number > 0, got {speed}")
        missing = {source for _, source, _ in recording.sentences} - set(outputs)
        if missing:
            raise ValueError(f"no output for the recorded {', '.join(sorted(missing))} sentences")
        self.recording, self.speed, self._clock = recording, speed, clock
        self._stop = threading.Event()
        self._start_s: float | None = None
        self.writers: dict[str, LineWriter] = {}
        self.actuators: RecordedActuators | None = None
        self.vehicle = None
        shared: dict[str, LineWriter] = {}
        try:
            for source, spec in outputs.items():
                if spec in shared:  # one stream for both sources (a bare "pty" is never shared)
                    self.writers[source] = shared[spec]
                    continue
                self.writers[source] = open_writer(spec)
                if spec != "pty":
                    shared[spec] = self.writers[source]
        except Exception:
            self.close()
            raise
        if actuators_url is not None:
            from sim.standins.vehicle import StandinVehicle  # pymavlink only when asked for

            self.actuators = RecordedActuators(recording, self.run_time)
            rate_hz = min(10.0 * speed, 200.0)
            self.vehicle = StandinVehicle(actuators_url, calibration or ActuatorCalibration(),
                                          on_command=self.actuators.on_command,
                                          feedback=self.actuators.feedback, clock=clock,
                                          feedback_rate_hz=rate_hz,
                                          # a player of recorded feedback at the recording's rate,
                                          # not a Rover: armed, streaming unasked
                                          behaviour="generic")
            self.vehicle.start()

    @property
    def endpoints(self) -> dict[str, str]:
        """Where each source is written: device path (a pty's slave or its link) or address."""
        return {source: writer.device_path or str(writer.endpoint)
                for source, writer in self.writers.items()}

    @property
    def start_monotonic_s(self) -> float | None:
        """Clock time of the first sentence's deadline (None before play)."""
        return self._start_s

    def run_time(self) -> float:
        """The recording's run time now (s): t_first before play, then it advances at speed."""
        if self._start_s is None:
            return self.recording.t_first_s
        return self.recording.t_first_s + (self._clock() - self._start_s) * self.speed

    def stop(self) -> None:
        self._stop.set()

    def play(self, start_delay_s: float = 0.0, progress: Progress | None = None) -> WireReplayResult:
        sentences = self.recording.sentences
        t_first = self.recording.t_first_s
        self._start_s = start = self._clock() + start_delay_s
        counts: Counter[str] = Counter()
        sent: list[tuple[float, str]] = []
        max_late_s = 0.0
        n = len(sentences)
        for i, (t_s, source, line) in enumerate(sentences):
            deadline = start + (t_s - t_first) / self.speed
            while (remaining := deadline - self._clock()) > 0 and not self._stop.is_set():
                self._stop.wait(min(remaining, MAX_SLEEP_S))
            if self._stop.is_set():
                break
            self.writers[source].write(line)
            now = self._clock()
            max_late_s = max(max_late_s, now - deadline)
            counts[source] += 1
            sent.append((now, source))
            if progress is not None and i % 200 == 0:
                progress(i, n)
        if progress is not None:
            progress(sum(counts.values()), n)
        writers = set(self.writers.values())
        return WireReplayResult(
            log=str(self.recording.path), endpoints=self.endpoints, speed=self.speed,
            sentences=dict(counts), written_bytes=sum(w.written_bytes for w in writers),
            dropped_bytes=sum(w.dropped_bytes for w in writers),
            wall_seconds=self._clock() - start, recorded_seconds=self.recording.duration_s,
            max_late_s=max_late_s, start_monotonic_s=start, stopped=self._stop.is_set(),
            actuators=dict(self.vehicle.counts) if self.vehicle is not None else None,
            commands_received=self.actuators.commands if self.actuators is not None else 0,
            sent=sent)

    def close(self) -> None:
        if self.vehicle is not None:
            self.vehicle.stop()
            self.vehicle = None
        for writer in set(self.writers.values()):
            writer.close()
        self.writers = {}

    def __enter__(self) -> WirePlayer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
