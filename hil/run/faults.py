"""Fault injection: a fault file's faults applied to the simulated boat's wires.

Sensor faults act on the sentences between the simulated sensors and the gateway (the lockstep's
``sentence_filter``, hil.run.lockstep.SentenceFilter, and the stand-ins' writers), so the gateway
hears them as bytes through its own intake: dropped, delayed, rewritten (a new checksum, as a
receiver that really reported it would send) or garbled (then the decoder counts and refuses them).
Actuator faults act on the MAVLink side: ``actuator_link_down`` cuts both directions (the vehicle's
watchdog then sets midships and stop), ``rudder_stuck`` drives the rudder to its angle whatever it is
commanded. A fault is active over [start_s, start_s + duration_s) of the run's clock, judged at a
sentence's emission (or a command's) time.

Usage::

    faults = FaultInjector(load_faults("f.toml"), mission.frame)
    run_lockstep(mission, log, sentence_filter=faults.sentence_filter, actuator_wire=faults.wire())
"""
from __future__ import annotations

import math

import numpy as np

from drivers.nmea import nmea_checksum
from hil.base.frames import LocalFrame
from hil.base.samples import ActuatorCommand, ActuatorState
from hil.config.faults import Fault, FaultPlan
from hil.run.lockstep import Sentence

VEHICLE_WATCHDOG_S = 0.5
"""The stand-in vehicle's watchdog (sim.standins.vehicle.StandinVehicle's default): no command for
this long sets rudder midships and propeller stop. Lockstep plays it while the link is down."""

HEADING_SENTENCES = (b"THS", b"HDT")
POSITION_FIELDS = {b"GGA": 2, b"RMC": 3}
"""Index of the latitude field (longitude two after it) in the sentences that carry a position."""


def split_sentence(line: bytes) -> list[bytes] | None:
    """The comma-separated fields of '$...*hh' (first: talker + type), or None if not NMEA."""
    line = line.rstrip(b"\r\n")
    if not line.startswith(b"$") or b"*" not in line:
        return None
    return line[1:line.rindex(b"*")].split(b",")


def join_sentence(fields: list[bytes]) -> bytes:
    """A sentence with a correct checksum, CR LF ended."""
    body = b",".join(fields)
    return b"$" + body + b"*%02X\r\n" % nmea_checksum(body)


def _dmm_to_deg(value: bytes, hemisphere: bytes) -> float:
    number = float(value)
    degrees = math.floor(number / 100.0)
    angle = degrees + (number - 100.0 * degrees) / 60.0
    return -angle if hemisphere in (b"S", b"W") else angle


def _deg_to_dmm(angle_deg: float, width: int) -> bytes:
    """ddmm.mmmmm (width 2) or dddmm.mmmmm (width 3) of |angle|, on the 0.00001' grid."""
    total_minutes = round(abs(angle_deg) * 60.0, 5)
    degrees, minutes = divmod(total_minutes, 60.0)
    return b"%0*d%08.5f" % (width, int(degrees), minutes)


