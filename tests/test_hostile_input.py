"""Untrusted sensor input in lockstep (issue 9): the simulator's DGPS replaced mid-run by fixes that
cannot be true, a GNSS compass's GGA on the gyro port, a flood of sentences the gateway does not use.

Every altered or injected sentence is real NMEA: built with pynmeagps from the simulator's own
sentence, through hil.run.lockstep's SentenceFilter (the wire between sensors and gateway).
"""
from __future__ import annotations

import math
from collections import Counter

import pytest
from pynmeagps import NMEAMessage, NMEAReader
from pynmeagps.nmeatypes_core import GET

from hil.config.mission import load_mission
from hil.log.mcaplog import read_messages
from hil.run.lockstep import run_lockstep

FAULT_START_S = 150.0   # mid first leg (north, 0..400 m): no waypoint switch near it
LIMIT_DEG = 35.0


def altered_gga(line: bytes, **changes) -> bytes:
    """The same GGA with fields changed (lat, lon in degrees; quality), re-serialized by pynmeagps
    (so its checksum is right)."""
    message = NMEAReader.parse(line, msgmode=GET)
    fields = {name: getattr(message, name) for name in (
        "time", "lat", "NS", "lon", "EW", "quality", "numSV", "HDOP", "alt", "altUnit", "sep",
        "sepUnit", "diffAge", "diffStation")}
    lat = changes.pop("lat", fields["lat"] if fields["NS"] == "N" else -fields["lat"])
    lon = changes.pop("lon", fields["lon"] if fields["EW"] == "E" else -fields["lon"])
    fields.update(changes, lat=lat, lon=lon)
    del fields["NS"], fields["EW"]  # pynmeagps derives them from the signs
    return NMEAMessage(message.talker, "GGA", GET, **fields).serialize()


def replace_fixes(window_s: float, change):
    """A SentenceFilter replacing every GGA emitted in [FAULT_START_S, + window_s) by change(line)."""
    replaced = []

    def wire(sentence):
        t_s, source, line = sentence
        if source == "dgps" and line[3:6] == b"GGA" and FAULT_START_S <= t_s < FAULT_START_S + window_s:
            replaced.append(t_s)
            return [(t_s, source, change(line))]
        return [sentence]
    return wire, replaced


def events(path, prefix=""):
    return [(t * 1e-9, m["name"], m["level"], m["message"])
            for _, t, m in read_messages(path, ["/events"]) if m["name"].startswith(prefix)]


def series(path, topic, name):
    return [(t * 1e-9, m[name]) for _, t, m in read_messages(path, [topic])]


def epoch_s(path):
    first = next(read_messages(path, ["/control"]))
    return first[1] * 1e-9


def sail_with_fault(tmp_path, name, window_s, change):
    mission = load_mission()
    wire, replaced = replace_fixes(window_s, change)
    result = run_lockstep(mission, tmp_path / f"{name}.mcap", sentence_filter=wire)
    return mission, result, replaced


def check_refused_and_sailed(mission, result, replaced, event_name, window_s):
    """The shared 'Done when' of the four cases: refused with its event within one fix, the
    rudder never saturates because of it, the estimate stays with the truth, the route is done."""
    path = result.log_path
    t0 = epoch_s(path)
    assert replaced, "the filter replaced no fix"
    first_bad_s = min(replaced)
    refusals = [(t - t0, level) for t, name, level, _ in events(path) if name == event_name]
    assert refusals, f"no {event_name} event"
    dgps_period_s = 1.0 / mission.sim.dgps.rate_hz
    assert first_bad_s <= refusals[0][0] <= first_bad_s + dgps_period_s, (refusals[0], first_bad_s)
    refused = result.plausibility["dgps"]["refused"]
    assert sum(refused.values()) == len(replaced), (refused, len(replaced))  # every one, no other
    # no fix of the window reached the log's /dgps/fix (only fixes the filter took are there)
    fixes_in_window = [t - t0 for t, _ in series(path, "/dgps/fix", "latitude")
                       if FAULT_START_S <= t - t0 < FAULT_START_S + window_s]
    assert fixes_in_window == [], fixes_in_window[:3]
    rudder = [(t - t0, r) for t, r in series(path, "/control", "rudder_cmd_deg")
              if FAULT_START_S <= t - t0 <= FAULT_START_S + window_s + 60.0]
    assert max(abs(r) for _, r in rudder) < LIMIT_DEG - 5.0
    estimate = {round(t - t0, 3): (x, y) for t, x, y in _xy(path, "/estimate")}
    truth = {round(t - t0, 3): (x, y) for t, x, y in _xy(path, "/sim/truth")}
    errors = [math.dist(estimate[k], truth[k]) for k in estimate
              if k in truth and FAULT_START_S <= k <= FAULT_START_S + window_s + 30.0]
    assert errors and max(errors) < 5.0, max(errors)
    assert result.finished and result.legs_completed == result.legs_total == 3
    assert result.no_fix_reason is None


