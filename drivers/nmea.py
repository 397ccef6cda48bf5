"""NMEA 0183 sentence → protocol-free sample: the back end of the DGPS and gyrocompass drivers.

:class:`NmeaDecoder` takes one line (as framed by :class:`drivers.lines.LineSplitter`, with or
without CR LF) and returns a :class:`Decoded`: the raw text for the log, the sentence's identity
and either a :mod:`hil.base.samples` sample or the reason it was rejected. It never raises, whatever
the bytes; every outcome is counted in ``decoder.counts``.

Sentences and what they become (NMEA 0183 v4.11 field layouts, as in pynmeagps):

=====  ==================================================  ==================================
GGA    time, lat, N/S, lon, E/W, quality, sats, HDOP, ...  PositionFix (quality 0 → "no fix")
RMC    time, status, lat, N/S, lon, E/W, SOG kn, COG, ...  CourseSpeed (status V → "no fix")
GST    time, rms, major, minor, orient, σlat, σlon, σalt   PositionSigma (σ in metres)
HDT    heading, T                                          Heading (mode "": HDT has none)
THS    heading, mode                                       Heading (mode V → "invalid")
ROT    rate deg/min (+ starboard), status                  RateOfTurn deg/s (V → "invalid")
=====  ==================================================  ==================================

A gyro that sends HDT and THS for one measurement (as :class:`sim.sensors.GyroSim` does) gives
two Heading samples with the same angle; a consumer wanting one per measurement can keep those
with a mode (THS) when the source sends THS.

Any talker is accepted (GP, GN, HE, HC, IN, ...); proprietary ``$P...`` and encapsulated ``!...``
sentences are "unsupported".

Checks, in order, each with its rejection reason (the keys of ``counts`` besides "accepted"):

1. framing: "not bytes", "empty", "too long" (over :data:`drivers.lines.MAX_SENTENCE_BYTES`),
   "no start" (first byte neither ``$`` nor ``!``), "bad characters" (not printable ASCII);
2. checksum, required: "no checksum" (no ``*``), "bad checksum" (not ``*`` + two upper-case hex
   digits at the end, or an XOR that does not match). Upper case only, as the standard writes it:
   accepting ``*4b`` for ``*4B`` would let a single flipped bit (0x20) through;
3. "bad header", "unsupported", "field count" (RMC may have 11, 12 or 13 fields: NMEA 2.0, 2.3,
   4.10; the others exactly their count);
4. "bad field": a field that is not the strict NMEA syntax for its type (an optional minus,
   digits, one point; ``ddmm.mm`` and ``dddmm.mm`` positions; ``hhmmss.ss``; ``ddmmyy``), or a flag
   letter that is not one the sentence defines. Python's float() would accept "nan", "inf",
   "1e3", " 5" and "1_0"; the syntax check keeps those out, so every number is finite;
5. "parse error": pynmeagps (NMEAReader.parse with checksum validation) refused it;
6. validity, honoured before anything else in the payload is required: "no fix", "invalid";
7. "missing field" (a field the sample needs is empty), "out of range" (latitude beyond ±90°,
   longitude beyond ±180°, minutes ≥ 60, heading or course beyond [0, 360], quality beyond 0–8,
   a negative speed, σ, HDOP or satellite count, |ROT| above :data:`MAX_RATE_OF_TURN_DEG_MIN`, a
   date that is not on the calendar).

Angles in the samples follow :mod:`hil.base.frames`: heading and course over ground are wrapped to
(-180, 180] (NMEA sends [0, 360)). Speed over ground is converted from knots to m/s with the exact
international knot, 1852 m / 3600 s.

Cost (timeit on the development machine; the tests do no wall-clock timing): GGA 57 µs, RMC
64 µs, GST 40 µs, HDT/THS/ROT 17 µs, most of it inside pynmeagps; a line rejected before parsing
(framing, checksum, unsupported type) costs 2–4 µs.
"""
from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass
from functools import reduce
from operator import xor
from typing import Any, Callable

