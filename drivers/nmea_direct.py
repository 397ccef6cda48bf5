"""The direct reader: the sentences the simulator sends (sim/sensors.py), and real receivers' of the
same shape, read by one regular expression per type instead of pynmeagps's field-by-field typing.

:class:`drivers.nmea.NmeaDecoder` asks :func:`read_direct` first. It answers only for a sentence
that the general path (pynmeagps underneath) would accept, read to the same sample bit for bit: a
checksum that matches, every field the sample is made of in a plain form whose conversion is the
one pynmeagps applies (``float()``, ``int()``, (d)ddmm.mm as its ``dmm2ddd`` computes it, hhmmss[.f]
as ``strptime`` reads it), every range and flag check passed. For anything else (a rejection, a
leap second, an empty field where this reader wants a value, a number written with a "+" or an
exponent, a sentence cut short) it answers None and the general path decides, so the reader is never
stricter than the parser it stands in for. tests/test_nmea_direct.py compares the two, and samples
made from pynmeagps's own ``NMEAReader``, on the real receivers' corpus and generated sentences.

=====  ======================================================================================
GGA    time, lat, N/S, lon, E/W, quality 1-8, satellites, HDOP, altitude, unit, separation, ...
       (time, satellites, HDOP, altitude, separation may be empty)
RMC    time, A, lat, N/S, lon, E/W, SOG, COG, date, variation, E/W[, mode not N or V, ...]
GST    time, rms, major, minor, orientation, σlat, σlon, σalt, ...
HDT    heading, T, ...;  THS: heading, mode A/E/M/S, ...;  ROT: rate, A, ...
=====  ======================================================================================

The fields the sample is not made of (:data:`drivers.nmea.SAMPLE_FIELDS`'s complement: units,
corrections, date, variation, error ellipse), and any number of fields after the last one read, are
taken as they come: the general path never refuses a sentence for them either.

Why it is written as it is: lockstep decodes 2.2 sentences every 0.1 s tick, so each step is the
cheapest form that gives the same value (tests/bench/decode_counts.py counts the instructions):
possessive quantifiers (``*+``, ``?+``) where backtracking can never find another match (every
field ends at a ',' or '*' its characters exclude), which halves the regular expressions' cost;
the groups read in one ``match.groups()``; two- and three-digit numbers looked up in a table
instead of ``int()``; the frames' wrap of an angle written out in the reader that needs it.

Cost (callgrind, instructions, 20 Dec 2026, NmeaDecoder.decode included): a simulated GGA 60 000,
RMC 57 000, GST 34 000, HDT/THS/ROT 20 000, against 104 000, 86 000, 55 000 and 31 000 before
these forms, and 250 000 to 600 000 by the general path.
"""
from __future__ import annotations

import math
import re
from functools import reduce
from operator import xor

from drivers.lines import MAX_SENTENCE_BYTES
from hil.base.fix_quality import RMC_MODES, RMC_NO_FIX_MODES
from hil.base.samples import CourseSpeed, Heading, PositionFix, PositionSigma, RateOfTurn, Sample

KNOT_M_S = 1852.0 / 3600.0
"""One international knot in m/s (exact by definition of the nautical mile)."""

MAX_RATE_OF_TURN_DEG_MIN = 3600.0
"""Largest believable |ROT| (60 °/s): a 1:24 model turns at a few °/s; beyond this it is noise."""

_from_bytes = int.from_bytes  # a module global: looked up once, not as an attribute per call


