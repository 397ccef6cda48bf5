"""Fuzzing the gateway's two input paths with generated hostile inputs (issue 10 part 5).

NMEA path: the line reader's framing (drivers.lines.LineSplitter, what LineReader runs on every
chunk it reads), the decoder and intake (Intake.receive → NmeaDecoder.decode) and the step
(Gateway.step). The inputs are the simulated DGPS and gyro's own sentences (sim.sensors, for a
boat sailing the bundled mission's first leg), each turned into one chunk of bytes by one of
:data:`NMEA_MUTATIONS` — passed as is, bytes flipped, cut, a field replaced by a hostile number
(1e308, nan, 40 digits, non-ASCII digits ...) with the checksum made right again so the decoder's
deeper checks are reached, fields added or dropped, glued, overlong, wrong checksum, wrong talker,
random bytes. 50 chunks per second of run time, a tick every 0.1 s.

"State unchanged by a refused input": a second intake and gateway (the shadow) get only the lines
the first decoder accepted; after every tick the two gateways' commands and records must be equal,
and every 2000 ticks their whole state (pickled) too. So a refused line leaves no trace anywhere
in decoder, intake or step.

MAVLink path: a real MavlinkActuatorLink listening on UDP (udpin, the boat's form) and a UDP
sender playing the vehicle: heartbeats and SERVO_OUTPUT_RAW feedback built by pymavlink, each
datagram passed through one of :data:`MAVLINK_MUTATIONS` (byte flips, cuts, random bytes, glued
packets, a wrong system id, extreme PWM values, unknown message ids, MAVLink 1 frames). Each
datagram is classified by a separate pymavlink parser: one that is feedback the link must take
(from the vehicle, port 0, both channels set) is sent alone and the link's latest_state() must
become exactly the calibration's value; every other one is refused, and latest_state() must stay
the same object. Order: after each group of datagrams a heartbeat with a unique custom_mode is
sent, and the group is checked once the link has reported it (on_message), since UDP on loopback
from one socket keeps order. The step runs on each state the link reports.

Zero uncaught exceptions: every stage is called inside a try that counts (and keeps the first
traceback of) anything raised; the link's own thread counts io_errors and callback_errors, and a
thread that dies is caught by threading.excepthook.

    .venv/bin/python tests/bench/fuzz_inputs.py nmea --inputs 1000000
    .venv/bin/python tests/bench/fuzz_inputs.py mavlink --inputs 1000000
"""
from __future__ import annotations

import argparse
import json
import pickle
import random
import socket
import sys
import threading
import time
import traceback
from collections import Counter
from datetime import UTC, datetime

import numpy as np

from drivers.calibration import ActuatorCalibration
from drivers.lines import LineSplitter
from drivers.mavlink_link import MavlinkActuatorLink, feedback_pwm
from drivers.nmea import nmea_checksum
from hil.base.samples import ActuatorState
from hil.config.mission import load_mission
from hil.core.step import Gateway
from hil.run.intake import Intake
from sim.sensors import DgpsSim, GyroSim
from sim.truth import Truth

CHUNK_PERIOD_S = 0.02
TICK_PERIOD_S = 0.1
STATE_CHECK_TICKS = 2000

HOSTILE_NUMBERS = ("1e308", "-1e308", "1e400", "nan", "NaN", "inf", "-inf", "9" * 40, "-0", "",
                   "0x1F", "\u0661\u0662\u0663", "+", "-", ".", "1e-400", "4.9e-324", "00000000000",
                   "-999999.999", "123456789012.5", "5300.0000", "35959.9999", "360.0", "-360.5",
                   "99", "A", "E", "W", "N", "S", "T", "\x00", "1,2")


