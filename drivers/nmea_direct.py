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

Cost (timeit on this machine, 20 Dec 2026): a simulated GGA 7 µs, RMC 6 µs, GST 4 µs, HDT/THS/ROT
2.5 µs, against 31, 24, 14 and 7 µs by the general path.
"""
from __future__ import annotations

import math
import re
from functools import reduce
from operator import xor

from hil.base.fix_quality import RMC_MODES, RMC_NO_FIX_MODES
from hil.base.samples import CourseSpeed, Heading, PositionFix, PositionSigma, RateOfTurn, Sample

KNOT_M_S = 1852.0 / 3600.0
"""One international knot in m/s (exact by definition of the nautical mile)."""

MAX_RATE_OF_TURN_DEG_MIN = 3600.0
"""Largest believable |ROT| (60 °/s): a 1:24 model turns at a few °/s; beyond this it is noise."""

_BYTES_64, _BYTES_32, _BYTES_16, _BYTES_8, _BYTES_4, _BYTES_2, _BYTE = (
    (1 << (8 << k)) - 1 for k in range(6, -1, -1))  # masks of the low 64, 32 ... 1 bytes


def nmea_checksum(body: bytes) -> int:
    """XOR of every byte between the start character and '*' (NMEA 0183 checksum).

    A body of 33 to 128 bytes (a DGPS sentence) is read as one integer and folded in halves, the
    high 64 bytes onto the low 64 and so on down to one byte (the stages above the body's length
    skipped): a few shifts and XORs instead of one XOR per byte, 10 500 against 18 500
    instructions for a GGA (callgrind). A shorter body (a gyro's) or a longer one, byte by byte."""
    length = len(body)
    if not 32 < length <= 128:
        return reduce(xor, body, 0)
    value = int.from_bytes(body, "little")
    if length > 64:
        value = (value >> 512) ^ (value & _BYTES_64)
    if length > 32:
        value = (value >> 256) ^ (value & _BYTES_32)
    if length > 16:
        value = (value >> 128) ^ (value & _BYTES_16)
    if length > 8:
        value = (value >> 64) ^ (value & _BYTES_8)
    value = (value >> 32) ^ (value & _BYTES_4)
    value = (value >> 16) ^ (value & _BYTES_2)
    return (value >> 8) ^ (value & _BYTE)


_TALKER = r"\$(?P<header>(?!P)[A-Z0-9]{2}"  # '$', a talker (not proprietary $P...), the type
_TIME = r"(?:(?P<hh>[01][0-9]|2[0-3])(?P<mi>[0-5][0-9])(?P<ss>[0-5][0-9])(?:\.(?P<fr>[0-9]{1,6}))?)?"
_NUMBER = r"-?[0-9]{1,9}(?:\.[0-9]{1,9})?"   # what float() reads; never beyond a double's range
_OTHER = r"[\x20-\x29\x2b\x2d-\x7e]*"        # a field not read: printable, no ',' and no '*'
_END = rf"(?:,{_OTHER})*\*(?P<checksum>[0-9A-Fa-f]{{2}})"


def _position(lat: str, lon: str) -> str:
    """(d)ddmm.mm latitude and longitude fields with their hemispheres, in named groups."""
    return (rf"(?P<{lat}>(?P<{lat}_deg>[0-9]{{2,4}})(?P<{lat}_min>[0-9]{{2}}\.[0-9]{{1,10}})),(?P<ns>[NS]),"
            rf"(?P<{lon}>(?P<{lon}_deg>[0-9]{{2,4}})(?P<{lon}_min>[0-9]{{2}}\.[0-9]{{1,10}})),(?P<ew>[EW])")


_PATTERNS = {kind: re.compile(pattern) for kind, pattern in {
    "GGA": rf"{_TALKER}GGA),{_TIME},{_position('lat', 'lon')},(?P<quality>[1-8]),"
           rf"(?P<satellites>[0-9]{{1,3}})?,(?P<hdop>{_NUMBER})?,(?P<alt>{_NUMBER})?,{_OTHER},"
           rf"(?P<sep>{_NUMBER})?{_END}",
    "RMC": rf"{_TALKER}RMC),{_TIME},A,{_position('lat', 'lon')},(?P<sog>{_NUMBER})?,"
           rf"(?P<cog>{_NUMBER})?,{_OTHER},(?P<mv>{_OTHER}),(?P<mv_ew>{_OTHER})"
           rf"(?:,(?P<mode>{_OTHER})(?:,{_OTHER})*)?\*(?P<checksum>[0-9A-Fa-f]{{2}})",
    "GST": rf"{_TALKER}GST),{_TIME},{_OTHER},{_OTHER},{_OTHER},{_OTHER},(?P<sigma_lat>{_NUMBER}),"
           rf"(?P<sigma_lon>{_NUMBER}),(?P<sigma_alt>{_NUMBER})?{_END}",
    "HDT": rf"{_TALKER}HDT),(?P<heading>{_NUMBER}),T{_END}",
    "THS": rf"{_TALKER}THS),(?P<heading>{_NUMBER}),(?P<mode>[AEMS]){_END}",
    "ROT": rf"{_TALKER}ROT),(?P<rate>{_NUMBER}),A{_END}",
}.items()}

_BEYOND = object()
"""What _optional gives for a number outside its range (None is an empty field)."""


def read_direct(text: str, data: bytes, t_s: float) -> Sample | None:
    """The sample of one line (its text and bytes, CR LF stripped, at most 128 bytes) received at
    t_s (s), when it is a sentence of a form read here that the general path accepts; else None."""
    pattern = _PATTERNS.get(text[3:6])
    if pattern is None:
        return None
    match = pattern.fullmatch(text)
    if match is None or int(match["checksum"], 16) != nmea_checksum(data[1:-3]):
        return None
    return _READERS[text[3:6]](match, t_s)


def _utc_s(match: re.Match) -> float | None:
    """Seconds since midnight UTC, as drivers.nmea._utc_s forms them from pynmeagps's time."""
    hours = match["hh"]
    if hours is None:
        return None
    fraction = match["fr"]
    micro = int(fraction.ljust(6, "0")) if fraction else 0
    return int(hours) * 3600.0 + int(match["mi"]) * 60.0 + int(match["ss"]) + micro * 1e-6


def _degrees(match: re.Match, name: str) -> float | None:
    """pynmeagps's dmm2ddd of a (d)ddmm.mm field, None when its minutes are 60 or more (the
    general path refuses those)."""
    if not float(match[name]) % 100.0 < 60.0:
        return None
    return round(abs(float(match[name + "_deg"])) + float(match[name + "_min"]) / 60, 10)


def _lat_lon(match: re.Match) -> tuple[float, float] | None:
    """Latitude and longitude (deg, signed by N/S and E/W) within ±90° and ±180°, else None."""
    lat, lon = _degrees(match, "lat"), _degrees(match, "lon")
    if lat is None or lon is None or not (lat <= 90.0 and lon <= 180.0):
        return None
    return (-lat if match["ns"] == "S" else lat), (-lon if match["ew"] == "W" else lon)


def _optional(text: str | None, low: float, high: float = math.inf) -> float | None | object:
    """An optional number: None when empty, the float when within [low, high], _BEYOND else."""
    if text is None:
        return None
    value = float(text)
    return value if low <= value <= high else _BEYOND


def _gga(match: re.Match, t_s: float) -> PositionFix | None:
    position = _lat_lon(match)
    hdop = _optional(match["hdop"], 0.0)
    altitude = _optional(match["alt"], -1e4, 1e5)
    separation = _optional(match["sep"], -200.0, 200.0)
    if position is None or _BEYOND in (hdop, altitude, separation):
        return None
    satellites = match["satellites"]
    return PositionFix(t_s, position[0], position[1], int(match["quality"]),
                       None if satellites is None else int(satellites), hdop, _utc_s(match),
                       altitude, separation)


def _rmc(match: re.Match, t_s: float) -> CourseSpeed | None:
    mode = match["mode"]
    if mode is None:  # 11 fields: a mode letter in place of the variation's E/W (drivers.nmea._rmc_mode)
        mode = match["mv_ew"] if not match["mv"] and match["mv_ew"] in RMC_MODES else ""
    position = _lat_lon(match)
    speed_kn = _optional(match["sog"], 0.0)
    course = _optional(match["cog"], 0.0, 360.0)
    if mode in RMC_NO_FIX_MODES or position is None or _BEYOND in (speed_kn, course):
        return None
    return CourseSpeed(t_s, True, position[0], position[1],
                       None if speed_kn is None else speed_kn * KNOT_M_S,
                       None if course is None else _frames_deg(course), _utc_s(match))


def _gst(match: re.Match, t_s: float) -> PositionSigma | None:
    sigma_lat, sigma_lon = float(match["sigma_lat"]), float(match["sigma_lon"])
    sigma_alt = _optional(match["sigma_alt"], 0.0)
    if not (sigma_lat >= 0.0 and sigma_lon >= 0.0) or sigma_alt is _BEYOND:
        return None
    return PositionSigma(t_s, sigma_lat, sigma_lon, _utc_s(match), sigma_alt)


def _hdt(match: re.Match, t_s: float) -> Heading | None:
    heading = float(match["heading"])
    if not 0.0 <= heading <= 360.0:
        return None
    return Heading(t_s, _frames_deg(heading), "")


def _ths(match: re.Match, t_s: float) -> Heading | None:
    heading = float(match["heading"])
    if not 0.0 <= heading <= 360.0:
        return None
    return Heading(t_s, _frames_deg(heading), match["mode"])


def _rot(match: re.Match, t_s: float) -> RateOfTurn | None:
    rate_deg_min = float(match["rate"])
    if not -MAX_RATE_OF_TURN_DEG_MIN <= rate_deg_min <= MAX_RATE_OF_TURN_DEG_MIN:
        return None
    return RateOfTurn(t_s, rate_deg_min / 60.0)


def _frames_deg(nmea_deg: float) -> float:
    """An NMEA angle in [0, 360] as hil.base.frames wants it, (-180, 180] (exact, unlike fmod)."""
    return nmea_deg - 360.0 if nmea_deg > 180.0 else nmea_deg


_READERS = {"GGA": _gga, "RMC": _rmc, "GST": _gst, "HDT": _hdt, "THS": _ths, "ROT": _rot}