def nmea_checksum(body: bytes) -> int:
    """XOR of every byte between the start character and '*' (NMEA 0183 checksum).

    A body of 17 to 128 bytes (a DGPS sentence) is read as one integer and folded onto itself in
    halves (the high 64 bytes onto the low 64, ... down to the lowest byte; the folds above the
    body's length skipped): a few shifts and XORs instead of one per byte, 8 800 against 17 200
    instructions for a GGA (callgrind). A shorter body (a gyro's, 4 900) or a longer one, byte by
    byte: for 16 bytes or fewer that is as cheap as the folds."""
    length = len(body)
    if not 16 < length <= 128:
        return reduce(xor, body, 0)
    value = _from_bytes(body, "little")
    if length > 64:
        value ^= value >> 512
    if length > 32:
        value ^= value >> 256
    if length > 16:
        value ^= value >> 128
    value ^= value >> 64
    value ^= value >> 32
    value ^= value >> 16
    value ^= value >> 8
    return value & 0xFF


CHECKSUM_VALUES = {f"{high}{low}": int(f"{high}{low}", 16)
                   for high in "0123456789ABCDEFabcdef" for low in "0123456789ABCDEFabcdef"}
"""Every two-hex-digit checksum field (either case) and its value: one lookup checks the form and
reads the number (a regex and int() cost five times as much)."""

_DIGITS = {text: int(text) for width in (1, 2, 3)
           for text in (f"{n:0{width}d}" for n in range(10 ** width))}
"""``int(text)`` of every text of one to three decimal digits ("7", "09", "123")."""

_MICROSECONDS = {None: 0, **{text: int(text.ljust(6, "0")) for width in (1, 2)
                             for text in (f"{n:0{width}d}" for n in range(10 ** width))}}
"""A time's fraction of a second (one or two digits, None when absent) in whole µs, as
``int(fraction.ljust(6, "0"))`` reads it; longer fractions are converted."""

_TALKER = r"\$(?P<header>[A-OQ-Z0-9][A-Z0-9]"  # '$', a talker (not proprietary $P...), the type
_TIME = (r"(?:(?P<hh>[01][0-9]|2[0-3])(?P<mi>[0-5][0-9])(?P<ss>[0-5][0-9])"
         r"(?:\.(?P<fr>[0-9]{1,6}+))?+)?+")
_NUMBER = r"-?+[0-9]{1,9}+(?:\.[0-9]{1,9}+)?+"   # what float() reads; never beyond a double's range
_OTHER = r"[\x20-\x29\x2b\x2d-\x7e]*+"          # a field not read: printable, no ',' and no '*'
_CHECKSUM = r"\*(?P<checksum>[0-9A-Fa-f]{2})\r?\n?"  # what decode strips: LF, then CR
_END = rf"(?:,{_OTHER})*+{_CHECKSUM}"
_POSITION = (r"(?P<lat>(?P<lat_deg>[0-9]{2})(?P<lat_min>[0-9]{2}\.[0-9]{1,10}+)),(?P<ns>[NS]),"
             r"(?P<lon>(?P<lon_deg>[0-9]{3})(?P<lon_min>[0-9]{2}\.[0-9]{1,10}+)),(?P<ew>[EW])")
"""ddmm.mm latitude and dddmm.mm longitude (NMEA's widths; the general path reads the others),
with their hemispheres."""


_PATTERNS = {kind: re.compile(pattern) for kind, pattern in {
    "GGA": rf"{_TALKER}GGA),{_TIME},{_POSITION},(?P<quality>[1-8]),"
           rf"(?P<satellites>[0-9]{{1,3}}+)?+,(?P<hdop>{_NUMBER})?+,(?P<alt>{_NUMBER})?+,{_OTHER},"
           rf"(?P<sep>{_NUMBER})?+{_END}",
    "RMC": rf"{_TALKER}RMC),{_TIME},A,{_POSITION},(?P<sog>{_NUMBER})?+,"
           rf"(?P<cog>{_NUMBER})?+,{_OTHER},(?P<mv>{_OTHER}),(?P<mv_ew>{_OTHER})"
           rf"(?:,(?P<mode>{_OTHER})(?:,{_OTHER})*+)?+{_CHECKSUM}",
    "GST": rf"{_TALKER}GST),{_TIME},{_OTHER},{_OTHER},{_OTHER},{_OTHER},(?P<sigma_lat>{_NUMBER}),"
           rf"(?P<sigma_lon>{_NUMBER}),(?P<sigma_alt>{_NUMBER})?+{_END}",
    "HDT": rf"{_TALKER}HDT),(?P<heading>{_NUMBER}),T{_END}",
    "THS": rf"{_TALKER}THS),(?P<heading>{_NUMBER}),(?P<mode>[AEMS]){_END}",
    "ROT": rf"{_TALKER}ROT),(?P<rate>{_NUMBER}),A{_END}",
}.items()}
"""One regular expression per type, for the whole line (CR LF included). Its groups, in order: the
header (talker and type), the fields its reader below unpacks, the checksum."""

