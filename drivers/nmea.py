"""NMEA 0183 sentence → protocol-free sample: the back end of the DGPS and gyrocompass drivers.

:class:`NmeaDecoder` takes one line (as framed by :class:`drivers.lines.LineSplitter`, with or
without CR LF) and returns a :class:`Decoded`: the raw text for the log, the sentence's identity
and either a :mod:`hil.base.samples` sample or the reason it was rejected. It never raises, whatever
the bytes; every outcome is counted in ``decoder.counts``.

Decoding is by meaning, not by shape: pynmeagps types the payload (its payload definitions know
every NMEA 0183 2.x-4.x layout, its converters read each field, missing trailing fields and extra
ones are tolerated; :func:`typed_fields` reads them as ``NMEAReader.parse`` does, without building
an NMEAMessage), and this module asks only what the sample needs. Real receivers send GGA with 13,
14 or 15 fields (Saab R4, NMEA 4.x, BeiDou), RMC with 11 to 14 (NMEA 2.0 to 4.11, a mode letter in
place of the magnetic E/W), empty satellites/HDOP/altitude/SOG/COG/magnetic variation; all are
accepted.

=====  ===========================================  ==============================================
GGA    time, lat, N/S, lon, E/W, quality (6 needed)  PositionFix (quality 0 → "no fix"; 1-8 carried
                                                     as ``quality``, the gates grade it by
                                                     :mod:`hil.base.fix_quality`)
RMC    time, status, lat, N/S, lon, E/W, SOG, COG    CourseSpeed (status V or mode N → "no fix";
       (8 needed; the date is not)                   empty SOG/COG → None)
GST    time, rms, major, minor, orient, σlat, σlon   PositionSigma (σ in metres)
HDT    heading, T                                    Heading (mode "": HDT has none)
THS    heading, mode                                 Heading (mode V → "invalid"; A, E, M, S
                                                     carried as ``mode``, the gates grade it)
ROT    rate deg/min (+ starboard), status            RateOfTurn deg/s (V → "invalid")
=====  ===========================================  ==============================================

A gyro that sends HDT and THS for one measurement (as :class:`sim.sensors.GyroSim` does) gives
two Heading samples with the same angle; a consumer wanting one per measurement can keep those
with a mode (THS) when the source sends THS.

Any talker is accepted (GP, GN, GB, BD, HE, HC, IN, ...); proprietary ``$P...`` and encapsulated
``!...`` sentences, and every other type, are "unsupported" (valid NMEA the gateway does not use).

Checks, in order, each with its rejection reason (the keys of ``counts`` besides "accepted"):

1. framing: "not bytes", "empty", "too long" (over :data:`drivers.lines.MAX_SENTENCE_BYTES`),
   "no start" (first byte neither ``$`` nor ``!``), "bad characters" (not printable ASCII);
2. checksum, required: "no checksum" (no ``*``), "bad checksum" (not ``*`` + two hex digits at the
   end, or an XOR that does not match). Hex digits of either case are accepted (Magellan writes
   lower case): the XOR is what protects the sentence, and it is checked whatever the case;
3. "bad header" (not five letters/digits), "unsupported", "field count" (fewer fields than the
   sentence's meaning needs: GGA 6, RMC 8, GST 7, HDT 1, THS 2, ROT 2; more are ignored): a
   sentence cut short is counted by what it lacks;
4. "bad field": pynmeagps could not read a field the sample needs as its type, or a flag that is
   not one the sentence defines (N/S, E/W, HDT's T, a THS mode). A field the sample does not need
   (:data:`SAMPLE_FIELDS`: RMC's date and magnetic variation, GGA's units and correction age, GST's
   RMS and ellipse) never refuses the sentence, however malformed;
5. "parse error": pynmeagps refused the sentence for another reason;
6. validity, honoured before anything else in the payload is required: "no fix", "invalid";
7. "missing field" (a field the sample needs is empty), "out of range" (a number that is not
   finite -- pynmeagps reads "nan" and "inf" as floats --, latitude beyond ±90°, longitude beyond
   ±180°, minutes ≥ 60, a negative lat/lon magnitude, heading or course beyond [0, 360], quality
   beyond 0–8, a negative speed, σ, HDOP or satellite count, |ROT| above
   :data:`MAX_RATE_OF_TURN_DEG_MIN`).

Optional fields (satellites, HDOP, SOG, COG, the UTC time) that are empty become None in the
sample; when present they are range-checked like the rest, so no non-finite number leaves here.

Angles in the samples follow :mod:`hil.base.frames`: heading and course over ground are wrapped to
(-180, 180] (NMEA sends [0, 360)). Speed over ground is converted from knots to m/s with the exact
international knot, 1852 m / 3600 s.

Cost (timeit on this 2-core machine, 19 Dec 2026; the tests do no wall-clock timing): GGA 31 µs,
RMC 24 µs, GST 14 µs, HDT/THS/ROT 7 µs (with an NMEAMessage built per sentence and strptime for
every time field, as first written: 196, 207, 135, 60); a line rejected at its checksum 4 µs.

The fast path: a sentence of the forms the simulator sends (and most real receivers: the plain
numbers, times and positions) is read first by :mod:`drivers.nmea_direct`, one regular expression
per type, to the same sample as above; anything it does not read exactly so (every rejection, every
odd form) comes here. tests/test_nmea_direct.py holds the two paths, and pynmeagps, to the same
results.
"""
from __future__ import annotations