from pynmeagps import NMEAMessage, NMEAReader
from pynmeagps.nmeatypes_core import GET

from drivers.lines import MAX_SENTENCE_BYTES
from hil.base.samples import CourseSpeed, Heading, PositionFix, PositionSigma, RateOfTurn, Sample

KNOT_M_S = 1852.0 / 3600.0
"""One international knot in m/s (exact by definition of the nautical mile)."""

MAX_RATE_OF_TURN_DEG_MIN = 3600.0
"""Largest believable |ROT| (60 °/s): a 1:24 model turns at a few °/s; beyond this it is noise."""

MAX_RAW_CHARS = 2 * MAX_SENTENCE_BYTES
"""Decoded.raw is cut to this length, so a run of binary noise does not flood the log."""

NO_FIX = "no fix"
INVALID = "invalid"
REASONS = ("not bytes", "empty", "too long", "no start", "bad characters", "no checksum",
           "bad checksum", "bad header", "unsupported", "field count", "bad field", "parse error",
           NO_FIX, INVALID, "missing field", "out of range")
"""Every rejection reason the decoder can give."""

_TIME = r"\d{6}(?:\.\d{1,6})?"
_DATE = r"\d{6}"
_LAT = r"\d{4}\.\d+"
_LON = r"\d{5}\.\d+"
_DECIMAL = r"-?(?:\d+(?:\.\d*)?|\.\d+)"  # signed, so a negative speed is "out of range"
_INT = r"-?\d+"


def _syntax(*patterns: str) -> re.Pattern[str]:
    """One regex for a whole payload: each field matches its pattern or is empty."""
    return re.compile(",".join(f"(?:{pattern})?" for pattern in patterns))


_RMC_FIELDS = (_TIME, "[AV]", _LAT, "[NS]", _LON, "[EW]", _DECIMAL, _DECIMAL, _DATE,
               _DECIMAL, "[EW]", "[A-Z]", "[A-Z]")
_PAYLOAD_SYNTAX: dict[str, dict[int, re.Pattern[str]]] = {
    "GGA": {14: _syntax(_TIME, _LAT, "[NS]", _LON, "[EW]", _INT, _INT, _DECIMAL, _DECIMAL, "M",
                        _DECIMAL, "M", _DECIMAL, _INT)},
    "RMC": {n: _syntax(*_RMC_FIELDS[:n]) for n in (11, 12, 13)},
    "GST": {8: _syntax(_TIME, *[_DECIMAL] * 7)},
    "HDT": {2: _syntax(_DECIMAL, "T")},
    "THS": {2: _syntax(_DECIMAL, "[AEMSV]")},
    "ROT": {2: _syntax(_DECIMAL, "[AV]")},
}
"""Per supported sentence: accepted field counts, each with the strict syntax of its payload."""

_HEADER = re.compile(r"[A-Z]{5}")
_CHECKSUM = re.compile(r"[0-9A-F]{2}")


class _Rejected(Exception):
    """Internal: a sentence failed a check; carries the reason."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True, slots=True)
class Decoded:
    """One decoded line: raw text (CR LF stripped, non-ASCII escaped), sentence identity such as
    "GPGGA" ("" when the header could not be read), and exactly one of sample or error."""
    raw: str
    talker_sentence: str
    sample: Sample | None
    error: str | None


class NmeaDecoder:
    """Decode NMEA 0183 sentences into samples; ``counts``: "accepted" and one key per reason."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()

    @property
    def rejected(self) -> int:
        """Total number of rejected lines."""
        return sum(n for reason, n in self.counts.items() if reason != "accepted")

    def decode(self, line: bytes, t_s: float) -> Decoded:
        """Decode one line received at t_s (s, clock of the run). Never raises."""
        raw, talker_sentence = "", ""
        try:
            if not isinstance(line, (bytes, bytearray, memoryview)):
                raise _Rejected("not bytes")
            data = bytes(line)
            if data.endswith(b"\n"):
                data = data[:-1]
            if data.endswith(b"\r"):
                data = data[:-1]
            raw = data[:MAX_RAW_CHARS].decode("ascii", errors="backslashreplace")
            talker_sentence, payload = _checked_frame(data)
            sample = _to_sample(data, talker_sentence, payload, t_s)
        except _Rejected as rejection:
            return self._reject(raw, talker_sentence, rejection.reason)
        except Exception:  # noqa: BLE001 - the contract is: never raise, count instead
            return self._reject(raw, talker_sentence, "parse error")
        self.counts["accepted"] += 1
        return Decoded(raw, talker_sentence, sample, None)

    def _reject(self, raw: str, talker_sentence: str, reason: str) -> Decoded:
        self.counts[reason] += 1
        return Decoded(raw, talker_sentence, None, reason)