_BEYOND = object()
"""What _optional gives for a number outside its range (None is an empty field)."""


def read_direct(line: bytes, t_s: float) -> tuple[str, str, Sample, None] | None:
    """A :class:`drivers.nmea.Decoded`'s fields (the raw text, CR LF stripped as the decoder strips
    them, the header such as "GPGGA", the sample, no error) of one line received at t_s (s), when
    it is a sentence of a form read here, at most :data:`drivers.lines.MAX_SENTENCE_BYTES` long,
    that the general path accepts; else None."""
    try:
        text = line.decode("ascii")
        pattern, reader = _BY_MIDDLE_LETTER[text[4]]
    except (AttributeError, UnicodeDecodeError, IndexError, KeyError):
        return None   # not bytes, not ASCII, too short, or not of these types: the general path's
    match = pattern.fullmatch(text)
    if match is None:
        return None
    raw = text.rstrip("\r\n")
    groups = match.groups()
    if (len(raw) > MAX_SENTENCE_BYTES
            or CHECKSUM_VALUES[groups[-1]] != nmea_checksum(line[1:len(raw) - 3])):
        return None
    sample = reader(groups, t_s)
    return None if sample is None else (raw, groups[0], sample, None)


def _utc_s(hours: str | None, minutes: str, seconds: str, fraction: str | None) -> float | None:
    """Seconds since midnight UTC, as drivers.nmea._utc_s forms them from pynmeagps's time."""
    if hours is None:
        return None
    micro = _MICROSECONDS.get(fraction)
    if micro is None:
        micro = int(fraction.ljust(6, "0"))
    return _DIGITS[hours] * 3600.0 + _DIGITS[minutes] * 60.0 + _DIGITS[seconds] + micro * 1e-6


def _degrees(field: str, degrees: str, minutes: str) -> float | None:
    """pynmeagps's dmm2ddd of a (d)ddmm.mm field (its degrees' and minutes' parts given), None
    when its minutes are 60 or more (the general path refuses those)."""
    if not float(field) % 100.0 < 60.0:
        return None
    return round(abs(float(degrees)) + float(minutes) / 60, 10)


def _lat_lon(lat: str, lat_deg: str, lat_min: str, ns: str,
             lon: str, lon_deg: str, lon_min: str, ew: str) -> tuple[float, float] | None:
    """Latitude and longitude (deg, signed by N/S and E/W) within ±90° and ±180°, else None."""
    lat_value, lon_value = _degrees(lat, lat_deg, lat_min), _degrees(lon, lon_deg, lon_min)
    if lat_value is None or lon_value is None or not (lat_value <= 90.0 and lon_value <= 180.0):
        return None
    return (-lat_value if ns == "S" else lat_value), (-lon_value if ew == "W" else lon_value)


def _optional(text: str | None, low: float, high: float = math.inf) -> float | None | object:
    """An optional number: None when empty, the float when within [low, high], _BEYOND else."""
    if text is None:
        return None
    value = float(text)
    return value if low <= value <= high else _BEYOND