import datetime
import math
import re
from collections import Counter
from collections.abc import Callable
from functools import lru_cache, partial
from types import SimpleNamespace
from typing import Any, NamedTuple

from pynmeagps import NMEAMessage
from pynmeagps.nmeatypes_core import CH, DE, DM, DT, HX, IN, LAD, LND, QS, ST, TM
from pynmeagps.nmeatypes_get import NMEA_PAYLOADS_GET

from drivers.lines import MAX_SENTENCE_BYTES
from drivers.nmea_direct import (
    CHECKSUM_VALUES,
    KNOT_M_S,
    MAX_RATE_OF_TURN_DEG_MIN,
    nmea_checksum,
    read_direct,
)
from hil.base.fix_quality import GGA_QUALITIES, HIGHEST_QUALITY, RMC_MODES, RMC_NO_FIX_MODES, THS_MODES
from hil.base.samples import CourseSpeed, Heading, PositionFix, PositionSigma, RateOfTurn, Sample

MAX_RAW_CHARS = 2 * MAX_SENTENCE_BYTES
"""Decoded.raw is cut to this length, so a run of binary noise does not flood the log."""

NO_FIX = "no fix"
INVALID = "invalid"
FRAME_REASONS = ("not bytes", "empty", "too long", "no start", "bad characters")
"""Rejections of lines that are not NMEA sentences at all (no start, binary, overlong)."""
CHECKSUM_REASONS = ("no checksum", "bad checksum")
REASONS = (*FRAME_REASONS, *CHECKSUM_REASONS, "bad header", "unsupported", "field count",
           "bad field", "parse error", NO_FIX, INVALID, "missing field", "out of range")
"""Every rejection reason the decoder can give."""

SENTENCE_TYPES = ("GGA", "RMC", "GST", "HDT", "THS", "ROT")
"""The sentence types the gateway decodes into samples (the header without its talker)."""

MIN_FIELDS = {"GGA": 6, "RMC": 8, "GST": 7, "HDT": 1, "THS": 2, "ROT": 2}
"""Fields each type needs to mean something: GGA up to its quality, RMC up to its course over
ground (its meaning is course and speed: a sentence cut before them lacks them, where empty ones
are the receiver's "not known"), GST up to σlon, THS and ROT their validity flag; HDT only its
heading (the "T" says what HDT already means)."""

SAMPLE_FIELDS = {"GGA": frozenset({0, 1, 2, 3, 4, 5, 6, 7, 8, 10}),
                 "RMC": frozenset({0, 1, 2, 3, 4, 5, 6, 7, 10, 11}),
                 "GST": frozenset({0, 5, 6, 7}),
                 "HDT": frozenset({0, 1}), "THS": frozenset({0, 1}), "ROT": frozenset({0, 1})}
