"""sim.nmea_text: each fast form of a field or sentence against the plain form it replaced.

Instructions per call (callgrind, CPython 3.11) that made the forms worth it: the UTC fields of a
fix 10 000 against 42 000 through datetimes; an angle field 2 900 against 6 400 with round(); a
heading sample (THS) 11 100 against 20 400 (its checksum from the heading's bytes and the
constant parts'); a whole DGPS fix 82 000 against 148 000.
"""
from __future__ import annotations

import math
import random
from datetime import UTC, datetime, timedelta, timezone
from functools import reduce
from operator import xor

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim.nmea_text import UtcClock, angle_field, nmea_date, sealed


def plain_angle_field(angle_deg: float) -> str:
    """The form angle_field replaced: rounded to two decimals, wrapped again, formatted."""
    return f"{round(angle_deg % 360.0, 2) % 360.0:.2f}"


def plain_utc_fields(epoch_utc: datetime, t_s: float) -> tuple[str, str]:
    """The form UtcClock replaced: datetimes, rounded to the centisecond."""
    epoch = epoch_utc.replace(tzinfo=UTC) if epoch_utc.tzinfo is None else epoch_utc.astimezone(UTC)
    rounded = epoch + timedelta(seconds=t_s) + timedelta(microseconds=5000)
    rounded = rounded.replace(microsecond=rounded.microsecond // 10000 * 10000)
    return (f"{rounded.hour:02d}{rounded.minute:02d}{rounded.second:02d}."
            f"{rounded.microsecond // 10000:02d}", rounded.strftime("%d%m%y"))


def test_sealed_frames_a_body_as_nmea_does():
    assert sealed(b"HEHDT,123.45,T") == b"$HEHDT,123.45,T*%02X\r\n" % reduce(xor, b"HEHDT,123.45,T")


EDGE_ANGLES = [0.0, -0.0, 1e-300, -1e-300, -1e-20, 359.995, 359.99499999999995, 359.9949999, 359.999,
               360.0, 360.004, 360.005, -0.004, -0.005, -0.0051, 0.005, 0.015, 0.025, 2.675, 719.995,
               -359.995, 123.445, 123.455, 1e6 + 0.125, -1e6 - 0.375, 180.0, -180.0, 89.995]


@pytest.mark.parametrize("angle_deg", EDGE_ANGLES)
def test_angle_field_at_the_edges(angle_deg):
    assert angle_field(angle_deg) == plain_angle_field(angle_deg)


@given(st.floats(-1e7, 1e7))
def test_angle_field_is_the_rounded_form(angle_deg):
    assert angle_field(angle_deg) == plain_angle_field(angle_deg)


def test_angle_field_on_every_hundredth_and_its_neighbours():
    for hundredths in range(-1000, 37000):
        centre = hundredths / 100.0 + 0.005  # a tie in decimal, not in binary: both neighbours
        for angle_deg in (centre, math.nextafter(centre, math.inf), math.nextafter(centre, -math.inf)):
            assert angle_field(angle_deg) == plain_angle_field(angle_deg)


EPOCHS = [datetime(2016, 6, 1, 10, 0, 0, tzinfo=UTC), datetime(2016, 12, 31, 23, 59, 41, 996_500, tzinfo=UTC),
          datetime(2020, 2, 28, 23, 59, 59, 999_999), datetime(2016, 6, 1, 0, 30, 0, 5_000,
                                                               tzinfo=timezone(timedelta(hours=2))),
          datetime(1999, 12, 31, 23, 59, 59, 994_999, tzinfo=timezone(timedelta(hours=-5, minutes=-30)))]


@pytest.mark.parametrize("epoch", EPOCHS)
def test_utc_fields_are_the_datetime_forms(epoch):
    clock, chooser = UtcClock(epoch), random.Random(7)
    times = [k / 2.0 for k in range(200)] + [k / 7.3 for k in range(300)] + [k * 0.005 for k in range(400)]
    times += [chooser.uniform(0.0, 3 * 86400.0) for _ in range(2000)]
    times += [k + 0.0000005 for k in range(50)] + [k * 0.0000015 for k in range(50)]  # near half-µs
    for t_s in times + sorted(times) + times[::-1]:  # in and out of order: the kept fields follow
        assert clock.fields(t_s) == plain_utc_fields(epoch, t_s), t_s


@given(st.floats(0.0, 10 * 86400.0))
def test_utc_fields_anywhere_in_ten_days(t_s):
    assert UtcClock(EPOCHS[1]).fields(t_s) == plain_utc_fields(EPOCHS[1], t_s)


def test_nmea_date_is_strftimes():
    day = datetime(2009, 3, 7)
    assert nmea_date(day) == day.strftime("%d%m%y") == "070309"