def nmea_checksum(body: bytes) -> int:
    """XOR of every byte between the start character and '*' (NMEA 0183 checksum)."""
    return reduce(xor, body, 0)


def _checked_frame(data: bytes) -> tuple[str, str]:
    """Framing and checksum checks; the header (e.g. "GPGGA") and the payload after its comma."""
    if not data:
        raise _Rejected("empty")
    if len(data) > MAX_SENTENCE_BYTES:
        raise _Rejected("too long")
    if data[0] not in b"$!":
        raise _Rejected("no start")
    if not data.isascii():
        raise _Rejected("bad characters")
    text = data.decode("ascii")
    if not text.isprintable():
        raise _Rejected("bad characters")
    star = text.find("*")
    if star < 0:
        raise _Rejected("no checksum")
    if star != len(text) - 3 or not _CHECKSUM.fullmatch(text, star + 1):
        raise _Rejected("bad checksum")
    if int(text[star + 1:], 16) != nmea_checksum(data[1:star]):
        raise _Rejected("bad checksum")
    header, _, payload = text[1:star].partition(",")
    return header, payload


def _to_sample(data: bytes, header: str, payload: str, t_s: float) -> Sample:
    """Header and payload syntax checks, pynmeagps, then the sentence's own rules."""
    if data[0] == 0x21 or header.startswith("P"):  # '!' encapsulated (AIS), proprietary
        raise _Rejected("unsupported")
    if not _HEADER.fullmatch(header):
        raise _Rejected("bad header")
    syntax_by_count = _PAYLOAD_SYNTAX.get(header[2:])
    if syntax_by_count is None:
        raise _Rejected("unsupported")
    syntax = syntax_by_count.get(payload.count(",") + 1)
    if syntax is None:
        raise _Rejected("field count")
    if not syntax.fullmatch(payload):
        raise _Rejected("bad field")
    # the checksum was verified above (and required, which pynmeagps does not insist on)
    message = NMEAReader.parse(data, msgmode=GET, validate=0)
    if message is None:
        raise _Rejected("parse error")
    return _TO_SAMPLE[header[2:]](message, t_s)


def _present(value: Any) -> bool:
    """pynmeagps leaves an empty field as ""."""
    return not (isinstance(value, str) and value == "")


def _number(value: Any, low: float = -math.inf, high: float = math.inf) -> float:
    """A required numeric field, finite and within [low, high]."""
    if not _present(value):
        raise _Rejected("missing field")
    number = float(value)
    if not math.isfinite(number) or not low <= number <= high:
        raise _Rejected("out of range")
    return number


def _optional_number(value: Any, low: float = -math.inf, high: float = math.inf) -> float | None:
    """An optional numeric field: None when empty, else as _number (finite, within [low, high])."""
    return _number(value, low, high) if _present(value) else None


def _frames_deg(nmea_deg: float) -> float:
    """An NMEA angle in [0, 360] as hil.base.frames wants it, (-180, 180] (exact, unlike fmod)."""
    return nmea_deg - 360.0 if nmea_deg > 180.0 else nmea_deg


def _utc_s(message: NMEAMessage) -> float:
    """Seconds since midnight UTC from the sentence's hhmmss.ss time field."""
    time = message.time
    if not _present(time):  # pynmeagps gives "" for an empty field and for e.g. 246060
        raise _Rejected("out of range" if message.payload[0] else "missing field")
    return time.hour * 3600.0 + time.minute * 60.0 + time.second + time.microsecond * 1e-6