class Failures:
    """Uncaught exceptions by stage, with the first traceback of each."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()
        self.first: dict[str, str] = {}

    def record(self, stage: str) -> None:
        self.counts[stage] += 1
        self.first.setdefault(stage, traceback.format_exc(limit=6))

    @property
    def total(self) -> int:
        return sum(self.counts.values())


# --- NMEA ----------------------------------------------------------------------------------------

def with_checksum(body: bytes) -> bytes:
    """$BODY*HH CR LF, the checksum of BODY."""
    return b"$" + body + b"*%02X\r\n" % nmea_checksum(body)


def body_of(line: bytes) -> bytes:
    text = line.rstrip(b"\r\n")
    return text[1:text.rfind(b"*")] if b"*" in text else text[1:]


def mutate_nmea(rng: random.Random, line: bytes, other: bytes) -> tuple[str, bytes]:
    """One hostile chunk made from a valid sentence (and another one for gluing)."""
    kind = rng.choice(NMEA_MUTATIONS)
    body = body_of(line)
    fields = body.split(b",")
    if kind == "valid":
        return kind, line
    if kind == "flip":
        data = bytearray(line)
        for _ in range(rng.randint(1, 3)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        return kind, bytes(data)
    if kind == "cut":
        return kind, line[:rng.randrange(len(line))] + (b"\r\n" if rng.random() < 0.5 else b"")
    if kind == "hostile_field":
        i = rng.randrange(1, len(fields)) if len(fields) > 1 else 0
        fields[i] = rng.choice(HOSTILE_NUMBERS).encode("utf-8")
        return kind, with_checksum(b",".join(fields))
    if kind == "fields_count":
        if rng.random() < 0.5 and len(fields) > 1:
            del fields[rng.randrange(1, len(fields))]
        else:
            fields.insert(rng.randrange(1, len(fields) + 1), rng.choice(HOSTILE_NUMBERS).encode())
        return kind, with_checksum(b",".join(fields))
    if kind == "glued":
        return kind, line.rstrip(b"\r\n") + other
    if kind == "overlong":
        return kind, with_checksum(body + b"," + b"1" * rng.randint(60, 400))
    if kind == "bad_checksum":
        return kind, b"$" + body + b"*%02X\r\n" % ((nmea_checksum(body) + rng.randint(1, 255)) % 256)
    if kind == "talker":
        head = rng.choice([b"GPXXX", b"HEGGA", b"GPHDT", b"XXXXX", b"GP", b"", b"P" + b"A" * 10,
                           b"GNGGA", b"IIHDT", b"HETHS"])
        return kind, with_checksum(b",".join([head, *fields[1:]]))
    if kind == "noise":
        return kind, bytes(rng.randrange(256) for _ in range(rng.randint(0, 300)))
    if kind == "control":
        data = bytearray(line)
        data.insert(rng.randrange(len(data)), rng.choice([0, 10, 13, 36, 33, 42, 127, 255]))
        return kind, bytes(data)
    raise AssertionError(kind)


NMEA_MUTATIONS = ("valid", "valid", "valid", "flip", "cut", "hostile_field", "hostile_field",
                  "fields_count", "glued", "overlong", "bad_checksum", "talker", "noise", "control")


def sentence_stream(seed: int):
    """(emission t_s, source, line) of the simulated DGPS and gyro, a boat going north at 0.8 m/s."""
    mission = load_mission()
    start = datetime(2016, 6, 1, 10, 0, 0, tzinfo=UTC)
    dgps = DgpsSim(mission.sim.dgps, mission.frame, np.random.default_rng([seed, 1]), start)
    gyro = GyroSim(mission.sim.gyro, np.random.default_rng([seed, 2]), start)
    t_s = 0.0
    while True:
        t_s += CHUNK_PERIOD_S
        truth = Truth(t_s=t_s, north_m=-20.0 + 0.8 * t_s, east_m=0.0, psi_deg=0.0, u_m_s=0.8,
                      v_m_s=0.0, r_deg_s=0.0, speed_over_ground_m_s=0.8,
                      course_over_ground_deg=0.0, rudder_deg=0.0, propeller=230.0)
        for source, sensor in (("dgps", dgps), ("gyro", gyro)):
            for t_emit, line in sensor.poll(truth):
                yield t_emit, source, line


class Pipeline:
    """Line splitters, intake and gateway: the NMEA path of one gateway."""

    def __init__(self) -> None:
        self.splitters = {"dgps": LineSplitter(), "gyro": LineSplitter()}
        self.intake = Intake()
        self.gateway = Gateway(load_mission())
        self.samples: list = []


def comparable(records) -> list:
    """A step's records without the raw sentences and rejection events (the shadow sees fewer)."""
    return [tuple(r) for r in records if not r.topic.endswith("/nmea")
            and not (r.topic == "/events" and r.message["name"].endswith(".rejected"))]


