"""The simulated boat in real time with the real firmware as its autopilot board: ArduPilot Rover
SITL (``--speedup 1``) steps the mission's plant over its JSON backend, the DGPS and gyro stand-ins
read that plant, and the gateway (`hil run --sim --autopilot ardupilot`) talks MAVLink to the
firmware itself instead of to the stand-in vehicle (hil.run.standins).

Usage (``hil devices --autopilot ardupilot``, a subprocess of `hil run --sim`)::

    standins = FirmwareStandins(mission, plan, workdir, truth_log=path)
    served = standins.start()          # physics, ardurover, ptys; waits for EKF and arming
    standins.gateway_devices_toml()    # the devices file that reaches them
    standins.run(duration_s)           # until stop() or the duration
    standins.close()

The firmware paces itself at real time (SITL's clock is the wall clock at speedup 1); each frame's
plant truth is polled by the same sensors, seeds and UTC mapping as hil.run.standins', and every
sentence due goes to its pty at once (frames at SIM_RATE_HZ: a sentence leaves within one frame of
its emission time). The gateway's link connects to the firmware's serial1 (tcp 5762 + 10·instance);
the stand-ins' own connection on serial0 (which SITL waits for before it starts) is the operator at
the boat: MANUAL and arming asked for, nothing commanded (system id 254, so the gateway's 255 is
the board's one RC override source). The plant lies at rest until the firmware is armed in MANUAL
with its EKF on our position (hil.run.sitl_session), then sails; the stand-ins report ready only
then, so the gateway starts on a board that is ready, as on the lake.

Faults: the sentence filter of the injector as hil.run.standins applies it; the firmware's own link
faults are its own (``actuator_link_down`` and ``rudder_stuck`` act on the stand-in vehicle only).

Truth log (optional MCAP): ``/sim/truth`` and ``/actuators/state`` (the rudder and propeller the
plant was commanded by the firmware's servo outputs) every ``TRUTH_EVERY`` frames, on the run clock
mapped to epoch time as the gateway's (hil.run.boat.epoch_ns_at).
"""
from __future__ import annotations

import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from drivers.transport import LineWriter
from hil.config.mission import Mission
from hil.core.records import Record, quantize_s
from hil.log.mcaplog import McapLog
from hil.log.runmeta import run_metadata
from hil.run.boat import epoch_ns_at
from hil.run.faults import FaultInjector
from hil.run.lockstep import truth_record
from hil.run.realtime import AsyncLogWriter
from hil.run.sitl_session import FirmwareError, FirmwareSession
from hil.run.standins import StandinPlan, build_sensors, check_budgets
from sim.sitl.physics import FrameRecord

REALTIME_RATE_HZ = 100
"""SIM_RATE_HZ at speedup 1: 10 ms between frames, the stand-ins' sentence timing."""
SERIAL1_OFFSET = 2
"""The gateway's port: the firmware's serial1 (serial0's port + 2)."""
OPERATOR_SYSTEM_ID = 254
TRUTH_EVERY = 2
"""Frames between truth records (50 Hz at 100 Hz frames, as hil.run.standins' ticks)."""