class FaultInjector:
    """The faults of a plan on the wires of one run (see the module docstring)."""

    def __init__(self, plan: FaultPlan, frame: LocalFrame) -> None:
        self.plan = plan
        self.frame = frame
        self._rng = np.random.default_rng([plan.seed, 10])
        self._last_heading: bytes | None = None     # the last heading field sent before a freeze
        self.counts: dict[str, int] = {fault.kind: 0 for fault in plan.faults}

    def active(self, t_s: float, kind: str) -> list[Fault]:
        return [fault for fault in self.plan.faults if fault.kind == kind and fault.active(t_s)]

    # -- sensors -------------------------------------------------------------------------------
    def sentence_filter(self, sentence: Sentence) -> list[Sentence]:
        """What the faulty wire makes of one emitted sentence (hil.run.lockstep.SentenceFilter)."""
        t_s, source, line = sentence
        faults = [fault for fault in self.plan.faults if fault.active(t_s)]
        if not faults:
            self._remember_heading(source, line)
            return [sentence]
        for fault in faults:
            kind = fault.kind
            if kind == f"{source}_dropout":
                self.counts[kind] += 1
                return []
            if kind == "latency_spike" and fault.affects(source):
                t_s += fault.s
            elif kind == "noise_burst" and fault.affects(source):
                line = self._garble(line, fault.byte_error_rate)
            elif source == "dgps" and kind in ("dgps_jump", "dgps_quality"):
                line = self._rewrite_fix(line, fault)
            elif source == "gyro" and kind in ("gyro_frozen", "gyro_offset"):
                line = self._rewrite_heading(line, fault)
            else:
                continue
            self.counts[kind] += 1
        if not any(f.kind == "gyro_frozen" for f in faults):
            self._remember_heading(source, line)
        return [(t_s, source, line)]

    def _remember_heading(self, source: str, line: bytes) -> None:
        if source != "gyro":
            return
        fields = split_sentence(line)
        if fields and fields[0][-3:] in HEADING_SENTENCES and len(fields) > 1 and fields[1]:
            self._last_heading = fields[1]

    def _rewrite_heading(self, line: bytes, fault: Fault) -> bytes:
        fields = split_sentence(line)
        if not fields or fields[0][-3:] not in HEADING_SENTENCES or len(fields) < 2 or not fields[1]:
            return line
        if fault.kind == "gyro_frozen":
            if self._last_heading is None:
                self._last_heading = fields[1]
            fields[1] = self._last_heading
        else:
            heading = (float(fields[1]) + fault.deg) % 360.0
            fields[1] = b"%.2f" % (round(heading, 2) % 360.0)
        return join_sentence(fields)

    def _rewrite_fix(self, line: bytes, fault: Fault) -> bytes:
        fields = split_sentence(line)
        if not fields:
            return line
        sentence = fields[0][-3:]
        if fault.kind == "dgps_quality":
            if sentence != b"GGA" or len(fields) < 7 or not fields[6]:
                return line
            fields[6] = b"%d" % fault.quality
            return join_sentence(fields)
        lat_index = POSITION_FIELDS.get(sentence)
        if lat_index is None or len(fields) < lat_index + 4 or not fields[lat_index]:
            return line
        lat = _dmm_to_deg(fields[lat_index], fields[lat_index + 1])
        lon = _dmm_to_deg(fields[lat_index + 2], fields[lat_index + 3])
        north_m, east_m = self.frame.to_local(lat, lon)
        lat, lon = self.frame.to_geodetic(north_m + fault.north_m, east_m + fault.east_m)
        fields[lat_index:lat_index + 4] = [_deg_to_dmm(lat, 2), b"N" if lat >= 0 else b"S",
                                           _deg_to_dmm(lon, 3), b"E" if lon >= 0 else b"W"]
        return join_sentence(fields)

    def _garble(self, line: bytes, byte_error_rate: float) -> bytes:
        """Flip one random bit in each byte hit (probability byte_error_rate per byte)."""
        data = np.frombuffer(line, dtype=np.uint8).copy()
        hit = self._rng.random(data.size) < byte_error_rate
        if hit.any():
            bits = self._rng.integers(0, 8, int(hit.sum()), dtype=np.uint8)
            data[hit] ^= (np.uint8(1) << bits)
        return data.tobytes()

    # -- actuators -----------------------------------------------------------------------------
    def link_down(self, t_s: float) -> bool:
        return bool(self.active(t_s, "actuator_link_down"))

    def stuck_rudder_deg(self, t_s: float) -> float | None:
        stuck = self.active(t_s, "rudder_stuck")
        return stuck[-1].deg if stuck else None

    def wire(self) -> LockstepActuatorWire:
        """The actuator side of this plan for run_lockstep (hil.run.lockstep.ActuatorWire)."""
        return LockstepActuatorWire(self)


class LockstepActuatorWire:
    """The MAVLink link and vehicle of the lockstep run, with the plan's actuator faults: while the
    link is down no feedback reaches the gateway and no command the plant, and after
    VEHICLE_WATCHDOG_S the vehicle sets midships and stop; a stuck rudder goes to its angle."""

    def __init__(self, faults: FaultInjector) -> None:
        self.faults = faults
        self._last_delivered_s = 0.0

    def feedback(self, state: ActuatorState) -> ActuatorState | None:
        return None if self.faults.link_down(state.t_s) else state

    def command(self, t_s: float, command: ActuatorCommand) -> ActuatorCommand | None:
        if self.faults.link_down(t_s):
            self.faults.counts["actuator_link_down"] += 1
            if t_s - self._last_delivered_s >= VEHICLE_WATCHDOG_S - 1e-9:
                return ActuatorCommand(0.0, 0.0)
            return None
        self._last_delivered_s = t_s
        stuck_deg = self.faults.stuck_rudder_deg(t_s)
        if stuck_deg is not None:
            self.faults.counts["rudder_stuck"] += 1
            return ActuatorCommand(stuck_deg, command.propeller_cmd)
        return command
