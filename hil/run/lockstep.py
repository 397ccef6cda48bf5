"""Lockstep simulation: plant and gateway advanced together in simulated time, as fast as the
machine allows. Sentences travel as bytes through the same intake and parsers as on the boat.

Timing model. The plant integrates at its own step (mission.sim.plant_step_s); after each plant
step the sensors are polled and emit sentences stamped with their emission time. At each control
tick t_k = k / rate_hz, every sentence emitted since the previous tick is decoded (receive time =
emission time), the actuators' actual state is sampled, the gateway steps, and its command holds
until the next tick (zero computation delay).

The log is written by a child process (hil/log/logprocess.py), so the run uses both cores.

Watching it (``hil sim --live``): with ``live=(host, port)`` the same records are also served over
the Foxglove WebSocket protocol (hil/log/live.py), and with ``pace=F`` each tick waits until
F × real time has passed since the start (F = 1: real time), so a viewer can follow the mission.
"""
from __future__ import annotations

import dataclasses
import gc
import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hil.base.samples import ActuatorCommand, ActuatorState
from hil.config.mission import Mission
from hil.core.map_messages import TRUTH_BODY_FRAME, frame_transform
from hil.core.records import Record, make_record, quantize_s
from hil.core.step import Gateway
from hil.log.contract import LOCKSTEP_TOPICS
from hil.log.logprocess import LogProcess
from hil.log.runmeta import run_metadata
from hil.run.intake import Intake
from hil.run.result import RunResult
from hil.run.tick import Sentence, run_tick
from sim.actuators import steady_state_propeller
from sim.plant import BlueLadyPlant, PlantState
from sim.sensors import DgpsSim, GyroSim
from sim.truth import Truth


def truth_record(truth: Truth, t_s: float | None = None) -> Record:
    """/sim/truth at t_s, the quantized tick the truth belongs to (default: the plant's own time,
    quantized). Lockstep passes its tick: the plant's clock is a sum of float steps and can lie a
    nanosecond before the tick after rounding."""
    return make_record(("/sim/truth", quantize_s(truth.t_s if t_s is None else t_s),
                        truth_message(truth)))


def truth_message(truth: Truth) -> dict[str, float]:
    """/sim/truth's message: the true pose (m, deg) and velocities (m/s, deg/s)."""
    return {"x_m": truth.north_m, "y_m": truth.east_m, "psi_deg": truth.psi_deg,
            "u_m_s": truth.u_m_s, "v_m_s": truth.v_m_s, "r_deg_s": truth.r_deg_s}


def truth_pose_record(truth: Truth, t_s: float | None = None) -> Record:
    """/sim/truth/pose: the true pose as foxglove.FrameTransform map → truth/base_link, at t_s as
    truth_record stamps it."""
    return make_record(("/sim/truth/pose", quantize_s(truth.t_s if t_s is None else t_s),
                        frame_transform(TRUTH_BODY_FRAME, truth.north_m, truth.east_m, truth.psi_deg)))


SentenceFilter = Callable[[Sentence], list[Sentence]]
"""What the wire does to one emitted sentence before the gateway hears it: [] drops it, one item
passes it (possibly altered, delayed or on another port), several inject more. Fault injection and
the tests of hostile input use it; times must not be earlier than the emission."""


class ActuatorWire(Protocol):
    """What the actuator link does between the gateway and the plant (fault injection,
    hil/run/faults.py): feedback None does not reach the gateway; command None does not reach the
    plant (it keeps the last one)."""

    def feedback(self, state: ActuatorState) -> ActuatorState | None: ...

    def command(self, t_s: float, command: ActuatorCommand) -> ActuatorCommand | None: ...


def poll_sensors(sensors, truth: Truth, sentence_filter: SentenceFilter | None = None) -> list[Sentence]:
    """Sentences the sensors emit up to truth.t_s: (emission time on the run clock, source, bytes),
    passed through sentence_filter when one is given."""
    # quantize_s written out: this runs after every plant step
    emitted = [(round(t_s * 1e9) / 1e9, source, line) for source, sensor in sensors
               for t_s, line in sensor.poll(truth)]
    if sentence_filter is None:
        return emitted
    return [(quantize_s(t_s), source, line) for sentence in emitted
            for t_s, source, line in sentence_filter(sentence)]


def build_plant(mission: Mission) -> BlueLadyPlant:
    initial = mission.sim.initial
    return BlueLadyPlant(actuators=mission.sim.actuators, environment=mission.sim.environment,
                         step_s=mission.sim.plant_step_s,
                         initial=PlantState(north_m=initial.north_m, east_m=initial.east_m,
                                            psi_rad=np.radians(initial.psi_deg),
                                            u_m_s=initial.u_m_s, v_m_s=0.0, r_rad_s=0.0,
                                            rudder_deg=0.0,
                                            propeller=steady_state_propeller(initial.u_m_s)),
                         weather_rng=np.random.default_rng([mission.sim.seed, 3]))


