"""Lockstep simulation: plant and gateway advanced together in simulated time, as fast as the
machine allows. Sentences travel as bytes through the same intake and parsers as on the boat.

Timing model. The plant integrates at its own step (mission.sim.plant_step_s); after each plant
step the sensors are polled and emit sentences stamped with their emission time. At each control
tick t_k = k / rate_hz, every sentence emitted since the previous tick is decoded (receive time =
emission time), the actuators' actual state is sampled, the gateway steps, and its command holds
until the next tick (zero computation delay).

The log is written by a child process (hil/log/logprocess.py), so the run uses both cores.
"""
from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hil.run.intake import Intake
from hil.log.logprocess import LogProcess
from hil.config.mission import Mission
from hil.core.records import Record, quantize_s
from hil.log.runmeta import run_metadata
from hil.base.samples import ActuatorState
from hil.core.step import Gateway
from sim.actuators import steady_state_propeller
from sim.plant import BlueLadyPlant, PlantState
from sim.sensors import DgpsSim, GyroSim
from sim.truth import Truth


@dataclass(frozen=True)
class LockstepResult:
    log_path: Path
    sim_seconds: float
    wall_seconds: float
    ticks: int
    finished: bool
    legs_completed: int
    legs_total: int
    rejected: dict[str, int]


def truth_record(truth: Truth) -> Record:
    return Record("/sim/truth", truth.t_s, {
        "x_m": truth.north_m, "y_m": truth.east_m, "psi_deg": truth.psi_deg,
        "u_m_s": truth.u_m_s, "v_m_s": truth.v_m_s, "r_deg_s": truth.r_deg_s})


Sentence = tuple[float, str, bytes]
"""A sentence on its way to the gateway: (arrival time on the run clock, s; source port; bytes)."""

SentenceFilter = Callable[[Sentence], list[Sentence]]
"""What the wire does to one emitted sentence before the gateway hears it: [] drops it, one item
passes it (possibly altered, delayed or on another port), several inject more. Fault injection and
the tests of hostile input use it; times must not be earlier than the emission."""


def poll_sensors(sensors, truth: Truth, sentence_filter: SentenceFilter | None = None) -> list[Sentence]:
    """Sentences the sensors emit up to truth.t_s: (emission time on the run clock, source, bytes),
    passed through sentence_filter when one is given."""
    emitted = [(quantize_s(t_s), source, line) for source, sensor in sensors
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


def run_lockstep(mission: Mission, log_path: str | Path, duration_s: float | None = None,
                 progress: Callable[[float], None] | None = None, *,
                 sentence_filter: SentenceFilter | None = None) -> LockstepResult:
    """Sail the mission in simulated time until it finishes or duration_s (default: the mission's
    max_duration_s) has passed; every signal goes to the MCAP log at log_path. sentence_filter, if
    given, stands between the sensors and the gateway (see SentenceFilter)."""
    duration_s = mission.max_duration_s if duration_s is None else duration_s
    # the run allocates many short-lived objects and no cycles worth collecting during it: freeze
    # what start-up made and collect rarely (as the real-time loop does, hil/run/realtime.py)
    thresholds = gc.get_threshold()
    gc.collect()
    gc.freeze()
    gc.set_threshold(50_000, 50, 50)
    try:
        return _sail(mission, log_path, duration_s, progress, sentence_filter)
    finally:
        gc.set_threshold(*thresholds)
        gc.unfreeze()


def _sail(mission: Mission, log_path: str | Path, duration_s: float,
          progress: Callable[[float], None] | None,
          sentence_filter: SentenceFilter | None) -> LockstepResult:
    seed = mission.sim.seed
    plant = build_plant(mission)
    sensors = (("dgps", DgpsSim(mission.sim.dgps, mission.frame, np.random.default_rng([seed, 1]),
                                mission.sim.start_utc)),
               ("gyro", GyroSim(mission.sim.gyro, np.random.default_rng([seed, 2]),
                                mission.sim.start_utc)))
    gateway = Gateway(mission)
    intake = Intake()
    dt_s = 1.0 / mission.rate_hz
    epoch_ns = round(mission.sim.start_utc.timestamp() * 1e9)
    in_flight: list[Sentence] = []
    wall_start = time.perf_counter()
    tick = 0
    finished = False
    with LogProcess(log_path, run_metadata(mission, "sim", epoch_ns), epoch_ns=epoch_ns) as log:
        truth = plant.truth()
        in_flight.extend(poll_sensors(sensors, truth, sentence_filter))
        while True:
            t_tick = quantize_s(tick * dt_s)
            samples = []
            # a sentence delayed past this tick (by the filter) waits for the tick it arrives in
            due = [s for s in in_flight if s[0] <= t_tick + 1e-9]
            in_flight[:] = [s for s in in_flight if s[0] > t_tick + 1e-9]
            for t_emit, source, line in sorted(due, key=lambda s: s[0]) if sentence_filter else due:
                sample, records = intake.receive(source, t_emit, line)
                log.write_records(records)
                if sample is not None:
                    samples.append(sample)
            samples.append(ActuatorState(t_tick, truth.rudder_deg, truth.propeller))
            exec_start = time.perf_counter()
            result = gateway.step(t_tick, samples)
            exec_s = time.perf_counter() - exec_start
            plant.set_command(result.command.rudder_cmd_deg, result.command.propeller_cmd)
            log.write_records(result.records)
            log.write_record(truth_record(truth))
            log.write_record(Record("/loop", t_tick, {"tick": tick, "latency_s": 0.0,
                                                      "exec_s": exec_s, "overrun": False}))
            if progress is not None:
                progress(t_tick)
            if result.finished or t_tick >= duration_s - 1e-9:
                finished = result.finished
                break
            tick += 1
            t_next = tick * dt_s
            while plant.t_s < t_next - 1e-9:
                plant.advance(min(mission.sim.plant_step_s, t_next - plant.t_s))
                truth = plant.truth()
                in_flight.extend(poll_sensors(sensors, truth, sentence_filter))
    return LockstepResult(log_path=Path(log_path), sim_seconds=tick * dt_s,
                          wall_seconds=time.perf_counter() - wall_start, ticks=tick + 1,
                          finished=finished, legs_completed=gateway.legs_completed,
                          legs_total=mission.route.legs_total, rejected=dict(intake.rejected))