def fuzz_nmea(inputs: int, seed: int) -> dict:
    rng = random.Random(seed)
    failures = Failures()
    main, shadow = Pipeline(), Pipeline()
    stream = sentence_stream(seed)
    kinds: Counter[str] = Counter()
    lines = accepted = refused = ticks = state_checks = 0
    mismatches = 0
    t_s, next_tick_s = 0.0, TICK_PERIOD_S
    previous = next(stream)[2]
    started = time.perf_counter()
    for _ in range(inputs):
        t_emit, source, line = next(stream)
        if rng.random() < 0.02:
            source = "gyro" if source == "dgps" else "dgps"   # a sentence on the wrong port
        kind, chunk = mutate_nmea(rng, line, previous)
        previous = line
        kinds[kind] += 1
        t_s = max(t_s, round(t_emit, 9))
        try:
            framed = main.splitters[source].feed(chunk)
        except Exception:  # noqa: BLE001 - counted: the point of the harness
            failures.record("LineSplitter.feed")
            framed = []
        for framed_line in framed:
            lines += 1
            try:
                sample, _records = main.intake.receive(source, t_s, framed_line)
            except Exception:  # noqa: BLE001
                failures.record("Intake.receive")
                continue
            if sample is None:
                refused += 1
                continue
            accepted += 1
            main.samples.append(sample)
            try:
                twin, _ = shadow.intake.receive(source, t_s, framed_line)
            except Exception:  # noqa: BLE001
                failures.record("Intake.receive (shadow)")
                continue
            if twin != sample:
                mismatches += 1     # a refused line changed the decoder's state
            shadow.samples.append(twin)
        if t_s + 1e-9 >= next_tick_s:
            ticks += 1
            results = []
            for pipeline in (main, shadow):
                try:
                    results.append(pipeline.gateway.step(next_tick_s, pipeline.samples))
                except Exception:  # noqa: BLE001
                    failures.record("Gateway.step")
                    results.append(None)
                pipeline.samples = []
            a, b = results
            if a is not None and b is not None and (
                    a.command != b.command or comparable(a.records) != comparable(b.records)):
                mismatches += 1
            if ticks % STATE_CHECK_TICKS == 0:
                state_checks += 1
                if pickle.dumps(main.gateway.__dict__) != pickle.dumps(shadow.gateway.__dict__):
                    mismatches += 1
            next_tick_s = round(next_tick_s + TICK_PERIOD_S, 9)
    wall_s = time.perf_counter() - started
    return {"path": "nmea", "inputs": inputs, "seed": seed, "lines": lines, "accepted": accepted,
            "refused": refused, "ticks": ticks, "state_checks": state_checks,
            "state_mismatches": mismatches, "uncaught_exceptions": failures.total,
            "exceptions_by_stage": dict(failures.counts), "first_tracebacks": failures.first,
            "mutations": dict(kinds), "rejections": dict(main.intake.rejected.most_common(12)),
            "legs_completed": main.gateway.legs_completed, "mode": main.gateway.mode,
            "wall_s": wall_s, "inputs_per_s": inputs / wall_s}


# --- MAVLink -------------------------------------------------------------------------------------

VEHICLE = (1, 1)