def _xy(path, topic):
    return [(t * 1e-9, m["x_m"], m["y_m"]) for _, t, m in read_messages(path, [topic])]


def test_fixes_9000_km_away_are_refused_as_outside_the_area(tmp_path):
    mission, result, replaced = sail_with_fault(
        tmp_path, "far", 20.0, lambda line: altered_gga(line, lat=53.596 - 81.0))
    check_refused_and_sailed(mission, result, replaced, "dgps.refused.area", 20.0)
    levels = {level for _, name, level, _ in events(result.log_path, "dgps.refused.area")}
    assert levels == {4}  # error


def test_latitude_90_mid_run_is_refused(tmp_path):
    mission, result, replaced = sail_with_fault(
        tmp_path, "pole", 20.0, lambda line: altered_gga(line, lat=90.0))
    check_refused_and_sailed(mission, result, replaced, "dgps.refused.area", 20.0)


def test_a_300_m_jump_is_refused_by_the_innovation_gate(tmp_path):
    frame = load_mission().frame

    def jump(line):
        message = NMEAReader.parse(line, msgmode=GET)
        north, east = frame.to_local(message.lat, message.lon)
        lat, lon = frame.to_geodetic(north, east + 300.0)  # 300 m to starboard of leg 1
        return altered_gga(line, lat=lat, lon=lon)
    # 3 s: six fixes, fewer than the re-initialisation needs (reinit_after = 10)
    mission, result, replaced = sail_with_fault(tmp_path, "jump", 3.0, jump)
    check_refused_and_sailed(mission, result, replaced, "dgps.refused.jump", 3.0)
    assert result.plausibility["dgps"]["reinitialised"] == 0
    assert not events(result.log_path, "dgps.reinitialised")


def test_quality_8_simulator_fixes_are_refused(tmp_path):
    mission, result, replaced = sail_with_fault(
        tmp_path, "q8", 20.0, lambda line: altered_gga(line, quality=8))
    check_refused_and_sailed(mission, result, replaced, "dgps.refused.quality", 20.0)
    first = events(result.log_path, "dgps.refused.quality")[0]
    assert first[2] == 4 and "simulator" in first[3]
    assert result.plausibility["dgps"]["detail"] == {"quality 8 (simulator)": len(replaced)}


def test_a_lasting_self_consistent_jump_reinitialises_once(tmp_path):
    """A receiver that moves on for good (300 m, every fix agreeing with the next): refused
    reinit_after times, then one re-initialisation with its event, then used again."""
    mission = load_mission()
    frame = mission.frame

    def shifted(line):
        message = NMEAReader.parse(line, msgmode=GET)
        north, east = frame.to_local(message.lat, message.lon)
        return altered_gga(line, lat=frame.to_geodetic(north + 300.0, east)[0])  # along leg 1
    wire, replaced = replace_fixes(1e9, shifted)
    result = run_lockstep(mission, tmp_path / "moved.mcap", duration_s=FAULT_START_S + 30.0,
                          sentence_filter=wire)
    t0 = epoch_s(result.log_path)
    reinit = [(t - t0) for t, name, _, _ in events(result.log_path) if name == "dgps.reinitialised"]
    assert len(reinit) == 1
    reinit_after = mission.plausibility.reinit_after
    assert result.plausibility["dgps"]["refused"] == {"jump": reinit_after - 1}
    assert reinit[0] == pytest.approx(sorted(replaced)[reinit_after - 1] , abs=0.2)
    estimate = _xy(result.log_path, "/estimate")
    truth = {round(t, 3): x for t, x, _ in _xy(result.log_path, "/sim/truth")}
    late = [x - truth[round(t, 3)] for t, x, _ in estimate if t - t0 > reinit[0] + 10.0]
    assert late and all(abs(d - 300.0) < 5.0 for d in late)  # now on the receiver's new position