def _position_deg(message: NMEAMessage, lat_index: int) -> tuple[float, float]:
    """Latitude and longitude (deg, signed by N/S, E/W), with the minutes checked below 60."""
    lat_field, ns, lon_field, ew = message.payload[lat_index:lat_index + 4]
    if not (lat_field and ns and lon_field and ew):
        raise _Rejected("missing field")
    if float(lat_field[2:]) >= 60.0 or float(lon_field[3:]) >= 60.0:
        raise _Rejected("out of range")
    return _number(message.lat, -90.0, 90.0), _number(message.lon, -180.0, 180.0)


def _gga(message: NMEAMessage, t_s: float) -> PositionFix:
    quality = int(_number(message.quality, 0.0, 8.0))
    if quality == 0:
        raise _Rejected(NO_FIX)
    lat_deg, lon_deg = _position_deg(message, 1)
    return PositionFix(t_s=t_s, lat_deg=lat_deg, lon_deg=lon_deg, quality=quality,
                       num_satellites=int(_number(message.numSV, 0.0)),
                       hdop=_number(message.HDOP, 0.0), utc_s=_utc_s(message),
                       altitude_msl_m=_optional_number(message.alt, -1e4, 1e5),
                       geoid_separation_m=_optional_number(message.sep, -200.0, 200.0))


def _rmc(message: NMEAMessage, t_s: float) -> CourseSpeed:
    if message.status == "V" or getattr(message, "posMode", "") == "N":
        raise _Rejected(NO_FIX)
    if message.status != "A":
        raise _Rejected("missing field")
    if len(message.payload) > 8 and message.payload[8] and not _present(message.date):
        raise _Rejected("out of range")  # ddmmyy digits that are not a calendar date
    lat_deg, lon_deg = _position_deg(message, 2)
    return CourseSpeed(t_s=t_s, valid=True, lat_deg=lat_deg, lon_deg=lon_deg,
                       speed_over_ground_m_s=_number(message.spd, 0.0) * KNOT_M_S,
                       course_over_ground_deg=_frames_deg(_number(message.cog, 0.0, 360.0)),
                       utc_s=_utc_s(message))


def _gst(message: NMEAMessage, t_s: float) -> PositionSigma:
    return PositionSigma(t_s=t_s, sigma_lat_m=_number(message.stdLat, 0.0),
                         sigma_lon_m=_number(message.stdLong, 0.0), utc_s=_utc_s(message),
                         sigma_alt_m=_optional_number(message.stdAlt, 0.0))


def _hdt(message: NMEAMessage, t_s: float) -> Heading:
    if message.headingTu != "T":
        raise _Rejected("missing field")
    return Heading(t_s=t_s, heading_deg=_frames_deg(_number(message.headingT, 0.0, 360.0)), mode="")


def _ths(message: NMEAMessage, t_s: float) -> Heading:
    if message.mi == "V":
        raise _Rejected(INVALID)
    if message.mi == "":
        raise _Rejected("missing field")
    return Heading(t_s=t_s, heading_deg=_frames_deg(_number(message.headt, 0.0, 360.0)),
                   mode=message.mi)


def _rot(message: NMEAMessage, t_s: float) -> RateOfTurn:
    if message.valid != "A":
        raise _Rejected(INVALID if message.valid == "V" else "missing field")
    rate_deg_min = _number(message.rot, -MAX_RATE_OF_TURN_DEG_MIN, MAX_RATE_OF_TURN_DEG_MIN)
    return RateOfTurn(t_s=t_s, rate_of_turn_deg_s=rate_deg_min / 60.0)


_TO_SAMPLE: dict[str, Callable[[NMEAMessage, float], Sample]] = {
    "GGA": _gga, "RMC": _rmc, "GST": _gst, "HDT": _hdt, "THS": _ths, "ROT": _rot,
}