LogWriter = Callable[[Path, dict[str, dict[str, str]], int], Any]
"""Opens the run's log: (path, metadata, epoch_ns) -> a context manager with write_record and
write_records. LogProcess (the default: the writer on the other core) or McapLog (in this process,
for a batch whose workers already fill every core); both write the same file byte for byte."""


def run_lockstep(mission: Mission, log_path: str | Path, duration_s: float | None = None,
                 progress: Callable[[float], None] | None = None, *,
                 sentence_filter: SentenceFilter | None = None,
                 metadata: dict[str, dict[str, str]] | None = None,
                 log_writer: LogWriter = LogProcess,
                 actuator_wire: ActuatorWire | None = None,
                 live: tuple[str, int] | None = None, pace: float | None = None) -> RunResult:
    """Sail the mission in simulated time until it finishes or duration_s (default: the mission's
    max_duration_s) has passed; every signal goes to the MCAP log at log_path. sentence_filter, if
    given, stands between the sensors and the gateway (see SentenceFilter); actuator_wire between
    the gateway and the actuators (see ActuatorWire). metadata: more MCAP metadata records beside
    hil.log.runmeta's (a batch case's "batch" record); the run's seed is always written (run.seed)."""
    duration_s = mission.max_duration_s if duration_s is None else duration_s
    # the run allocates many short-lived objects and no cycles worth collecting during it: freeze
    # what start-up made and collect rarely (as the real-time loop does, hil/run/realtime.py)
    thresholds = gc.get_threshold()
    gc.collect()
    gc.freeze()
    gc.set_threshold(50_000, 50, 50)
    try:
        return _sail(mission, log_path, duration_s, progress, sentence_filter, metadata, log_writer,
                     actuator_wire, live, pace)
    finally:
        gc.set_threshold(*thresholds)
        gc.unfreeze()


class _SimulatedWorld:
    """The plant, its sensors, and the sentences on their way to the gateway (delayed ones wait)."""

    def __init__(self, mission: Mission, sentence_filter: SentenceFilter | None) -> None:
        seed = mission.sim.seed
        self.plant = build_plant(mission)
        self._sensors = (
            ("dgps", DgpsSim(mission.sim.dgps, mission.frame, np.random.default_rng([seed, 1]),
                             mission.sim.start_utc)),
            ("gyro", GyroSim(mission.sim.gyro, np.random.default_rng([seed, 2]),
                             mission.sim.start_utc)))
        self._filter = sentence_filter
        self._plant_step_s = mission.sim.plant_step_s
        self.truth = self.plant.truth()
        self._in_flight: list[Sentence] = poll_sensors(self._sensors, self.truth, sentence_filter)

    def arrivals(self, t_tick: float) -> list[Sentence]:
        """The sentences arrived by t_tick (s), in arrival order; a sentence delayed past this tick
        (by the filter) waits for the tick it arrives in."""
        in_flight = self._in_flight
        due = [s for s in in_flight if s[0] <= t_tick + 1e-9]
        self._in_flight = [s for s in in_flight if s[0] > t_tick + 1e-9]
        return sorted(due, key=lambda s: s[0]) if self._filter else due

    def advance_to(self, t_s: float) -> None:
        """Integrate the plant up to t_s (s), polling the sensors after each plant step."""
        plant, step_s, sensors, sentence_filter = (self.plant, self._plant_step_s, self._sensors,
                                                   self._filter)
        last_step_s = t_s - 1e-9
        plant_t_s = plant.t_s
        while plant_t_s < last_step_s:
            plant.advance(min(step_s, t_s - plant_t_s))
            plant_t_s = plant.t_s
            if plant_t_s < last_step_s:  # a step inside the tick: its truth only if a sensor reads it
                truth: Truth | _TruthOnDemand = _TruthOnDemand(plant)
            else:
                truth = self.truth = plant.truth()
            self._in_flight += poll_sensors(sensors, truth, sentence_filter)


    def sample(self, truth: Truth) -> None:
        """The sensors polled at the plant's truth (a plant stepped by someone else: the firmware's
        frames, hil.run.sitl_lockstep)."""
        self.truth = truth
        self._in_flight.extend(poll_sensors(self._sensors, truth, self._filter))


class _TruthOnDemand:
    """The plant's truth now, built only when a sensor reads more than its time t_s (s). Between
    the ticks the sensors mostly only hand out what is due (their sample instants fall on the
    ticks), so the plant's truth() after such a step was mostly thrown away. It is read at once,
    before the plant moves on, so what it gives is the truth() of that step. (Each field but t_s
    is a property: a __getattr__ would slow every read of t_s too.)"""

    __slots__ = ("t_s", "_plant", "_truth")

    def __init__(self, plant: BlueLadyPlant) -> None:
        self.t_s = plant.t_s
        self._plant = plant
        self._truth: Truth | None = None

    def _built(self) -> Truth:
        if self._truth is None:
            self._truth = self._plant.truth()
        return self._truth