def test_gga_on_the_gyro_port_is_never_a_fix(tmp_path):
    """A GNSS compass's GGA arriving on the gyro port (default roles: HDT, THS, ROT) is counted
    and logged raw there, never used: /dgps/fix holds only the DGPS port's fixes."""
    copied = []

    def wire(sentence):
        t_s, source, line = sentence
        if source == "dgps" and line[3:6] == b"GGA":
            copied.append(t_s)
            return [sentence, (t_s, "gyro", altered_gga(line, quality=1))]
        return [sentence]
    result = run_lockstep(load_mission(), tmp_path / "compass.mcap", duration_s=60.0,
                          sentence_filter=wire)
    path = result.log_path
    assert result.sentences["gyro"]["wrong_port"] == {"GPGGA": len(copied)}
    assert result.sentences["dgps"]["used"]["GPGGA"] == len(copied)
    assert len(series(path, "/dgps/fix", "latitude")) == len(copied)  # one per DGPS GGA, no more
    gyro_raw = [s for _, s in series(path, "/gyro/nmea", "sentence") if s[3:6] == "GGA"]
    assert len(gyro_raw) == len(copied)
    warnings = events(path, "gyro.wrong_port")
    assert 1 <= len(warnings) <= 60.0 / 10.0 + 1


def test_a_10_hz_flood_of_unused_sentences_gives_counts_not_warnings(tmp_path):
    """GSV, GSA, VTG, ZDA at 10 Hz on the DGPS port for 60 s: at most one warning per kind per
    10 s, and the counts in /diagnostics (at most 1 Hz) and the result."""
    flood = [NMEAMessage("GP", kind, GET, **fields).serialize() for kind, fields in (
        ("GSV", dict(numMsg=1, msgNum=1, numSV=1, svid_01=5, elv_01=40, az_01=83, cno_01=46)),
        ("GSA", dict(opMode="A", navMode=3, svid_01=5, PDOP=1.5, HDOP=0.9, VDOP=1.2)),
        ("VTG", dict(cogt=10.0, cogtUnit="T", cogm="", cogmUnit="M", sogn=1.5, sognUnit="N",
                     sogk=2.8, sogkUnit="K", posMode="D")),
        ("ZDA", dict(time="100000.00", day=1, month=6, year=2016, ltzh="00", ltzn="00")))]
    sent = Counter()
    next_flood_s = [0.0]

    def wire(sentence):
        t_s, source, line = sentence
        out = [sentence]
        while next_flood_s[0] <= t_s:
            for extra in flood:
                out.append((t_s, "dgps", extra))
                sent[extra[1:6].decode()] += 1
            next_flood_s[0] += 0.1
        return out
    duration_s = 60.0
    result = run_lockstep(load_mission(), tmp_path / "flood.mcap", duration_s=duration_s,
                          sentence_filter=wire)
    path = result.log_path
    t0 = epoch_s(path)
    assert result.sentences["dgps"]["unused"] == dict(sent) and len(sent) == 4
    assert min(sent.values()) >= 10 * (duration_s - 1.0)
    warnings = [(t - t0, text) for t, name, _, text in events(path) if name == "dgps.unused"]
    by_kind: dict[str, list[float]] = {}
    for t, text in warnings:
        by_kind.setdefault(text[:5], []).append(t)
    assert sorted(by_kind) == sorted(sent)
    for times in by_kind.values():
        assert all(b - a >= 10.0 - 1e-6 for a, b in zip(times, times[1:]))
        assert len(times) <= duration_s / 10.0 + 1
    diagnostics = [(t * 1e-9 - t0, m) for _, t, m in read_messages(path, ["/diagnostics"])]
    gaps = [b[0] - a[0] for a, b in zip(diagnostics, diagnostics[1:-1])]
    assert diagnostics and min(gaps) >= 1.0 - 1e-6
    assert diagnostics[-1][1]["sentences"]["dgps"]["unused"] == dict(sent)
    total_events = sum(1 for _ in read_messages(path, ["/events"]))
    assert total_events < 50  # against 2 400 flood sentences


def test_a_run_without_a_usable_fix_says_why(tmp_path):
    """Every GGA quality 8: the run never steers, gets gateway.no_fix at 60 s and at its end,
    and its result carries the reason."""
    def wire(sentence):
        t_s, source, line = sentence
        if source == "dgps" and line[3:6] == b"GGA":
            return [(t_s, source, altered_gga(line, quality=8))]
        return [sentence]
    result = run_lockstep(load_mission(), tmp_path / "nofix.mcap", duration_s=70.0,
                          sentence_filter=wire)
    assert result.no_fix_reason is not None
    assert result.no_fix_reason.startswith("no usable DGPS fix in 70 s: ")
    assert "quality 8 (simulator)" in result.no_fix_reason
    no_fix = [(t, level) for t, name, level, _ in events(result.log_path) if name == "gateway.no_fix"]
    assert len(no_fix) == 2 and {level for _, level in no_fix} == {4}
    assert not list(read_messages(result.log_path, ["/guidance"]))