def mutate_mavlink(rng: random.Random, mav, kind: str | None = None) -> tuple[str, bytes]:
    """One datagram: a vehicle packet (heartbeat or SERVO_OUTPUT_RAW) made hostile."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    kind = kind or rng.choice(MAVLINK_MUTATIONS)
    servos = [rng.randint(1000, 2000) for _ in range(16)]
    if kind == "extreme_pwm":
        for i in (0, 2):
            servos[i] = rng.choice([0, 1, 65535, 65534, 500, 2500, 999999 % 65536])
    if rng.random() < 0.7:
        packet = mav.servo_output_raw_encode(rng.randrange(2**32), 0, *servos).pack(mav)
    else:
        packet = mav.heartbeat_encode(mavlink2.MAV_TYPE_SURFACE_BOAT,
                                      mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
                                      mavlink2.MAV_STATE_ACTIVE).pack(mav)
    if kind in ("valid", "extreme_pwm"):
        return kind, packet
    if kind == "flip":
        data = bytearray(packet)
        for _ in range(rng.randint(1, 3)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        return kind, bytes(data)
    if kind == "cut":
        return kind, packet[:rng.randrange(len(packet))]
    if kind == "noise":
        return kind, bytes(rng.randrange(256) for _ in range(rng.randint(1, 300)))
    if kind == "glued":
        return kind, packet + mutate_mavlink(rng, mav, rng.choice(("flip", "cut", "noise")))[1] + packet
    if kind == "other_system":
        data = bytearray(packet)
        data[5] = rng.choice([0, 2, 42, 255])  # sysid byte of a v2 header; breaks the CRC too
        return kind, bytes(data)
    if kind == "unknown_id":
        data = bytearray(packet)
        data[7:10] = rng.randrange(2**24).to_bytes(3, "little")
        return kind, bytes(data)
    if kind == "v1_frame":
        return kind, bytes([0xFE, rng.randrange(256)]) + bytes(rng.randrange(256)
                                                               for _ in range(rng.randint(4, 40)))
    if kind == "port":
        port_msg = mav.servo_output_raw_encode(0, rng.randint(1, 255), *servos)
        return kind, port_msg.pack(mav)
    raise AssertionError(kind)


FUZZ_FEEDBACK_TIMEOUT_S = 3600.0  # s; longer than any fuzz run, so feedback never ages out mid-run

MAVLINK_MUTATIONS = ("valid", "flip", "cut", "noise", "glued", "other_system", "unknown_id",
                     "v1_frame", "extreme_pwm", "port")


def expected_feedback(datagram: bytes, calibration: ActuatorCalibration) -> tuple | None:
    """What the link must make of a datagram, by an independent pymavlink parser started clean:
    the (rudder_deg, propeller) it must take (the last feedback in it) or None when it must refuse
    it all.

    MAVLink over UDP carries whole packets in each datagram, and the link parses each datagram on
    its own (drivers/mavlink_transport.py): a packet cut at a datagram's end is dropped, never
    completed by the next datagram's bytes. So a fresh parser per datagram, whatever it leaves
    half-read at the end taken by nothing. (An earlier harness completed such a packet with zero
    bytes, as a byte-stream link needed; that oracle took a cut packet whose missing last CRC byte
    happened to be 0x00, which the datagram link rightly drops.)"""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    try:
        messages = parser.parse_buffer(datagram) or []
    except Exception:  # noqa: BLE001 - the link's parser refuses what this one cannot parse
        messages = []
    last = None
    for msg in messages:
        if msg.get_type() != "SERVO_OUTPUT_RAW" or msg.get_srcSystem() != VEHICLE[0]:
            continue
        rudder = feedback_pwm(msg, calibration.rudder.channel)
        throttle = feedback_pwm(msg, calibration.throttle.channel)
        if rudder is not None and throttle is not None:
            last = (calibration.pwm_to_rudder_deg(rudder), calibration.pwm_to_propeller(throttle))
    return last


def fuzz_mavlink(inputs: int, seed: int, group: int = 50) -> dict:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    rng = random.Random(seed)
    failures = Failures()
    thread_deaths: list[str] = []
    threading.excepthook = lambda info: thread_deaths.append(
        "".join(traceback.format_exception(info.exc_type, info.exc_value, info.exc_traceback)))
    calibration = ActuatorCalibration()
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    markers: dict[int, threading.Event] = {}

    def on_message(direction: str, _t_s: float, fields: dict) -> None:
        if direction == "in" and fields.get("mavpackettype") == "HEARTBEAT" \
                and fields.get("type") == mavlink2.MAV_TYPE_GCS:
            event = markers.get(fields.get("custom_mode"))
            if event is not None:
                event.set()

    # Staleness is a rule of time, not a reaction to input (tests/test_rover_link.py covers it): with
    # the default 0.5 s a slow refused-only group let the last feedback age out, and latest_state()
    # turning None was counted as a refused datagram changing the state.
    link = MavlinkActuatorLink(f"udpin:127.0.0.1:{port}", calibration, on_message,
                               lambda *_: None, target_system=VEHICLE[0],
                               target_component=VEHICLE[1],
                               feedback_timeout_s=FUZZ_FEEDBACK_TIMEOUT_S).start()
    vehicle = mavlink2.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gateway = Gateway(load_mission())
    kinds: Counter[str] = Counter()
    taken = refused = 0
    unchanged_checks = changed_by_refused = value_checks = wrong_value = lost_markers = steps = 0
    marker_id = resent_markers = 0
    wrong_groups: list[dict] = []
    started = time.perf_counter()

    def send(data: bytes) -> None:
        sender.sendto(data, ("127.0.0.1", port))

    def sync() -> bool:
        """Send a marker heartbeat (type GCS, unique custom_mode) until the link has seen it."""
        nonlocal marker_id, resent_markers
        marker_id += 1
        event = markers[marker_id] = threading.Event()
        packet = vehicle.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                          0, marker_id, 0).pack(vehicle)
        for _attempt in range(100):
            send(packet)
            if event.wait(0.2):
                break
            resent_markers += 1
        del markers[marker_id]
        return event.is_set()

    sent = groups = 0
    sync()
    while sent < inputs:
        before = link.latest_state()
        expected = None
        group_end = min(inputs, sent + group)
        refused_only = groups % 2 == 1   # every other group: refused datagrams alone
        groups += 1
        group_sent: list[tuple[str, str]] = []   # (kind, hex) of this group, for a finding
        while sent < group_end:
            kind, datagram = mutate_mavlink(rng, vehicle)
            value = expected_feedback(datagram, calibration)
            if refused_only and value is not None:
                continue
            kinds[kind] += 1
            sent += 1
            group_sent.append((kind, datagram.hex()))
            send(datagram)
            if value is None:
                refused += 1
            else:
                taken += 1
                expected = value
        if groups % 2000 == 0:
            print(json.dumps({"sent": sent, "taken": taken, "refused": refused,
                              "refused_that_changed_state": changed_by_refused,
                              "feedback_with_wrong_value": wrong_value,
                              "uncaught": failures.total + len(thread_deaths),
                              "wall_s": round(time.perf_counter() - started, 1)}),
                  file=sys.stderr, flush=True)
        if not sync():
            lost_markers += 1
            continue
        state = link.latest_state()
        if expected is None:
            unchanged_checks += 1
            changed_by_refused += state is not before
            continue
        value_checks += 1
        if state is None or (state.rudder_deg, state.propeller) != expected:
            wrong_value += 1
            if len(wrong_groups) < 3:
                wrong_groups.append({"expected": expected, "got": None if state is None else
                                     (state.rudder_deg, state.propeller), "sent": group_sent})
        if state is not None:
            steps += 1
            try:
                gateway.step(steps * TICK_PERIOD_S, [ActuatorState(steps * TICK_PERIOD_S,
                                                                   state.rudder_deg, state.propeller)])
            except Exception:  # noqa: BLE001
                failures.record("Gateway.step")
    link.stop()
    sender.close()
    wall_s = time.perf_counter() - started
    return {"path": "mavlink", "inputs": inputs, "seed": seed, "taken": taken, "refused": refused,
            "groups_all_refused": unchanged_checks,
            "refused_that_changed_state": changed_by_refused, "groups_with_feedback": value_checks,
            "feedback_with_wrong_value": wrong_value, "wrong_value_groups": wrong_groups,
            "markers_not_seen": lost_markers,
            "markers_resent": resent_markers, "steps": steps,
            "uncaught_exceptions": failures.total + len(thread_deaths)
            + link.counts["io_errors"] + link.counts["callback_errors"],
            "exceptions_by_stage": dict(failures.counts), "thread_deaths": thread_deaths[:2],
            "first_tracebacks": failures.first, "link_counts": dict(link.counts),
            "mutations": dict(kinds), "wall_s": wall_s, "inputs_per_s": inputs / wall_s}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("path", choices=("nmea", "mavlink"))
    parser.add_argument("--inputs", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", help="write the figures to this file too")
    args = parser.parse_args()
    figures = (fuzz_nmea if args.path == "nmea" else fuzz_mavlink)(args.inputs, args.seed)
    text = json.dumps(figures, indent=1)
    if args.json:
        with open(args.json, "w") as out:
            out.write(text)
    print(text)
    return 0 if figures["uncaught_exceptions"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
