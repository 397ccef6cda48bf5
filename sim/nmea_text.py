"""The NMEA 0183 text of the simulated receivers: fields, checksum and sentence, formatted directly.

Usage::

    body = f"GPGST,{clock.fields(t_s)[0]},...".encode("ascii")
    sentence = sealed(body)          # b"$GPGST,...*HH\\r\\n"

The bytes are those pynmeagps's ``NMEAMessage(...).serialize()`` gives for the same fields
(tests/test_sensors.py compares them). The simulators send about two sentences every 0.1 s tick of a
lockstep run, so each step here is written for the instructions it costs (callgrind counts in
tests/test_nmea_text.py's docstring): a sentence is one f-string from the sensor's constant parts,
its checksum ``drivers.nmea.nmea_checksum`` (the decoder's), its tail looked up; the UTC time is
integer arithmetic on the microseconds datetime would add, not a datetime per fix.
"""
from __future__ import annotations

import math
from datetime import UTC, date, datetime, timedelta

from drivers.nmea import nmea_checksum

TAILS = tuple(b"*%02X\r\n" % checksum for checksum in range(256))
"""b"*HH\\r\\n" of every checksum: a lookup instead of a format per sentence."""

_CENTISECONDS = tuple(f".{centiseconds:02d}" for centiseconds in range(100))


def sealed(body: bytes) -> bytes:
    """$body*HH CR LF, HH the checksum of body in upper-case hex."""
    return b"$" + body + TAILS[nmea_checksum(body)]


def nmea_sentence(talker: str, sentence_type: str, fields: list[str]) -> bytes:
    """$TTSSS,f1,...,fn*HH CR LF with the checksum in upper-case hex (the XOR of the bytes between
    $ and *), as pynmeagps serializes a message of these payload fields."""
    return sealed(",".join([talker + sentence_type, *fields]).encode("ascii"))


def angle_field(angle_deg: float) -> str:
    """An angle as NMEA sends it: [0, 360) with two decimals (never "360.00").

    The same text as formatting round(angle_deg % 360, 2) % 360 with two decimals: a float that
    rounds to d at two decimals formats as d, so only 360.00 (the rounding up of [359.995, 360))
    needs the wrap (tests/test_nmea_text.py checks the two forms agree)."""
    text = f"{angle_deg % 360.0:.2f}"
    return "0.00" if text == "360.00" else text


def on_dmm_grid(angle_deg: float) -> float:
    """Round to the 0.00001' grid of NMEA ddmm.mmmmm before it is formatted.

    The field is divmod(deg · 60, 60) with 5 decimals (as pynmeagps formats it); a value within
    0.5e-5' below a whole degree would print as "..60.00000" minutes. On the grid, no value lies
    in that gap.
    """
    return math.copysign(round(abs(angle_deg) * 6.0e6) / 6.0e6, angle_deg)


def dmm(angle_deg: float, degree_digits: int) -> str:
    """|angle| as (d)ddmm.mmmmm, formatted as pynmeagps's ddd2dmm does (same float operations)."""
    degrees, minutes = divmod(abs(angle_deg) * 60, 60)
    return f"{int(degrees * 100) + minutes:.5f}".zfill(degree_digits + 8)


def position_text(lat_deg: float, lon_deg: float) -> str:
    """Latitude, N/S, longitude, E/W: the four comma-separated fields of GGA and RMC."""
    return (f"{dmm(lat_deg, 2)},{'S' if lat_deg < 0 else 'N'},"
            f"{dmm(lon_deg, 3)},{'W' if lon_deg < 0 else 'E'}")


def _utc(epoch_utc: datetime) -> datetime:
    """The epoch as an aware UTC datetime (a naive one is taken to be UTC already)."""
    if epoch_utc.tzinfo is None:
        return epoch_utc.replace(tzinfo=UTC)
    return epoch_utc.astimezone(UTC)


class UtcClock:
    """The UTC time and date fields of instants given in seconds after an epoch.

    ``fields(t_s)`` is hhmmss.ss of epoch + t_s rounded to the centisecond and ddmmyy of that
    rounded instant: what ``(epoch + timedelta(seconds=t_s) + 5 ms)`` with its microseconds cut to
    whole centiseconds would give, by the same integer microseconds (timedelta's rounding of t_s
    kept), without building the datetimes (they cost four times the rest; the date and the
    hhmmss of the last second are kept, a receiver at 1–20 Hz asks for the same ones again).
    """

    def __init__(self, epoch_utc: datetime) -> None:
        epoch = _utc(epoch_utc)
        self._epoch_date = epoch.date()
        self._epoch_us_of_day = ((epoch.hour * 60 + epoch.minute) * 60 + epoch.second) * 1_000_000 \
            + epoch.microsecond
        self._day: int | None = None
        self._date_field = ""
        self._second_of_day: int | None = None
        self._hhmmss = ""

    def fields(self, t_s: float) -> tuple[str, str]:
        """(hhmmss.ss, ddmmyy) of epoch + t_s (s), rounded to the centisecond."""
        offset = timedelta(seconds=t_s)
        centiseconds = (self._epoch_us_of_day + (offset.days * 86_400 + offset.seconds) * 1_000_000
                        + offset.microseconds + 5_000) // 10_000
        day, centiseconds = divmod(centiseconds, 8_640_000)
        second_of_day, centiseconds = divmod(centiseconds, 100)
        if second_of_day != self._second_of_day:
            minutes, seconds = divmod(second_of_day, 60)
            self._hhmmss = "%02d%02d%02d" % (minutes // 60, minutes % 60, seconds)  # noqa: UP031 (half an f-string's cost)
            self._second_of_day = second_of_day
        if day != self._day:
            self._date_field = nmea_date(self._epoch_date + timedelta(days=day))
            self._day = day
        return self._hhmmss + _CENTISECONDS[centiseconds], self._date_field


def nmea_date(day: date) -> str:
    """ddmmyy (as strftime's %d%m%y)."""
    return f"{day.day:02d}{day.month:02d}{day.year % 100:02d}"