def _on_demand(name: str) -> property:
    return property(lambda self: getattr(self._built(), name), doc=f"Truth.{name}")


for _field in dataclasses.fields(Truth):
    if _field.name != "t_s":
        setattr(_TruthOnDemand, _field.name, _on_demand(_field.name))


def _open_log(stack: ExitStack, log_writer: LogWriter, log_path: Path,
              metadata: dict[str, dict[str, str]], epoch_ns: int,
              live: tuple[str, int] | None) -> Any:
    """The run's log (and the live view beside it), each closed by the stack on every way out."""
    server = None
    if live is not None:
        from hil.log.liveprocess import LiveProcess  # here: foxglove only for a run watched live

        server = LiveProcess(*live, epoch_ns=epoch_ns, topics=LOCKSTEP_TOPICS)
        stack.callback(server.close)
    file_log = stack.enter_context(log_writer(log_path, metadata, epoch_ns))
    if server is None:
        return file_log
    from hil.log.live import Tee

    return Tee(file_log, server)


def _sail(mission: Mission, log_path: str | Path, duration_s: float,
          progress: Callable[[float], None] | None,
          sentence_filter: SentenceFilter | None, metadata: dict[str, dict[str, str]] | None,
          log_writer: LogWriter, actuator_wire: ActuatorWire | None,
          live: tuple[str, int] | None, pace: float | None) -> RunResult:
    world = _SimulatedWorld(mission, sentence_filter)
    gateway, intake = Gateway(mission), Intake()
    epoch_ns = round(mission.sim.start_utc.timestamp() * 1e9)
    meta = run_metadata(mission, "sim", epoch_ns, metadata)
    meta["run"]["seed"] = str(mission.sim.seed)
    wall_start = time.perf_counter()
    with ExitStack() as stack:
        log = _open_log(stack, log_writer, Path(log_path), meta, epoch_ns, live)
        tick, t_tick, finished = _ticks(mission, duration_s, world, gateway, intake, log, progress,
                                        actuator_wire, pace, wall_start)
        final_records, no_fix_reason = intake.finish(t_tick, gateway.plausibility)
        log.write_records(final_records)
    return RunResult(log_path=Path(log_path), run_seconds=tick * (1.0 / mission.rate_hz),
                     wall_seconds=time.perf_counter() - wall_start, ticks=tick + 1,
                     finished=finished, legs_completed=gateway.legs_completed,
                     legs_total=mission.route.legs_total,
                     stopped_by="finished" if finished else "duration",
                     rejected=dict(intake.rejected), sentences=intake.summary(),
                     plausibility=gateway.plausibility.counts(), no_fix_reason=no_fix_reason)


def _ticks(mission: Mission, duration_s: float, world: _SimulatedWorld, gateway: Gateway,
           intake: Intake, log: Any, progress: Callable[[float], None] | None,
           actuator_wire: ActuatorWire | None, pace: float | None,
           wall_start: float) -> tuple[int, float, bool]:
    """Tick until the route is finished or duration_s (s) has passed; return the last tick's
    number and time (s) and whether the route was finished."""
    dt_s = 1.0 / mission.rate_hz
    tick = 0
    while True:
        t_tick = quantize_s(tick * dt_s)
        truth = world.truth
        arrivals: list[Sentence | ActuatorState] = world.arrivals(t_tick)
        state = ActuatorState(t_tick, truth.rudder_deg, truth.propeller)
        if actuator_wire is not None:
            state = actuator_wire.feedback(state)
        if state is not None:
            arrivals.append(state)
        exec_start = time.perf_counter()
        result, tick_records = run_tick(gateway, intake, t_tick, arrivals)
        exec_s = time.perf_counter() - exec_start
        command = (result.command if actuator_wire is None
                   else actuator_wire.command(t_tick, result.command))
        if command is not None:
            world.plant.set_command(command.rudder_cmd_deg, command.propeller_cmd)
        # t_tick is quantized already: the truth's records stamped with it directly
        tick_records += (
            make_record(("/sim/truth", t_tick, truth_message(truth))),
            make_record(("/sim/truth/pose", t_tick, frame_transform(
                TRUTH_BODY_FRAME, truth.north_m, truth.east_m, truth.psi_deg))),
            make_record(("/loop", t_tick, {"tick": tick, "latency_s": 0.0, "exec_s": exec_s,
                                           "overrun": False})))
        log.write_records(tick_records)  # once a tick, in the order made
        if progress is not None:
            progress(t_tick)
        if pace is not None:  # watched live: hold each tick to pace × real time
            wait_s = wall_start + t_tick / pace - time.perf_counter()
            if wait_s > 0.0:
                time.sleep(wait_s)
        if result.finished or t_tick >= duration_s - 1e-9:
            return tick, t_tick, result.finished
        tick += 1
        world.advance_to(tick * dt_s)