"""The payload fields (0-based) each sample is made of; any other field (GGA's units, age and
station of the corrections, RMC's date and magnetic variation, GST's RMS and error ellipse) is
never needed, so it never refuses the sentence, however it is written (RMC's field 10 is the
variation's E/W, or the mode where a receiver writes it there: :func:`_rmc_mode`)."""

_HEADER = re.compile(r"[A-Z0-9]{5}")


class _Rejected(Exception):
    """Internal: a sentence failed a check; carries the reason."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class Decoded(NamedTuple):
    """One decoded line: raw text (CR LF stripped, non-ASCII escaped), sentence identity such as
    "GPGGA" ("" when the header could not be read), and exactly one of sample or error.

    A NamedTuple, immutable as a frozen dataclass but built in a third of the time: one per line
    received."""
    raw: str
    talker_sentence: str
    sample: Sample | None
    error: str | None

    @property
    def sentence_type(self) -> str:
        """The type without its talker ("GGA" of "GPGGA"); "" when the header was not read."""
        return self.talker_sentence[2:]


_decoded = partial(tuple.__new__, Decoded)
"""_decoded((raw, talker_sentence, sample, error)): a Decoded without the call of NamedTuple's
Python __new__ (a third fewer instructions; a direct read's, one per sentence)."""


class NmeaDecoder:
    """Decode NMEA 0183 sentences into samples; ``counts``: "accepted" and one key per reason.

    direct: read the sentences of the simulator's forms by :mod:`drivers.nmea_direct` first (the
    same samples, a tenth of the cost); False sends every line down the general path, the
    reference tests/test_nmea_direct.py holds the direct reader to."""

    def __init__(self, direct: bool = True) -> None:
        self._accepted = 0   # an int, not a Counter key: counted on every sentence
        self._rejections: Counter[str] = Counter()
        self._direct = direct

    @property
    def counts(self) -> Counter[str]:
        """The lines so far: "accepted" and one key per rejection reason, those seen (a copy)."""
        counts = Counter({"accepted": self._accepted} if self._accepted else {})
        counts.update(self._rejections)
        return counts

    @property
    def rejected(self) -> int:
        """Total number of rejected lines."""
        return sum(self._rejections.values())

    def decode(self, line: bytes, t_s: float) -> Decoded:
        """Decode one line received at t_s (s, clock of the run). Never raises."""
        raw, talker_sentence = "", ""
        try:
            if self._direct:
                direct = read_direct(line, t_s)
                if direct is not None:
                    self._accepted += 1
                    return _decoded(direct)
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
        self._accepted += 1
        return Decoded(raw, talker_sentence, sample, None)

    def _reject(self, raw: str, talker_sentence: str, reason: str) -> Decoded:
        self._rejections[reason] += 1
        return Decoded(raw, talker_sentence, None, reason)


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
    if star != len(text) - 3 or CHECKSUM_VALUES.get(text[star + 1:]) != nmea_checksum(data[1:star]):
        raise _Rejected("bad checksum")
    header, _, payload = text[1:star].partition(",")
    return header, payload


def _to_sample(data: bytes, header: str, payload: str, t_s: float) -> Sample:
    """Header and field-count checks, pynmeagps, then the sentence's own rules."""
    if data[0] == 0x21 or header.startswith("P"):  # '!' encapsulated (AIS), proprietary
        raise _Rejected("unsupported")
    if not _HEADER.fullmatch(header):
        raise _Rejected("bad header")
    kind = header[2:]
    if kind not in MIN_FIELDS:
        raise _Rejected("unsupported")
    fields = payload.split(",")
    if len(fields) < MIN_FIELDS[kind]:
        raise _Rejected("field count")
    try:
        message = typed_fields(kind, fields)
    except _TYPE_ERRORS:
        message = _sample_fields_typed(kind, fields)
    return _TO_SAMPLE[kind](message, fields, t_s)


def _sample_fields_typed(kind: str, fields: list[str]) -> TypedFields:
    """The fields of the sample (:data:`SAMPLE_FIELDS`) typed, every other one read as empty: a
    sentence pynmeagps could not type is refused ("bad field") only for a field the sample needs."""
    needed = SAMPLE_FIELDS[kind]
    try:
        return typed_fields(kind, [text if i in needed else "" for i, text in enumerate(fields)])
    except _TYPE_ERRORS:
        raise _Rejected("bad field") from None


_TYPE_ERRORS = (AttributeError, OverflowError, TypeError, ValueError)
"""What pynmeagps's converters raise for a field that is not of its type (NMEAMessage wraps the
same four in NMEATypeError)."""


class TypedFields(SimpleNamespace):
    """A sentence's fields by pynmeagps's attribute names (``lat``, ``quality``, ``headt`` ...),
    typed as pynmeagps types them; a field beyond the sentence's end is absent."""


def typed_fields(kind: str, fields: list[str]) -> TypedFields:
    """The payload fields of a standard sentence of type kind ("GGA" ...), read as
    ``pynmeagps.NMEAReader.parse(..., msgmode=GET)`` reads them: by pynmeagps's own payload
    definition for the type (``NMEA_PAYLOADS_GET``, NMEA 0183 4.11 layouts), each field converted by
    its own converter (``NMEAMessage.str2val``: float, int, (d)ddmm.mm to degrees, hhmmss.ss and
    ddmmyy to time and date, "" for an empty field or a time/date that is not one), the definition
    cut at the sentence's last field and latitude/longitude signed by N/S and E/W.

    Why not ``NMEAReader.parse`` itself: it builds an immutable NMEAMessage whose per-attribute
    bookkeeping costs three to seven times the conversions (GGA 156 µs against 44 µs, THS 37 against
    5); lockstep decodes two sentences every 0.1 s tick. tests/test_nmea_fields.py checks, on every
    sentence of the real receivers' corpus and on generated ones, that both give the same values
    and refuse the same fields.

    Raises one of ``_TYPE_ERRORS`` for a field pynmeagps cannot read as its type."""
    typed = TypedFields()
    values = typed.__dict__
    for (name, field_type, convert), text in zip(_LAYOUTS[kind], fields):
        if convert is None:
            values[name] = text
            # pynmeagps signs the magnitude by the hemisphere letter that follows it
            if field_type == LND and isinstance(values.get("lon"), (int, float)):
                values["lon"] = -abs(values["lon"]) if text == "W" else abs(values["lon"])
            elif field_type == LAD and isinstance(values.get("lat"), (int, float)):
                values["lat"] = -abs(values["lat"]) if text == "S" else abs(values["lat"])
        else:
            values[name] = convert(text)
    return typed


@lru_cache(maxsize=16)
def _clock_value(text: str, field_type: str) -> Any:
    """pynmeagps's date conversion (``datetime.strptime``, 16 µs) of one field text: a pure
    function, and a receiver repeats the same date in every RMC of the day, so the last few are
    kept."""
    return NMEAMessage.str2val(text, field_type)


_PLAIN_TIME = re.compile(r"([01][0-9]|2[0-3])([0-5][0-9])([0-5][0-9])(?:\.([0-9]{1,6}))?")
"""hhmmss or hhmmss.f to hhmmss.ffffff with every part in its range: the shape nearly every time
field has, which ``datetime.strptime(text, "%H%M%S.%f")`` (pynmeagps's ``time2utc``, a 6-digit
text given ".00" first) reads as exactly these numbers."""


def _utc_time(text: str) -> Any:
    """``NMEAMessage.str2val(text, TM)``: a ``datetime.time``, or "" for a text that is not one.

    The time changes with every fix, so a cache does not help; strptime costs 16 µs a field, about
    a fifth of decoding a GGA. A plain hhmmss[.f] is read directly (the same time: %H, %M and %S
    each match their two digits first and %f up to six, padded right with zeros); anything else
    (leap second 60, one-digit fields, spaces, out of range) goes to pynmeagps itself.
    tests/test_nmea_fields.py compares both on the corpus and on generated texts."""
    plain = _PLAIN_TIME.fullmatch(text)
    if plain is None:
        return NMEAMessage.str2val(text, TM)
    hours, minutes, seconds, fraction = plain.groups()
    micro = int(fraction.ljust(6, "0")) if fraction else 0
    return datetime.time(int(hours), int(minutes), int(seconds), micro)


def _decimal(text: str) -> float | str:
    """``NMEAMessage.str2val(text, DE)``: float, an empty field left as ""."""
    return float(text) if text != "" else text


def _integer(text: str) -> int | str:
    """``NMEAMessage.str2val(text, IN)``: int, an empty field left as ""."""
    return int(text) if text != "" else text


def _converter(field_type: str) -> Callable[[str], Any] | None:
    """The conversion ``NMEAMessage.str2val`` applies to a field of field_type, chosen once per
    layout instead of by its chain of comparisons for every field: None for the types it leaves as
    text, its two one-liners for decimals and integers, the cached clock conversion for times and
    dates, and str2val itself for the rest ((d)ddmm.mm, and any type it refuses)."""
    if field_type in _AS_TEXT:
        return None
    if field_type == DE:
        return _decimal
    if field_type == IN:
        return _integer
    if field_type == TM:
        return _utc_time
    if field_type in (DT, DM):
        return partial(_clock_value, field_type=field_type)
    return partial(NMEAMessage.str2val, att=field_type)


_AS_TEXT = (CH, ST, LAD, LND, QS, HX)
"""The field types ``NMEAMessage.str2val`` returns unchanged."""

_LAYOUTS = {kind: tuple((name, field_type, _converter(field_type))
                        for name, field_type in NMEA_PAYLOADS_GET[kind].items())
            for kind in SENTENCE_TYPES}
"""Per decoded type: pynmeagps's payload definition as (attribute, field type, converter)."""


def _present(value: Any) -> bool:
    """pynmeagps leaves an empty field as "" (and an attribute it never reached absent)."""
    return not (isinstance(value, str) and value == "")


def _number(value: Any, low: float = -math.inf, high: float = math.inf) -> float:
    """A required numeric field, finite and within [low, high]."""
    if not _present(value):
        raise _Rejected("missing field")
    number = float(value)
    if not math.isfinite(number) or not low <= number <= high:
        raise _Rejected("out of range")
    return number


def _optional(value: Any, low: float = -math.inf, high: float = math.inf) -> float | None:
    """An optional numeric field: None when empty or absent, else checked as _number."""
    return _number(value, low, high) if _present(value) else None


def _field(fields: list[str], index: int) -> str:
    return fields[index] if index < len(fields) else ""


def _frames_deg(nmea_deg: float) -> float:
    """An NMEA angle in [0, 360] as hil.base.frames wants it, (-180, 180] (exact, unlike fmod)."""
    return nmea_deg - 360.0 if nmea_deg > 180.0 else nmea_deg


def _utc_s(message: TypedFields, fields: list[str]) -> float | None:
    """Seconds since midnight UTC from the sentence's hhmmss.ss time field (None when empty)."""
    time = getattr(message, "time", "")
    if not _present(time):  # pynmeagps gives "" for an empty field and for e.g. 246060
        if fields[0]:
            raise _Rejected("bad field")
        return None
    return time.hour * 3600.0 + time.minute * 60.0 + time.second + time.microsecond * 1e-6


def _dmm_magnitude(field: str) -> None:
    """A (d)ddmm.mm field carries a magnitude (the sign is N/S, E/W) with minutes below 60."""
    value = float(field)
    if not math.isfinite(value) or value < 0.0 or value % 100.0 >= 60.0:
        raise _Rejected("out of range")


def _position_deg(message: TypedFields, fields: list[str], lat_index: int) -> tuple[float, float]:
    """Latitude and longitude (deg, signed by N/S, E/W), each checked for its meaning."""
    lat_field, ns, lon_field, ew = fields[lat_index:lat_index + 4]
    if not (lat_field and ns and lon_field and ew):
        raise _Rejected("missing field")
    if ns not in ("N", "S") or ew not in ("E", "W"):
        raise _Rejected("bad field")
    if not (_present(message.lat) and _present(message.lon)):
        raise _Rejected("bad field")  # pynmeagps could not read the (d)ddmm.mm form
    _dmm_magnitude(lat_field)
    _dmm_magnitude(lon_field)
    return _number(message.lat, -90.0, 90.0), _number(message.lon, -180.0, 180.0)


def _gga(message: TypedFields, fields: list[str], t_s: float) -> PositionFix:
    quality = int(_number(message.quality, 0.0, float(HIGHEST_QUALITY)))
    if not GGA_QUALITIES[quality].fix:
        raise _Rejected(NO_FIX)
    lat_deg, lon_deg = _position_deg(message, fields, 1)
    satellites = _optional(getattr(message, "numSV", ""), 0.0)
    return PositionFix(t_s=t_s, lat_deg=lat_deg, lon_deg=lon_deg, quality=quality,
                       num_satellites=None if satellites is None else int(satellites),
                       hdop=_optional(getattr(message, "HDOP", ""), 0.0),
                       utc_s=_utc_s(message, fields),
                       altitude_msl_m=_optional(getattr(message, "alt", ""), -1e4, 1e5),
                       geoid_separation_m=_optional(getattr(message, "sep", ""), -200.0, 200.0))


def _rmc_mode(message: TypedFields, fields: list[str]) -> str:
    """The mode letter: field 12 (NMEA 2.3+), or field 11 when a receiver puts it in place of the
    magnetic variation's E/W with the variation empty (Saab R4, Motorola: 11 fields)."""
    mode = getattr(message, "posMode", "")
    if _present(mode):
        return mode
    if len(fields) == 11 and not fields[9] and fields[10] in RMC_MODES:
        return fields[10]
    return ""


def _rmc(message: TypedFields, fields: list[str], t_s: float) -> CourseSpeed:
    if message.status == "V" or _rmc_mode(message, fields) in RMC_NO_FIX_MODES:
        raise _Rejected(NO_FIX)
    if message.status != "A":
        raise _Rejected("missing field" if not message.status else "bad field")
    lat_deg, lon_deg = _position_deg(message, fields, 2)
    speed_kn = _optional(message.spd, 0.0)
    course = _optional(message.cog, 0.0, 360.0)
    return CourseSpeed(t_s=t_s, valid=True, lat_deg=lat_deg, lon_deg=lon_deg,
                       speed_over_ground_m_s=None if speed_kn is None else speed_kn * KNOT_M_S,
                       course_over_ground_deg=None if course is None else _frames_deg(course),
                       utc_s=_utc_s(message, fields))


def _gst(message: TypedFields, fields: list[str], t_s: float) -> PositionSigma:
    return PositionSigma(t_s=t_s, sigma_lat_m=_number(message.stdLat, 0.0),
                         sigma_lon_m=_number(message.stdLong, 0.0),
                         utc_s=_utc_s(message, fields),
                         sigma_alt_m=_optional(getattr(message, "stdAlt", ""), 0.0))


def _hdt(message: TypedFields, fields: list[str], t_s: float) -> Heading:
    if _field(fields, 1) not in ("T", ""):
        raise _Rejected("bad field")  # "M" would be a magnetic heading in a true-heading sentence
    return Heading(t_s=t_s, heading_deg=_frames_deg(_number(message.headingT, 0.0, 360.0)), mode="")


def _ths(message: TypedFields, fields: list[str], t_s: float) -> Heading:
    mode = THS_MODES.get(fields[1])
    if mode is not None and not mode.valid:
        raise _Rejected(INVALID)
    if fields[1] == "":
        raise _Rejected("missing field")
    if mode is None:
        raise _Rejected("bad field")
    return Heading(t_s=t_s, heading_deg=_frames_deg(_number(message.headt, 0.0, 360.0)),
                   mode=mode.letter)


def _rot(message: TypedFields, fields: list[str], t_s: float) -> RateOfTurn:
    status = fields[1]
    if status != "A":
        raise _Rejected(INVALID if status == "V" else "missing field" if not status else "bad field")
    rate_deg_min = _number(message.rot, -MAX_RATE_OF_TURN_DEG_MIN, MAX_RATE_OF_TURN_DEG_MIN)
    return RateOfTurn(t_s=t_s, rate_of_turn_deg_s=rate_deg_min / 60.0)


_TO_SAMPLE: dict[str, Callable[[TypedFields, list[str], float], Sample]] = {
    "GGA": _gga, "RMC": _rmc, "GST": _gst, "HDT": _hdt, "THS": _ths, "ROT": _rot,
}