class FirmwareStandins:
    """The stand-in DGPS and gyro on the plant the firmware steps in real time (module docstring)."""

    def __init__(self, mission: Mission, plan: StandinPlan, workdir: Path, *,
                 truth_log: str | Path | None = None, faults: FaultInjector | None = None) -> None:
        self.mission, self.plan, self.faults = mission, plan, faults
        self.budgets = check_budgets(mission, plan)   # a stream its line cannot carry: refused
        self._streams: dict[str, LineWriter] = {}
        self._sentences = {stream.name: 0 for stream in plan.nmea}
        self._sensors: dict[str, Any] = {}
        self._t0: float | None = None
        self._frames = 0
        self._stop = threading.Event()
        self._log: AsyncLogWriter | None = None
        self.truth_log = None if truth_log is None else Path(truth_log)
        self.session = FirmwareSession(mission, Path(workdir) / "sitl", on_frame=self._frame,
                                       speedup=1.0, rate_hz=REALTIME_RATE_HZ, private_network=False,
                                       system_id=OPERATOR_SYSTEM_ID)

    def start(self) -> dict[str, dict[str, Any]]:
        """Open the ptys, start the firmware on the plant, wait until it is ready; what is served."""
        for stream in self.plan.nmea:
            self._streams[stream.name] = LineWriter.new_pty(stream.link)
        self.session.start()
        self.session.wait_for(lambda: self.session.ready() or self._stop.is_set(),
                              "EKF, arming and MANUAL from the firmware")
        if self._stop.is_set():
            raise FirmwareError("stopped before the firmware was ready")
        self._t0 = time.monotonic()
        epoch_ns = epoch_ns_at(self._t0)
        self._sensors = build_sensors(self.mission, datetime.fromtimestamp(epoch_ns / 1e9, tz=UTC))
        if self.truth_log is not None:
            self._log = AsyncLogWriter(McapLog(self.truth_log, run_metadata(
                self.mission, "standin-ardupilot", epoch_ns), epoch_ns=epoch_ns))
        self.session.physics.release()
        self.session.wait_for(lambda: not self.session.physics.held, "the plant's release")
        return self.served()

    @property
    def gateway_url(self) -> str:
        return f"tcp:127.0.0.1:{self.session.sitl.mavlink_port + SERIAL1_OFFSET}"

    def served(self) -> dict[str, dict[str, Any]]:
        """Per device: where it is served (as hil.run.standins.StandinDevices.served)."""
        served: dict[str, dict[str, Any]] = {}
        for stream in self.plan.nmea:
            writer = self._streams[stream.name]
            device = stream.link or writer.device_path
            budget = self.budgets[stream.name]
            served[stream.name] = {"kind": "pty", "path": writer.device_path, "link": stream.link,
                                   "baud": stream.baud, "gateway_endpoint": f"{device}?baud={stream.baud}",
                                   "bytes_per_s": round(budget.bytes_per_s, 1),
                                   "budget_bytes_per_s": budget.budget_bytes_per_s}
        served["actuators"] = {"kind": "ardupilot-sitl", "endpoint": self.gateway_url,
                               "gateway_endpoint": self.gateway_url,
                               "instance": self.session.instance}
        return served

    def gateway_devices_toml(self) -> str:
        """The devices file for the gateway: the ptys, the firmware's serial1, the RC calibration of
        the firmware's parameter file (blue-lady.parm: RC1/RC3 1000-1500-2000 µs, dead zone 30)."""
        from hil.config.devices import devices_toml

        served, calibration = self.served(), self.session.outputs.calibration
        text = devices_toml(served["dgps"]["gateway_endpoint"], served["gyro"]["gateway_endpoint"],
                            self.gateway_url, comment="written by `hil run --sim --autopilot "
                            "ardupilot`: the stand-ins' ptys and ArduPilot SITL's serial1")
        channels = "".join(
            f"{name} = {{ channel = {c.channel}, min_us = {c.min_us}, trim_us = {c.trim_us}, "
            f"max_us = {c.max_us}, reversed = {str(c.reversed).lower()}, dead_zone_us = {c.dead_zone_us} }}\n"
            for name, c in (("rudder", calibration.rudder), ("throttle", calibration.throttle),
                            ("rudder_output", calibration.rudder_feedback),
                            ("throttle_output", calibration.throttle_feedback)))
        return text.replace('method = "rc_override"\n', 'method = "rc_override"\n' + channels)

    def _frame(self, record: FrameRecord) -> None:
        """On the physics thread, each frame after the release: sentences due to their ptys."""
        truth = record.truth
        for name, sensor in self._sensors.items():
            sentences = [(t_s, name, line) for t_s, line in sensor.poll(truth)]
            if self.faults is not None:
                sentences = [item for sentence in sentences
                             for item in self.faults.sentence_filter(sentence)]
            for _t_s, target, line in sentences:
                if target in self._streams:
                    self._streams[target].write(line)
                    self._sentences[target] += 1
        self._frames += 1
        if self._log is not None and self._frames % TRUTH_EVERY == 0:
            t_s = quantize_s(time.monotonic() - self._t0)
            self._log.put(truth_record(truth, t_s))
            self._log.put(Record("/actuators/state", t_s, {"rudder_deg": record.rudder_cmd_deg,
                                                           "propeller": record.propeller_cmd}))

    def run(self, duration_s: float | None = None) -> None:
        """Serve until stop() or duration_s (s of wall time) has passed, the firmware alive."""
        deadline = None if duration_s is None else time.monotonic() + duration_s
        while not self._stop.wait(0.2):
            self.session.check_alive()
            if deadline is not None and time.monotonic() >= deadline:
                return

    def stop(self) -> None:
        """Ask run() to return (any thread, a signal handler)."""
        self._stop.set()

    def close(self) -> dict[str, Any]:
        """End the firmware, the physics, the ptys and the truth log; the summary."""
        self.stop()
        self.session.close()
        for writer in self._streams.values():
            writer.close()
        if self._log is not None:
            self._log.close()
        return {"plant_seconds": round(self.session.physics.plant_time_s, 3),
                "streams": {name: {"sentences": count} for name, count in self._sentences.items()},
                "frames": self._frames, "sitl_instance": self.session.instance,
                "truth_log": str(self.truth_log) if self.truth_log else None}