def _gga(groups: tuple, t_s: float) -> PositionFix | None:
    (_, hours, minutes, seconds, fraction, lat, lat_deg, lat_min, ns, lon, lon_deg, lon_min, ew,
     quality, satellites, hdop_text, altitude_text, separation_text, _) = groups
    position = _lat_lon(lat, lat_deg, lat_min, ns, lon, lon_deg, lon_min, ew)
    hdop = _optional(hdop_text, 0.0)
    altitude = _optional(altitude_text, -1e4, 1e5)
    separation = _optional(separation_text, -200.0, 200.0)
    if position is None or hdop is _BEYOND or altitude is _BEYOND or separation is _BEYOND:
        return None
    return PositionFix(t_s, position[0], position[1], _DIGITS[quality],
                       None if satellites is None else _DIGITS[satellites], hdop,
                       _utc_s(hours, minutes, seconds, fraction), altitude, separation)


def _rmc(groups: tuple, t_s: float) -> CourseSpeed | None:
    (_, hours, minutes, seconds, fraction, lat, lat_deg, lat_min, ns, lon, lon_deg, lon_min, ew,
     speed_text, course_text, variation, variation_ew, mode, _) = groups
    if mode is None:  # 11 fields: a mode letter in place of the variation's E/W (drivers.nmea._rmc_mode)
        mode = variation_ew if not variation and variation_ew in RMC_MODES else ""
    position = _lat_lon(lat, lat_deg, lat_min, ns, lon, lon_deg, lon_min, ew)
    speed_kn = _optional(speed_text, 0.0)
    course = _optional(course_text, 0.0, 360.0)
    if mode in RMC_NO_FIX_MODES or position is None or speed_kn is _BEYOND or course is _BEYOND:
        return None
    if course is not None and course > 180.0:  # hil.base.frames' (-180, 180] (exact, unlike fmod)
        course = course - 360.0
    return CourseSpeed(t_s, True, position[0], position[1],
                       None if speed_kn is None else speed_kn * KNOT_M_S, course,
                       _utc_s(hours, minutes, seconds, fraction))


def _gst(groups: tuple, t_s: float) -> PositionSigma | None:
    _, hours, minutes, seconds, fraction, sigma_lat_text, sigma_lon_text, sigma_alt_text, _ = groups
    sigma_lat, sigma_lon = float(sigma_lat_text), float(sigma_lon_text)
    sigma_alt = _optional(sigma_alt_text, 0.0)
    if not (sigma_lat >= 0.0 and sigma_lon >= 0.0) or sigma_alt is _BEYOND:
        return None
    return PositionSigma(t_s, sigma_lat, sigma_lon, _utc_s(hours, minutes, seconds, fraction),
                         sigma_alt)


def _hdt(groups: tuple, t_s: float) -> Heading | None:
    heading = float(groups[1])
    if not 0.0 <= heading <= 360.0:
        return None
    return Heading(t_s, heading - 360.0 if heading > 180.0 else heading, "")


def _ths(groups: tuple, t_s: float) -> Heading | None:
    _, heading_text, mode, _ = groups
    heading = float(heading_text)
    if not 0.0 <= heading <= 360.0:
        return None
    return Heading(t_s, heading - 360.0 if heading > 180.0 else heading, mode)


def _rot(groups: tuple, t_s: float) -> RateOfTurn | None:
    rate_deg_min = float(groups[1])
    if not -MAX_RATE_OF_TURN_DEG_MIN <= rate_deg_min <= MAX_RATE_OF_TURN_DEG_MIN:
        return None
    return RateOfTurn(t_s, rate_deg_min / 60.0)


_BY_MIDDLE_LETTER = {kind[1]: (_PATTERNS[kind], reader) for kind, reader in {
    "GGA": _gga, "RMC": _rmc, "GST": _gst, "HDT": _hdt, "THS": _ths, "ROT": _rot}.items()}
"""Pattern and reader by the type's middle letter, which tells the six apart (one character is
cheaper to look up than a slice of three; the pattern checks the type whole)."""
