"""Decoding by meaning (issue 9 part 1), one crafted line per rule: every field count NMEA 0183
2.x-4.x and real receivers produce, empty optional fields, either hex case, any talker, validity
from the sentence's own quality, status and mode fields; samples carry quality and mode."""
from __future__ import annotations

import pytest

from drivers.nmea import NmeaDecoder
from hil.base.fix_quality import DEFAULT_ACCEPTANCE
from hil.base.samples import CourseSpeed, Heading, PositionFix, PositionSigma, RateOfTurn
from hil.core.plausibility import not_usable
from tests.test_nmea import with_checksum


def decode(body: str):
    return NmeaDecoder().decode(with_checksum(body), 1.0)


POSITION = "5336.07407,N,01936.07407,E"


@pytest.mark.parametrize("body", [
    f"GPGGA,100000.50,{POSITION},2,,,,,,,",                          # 13 fields (Saab R4), all empty
    f"GPGGA,100000.50,{POSITION},2,09,0.9,100.3,M,29.0,M,1.0,0000",  # 14 (NMEA 2.x-4.x)
    f"GPGGA,100000.50,{POSITION},2,09,0.9,100.3,M,29.0,M,1.0,0000,1",  # 15 (BeiDou receivers)
    f"GPGGA,100000.50,{POSITION},2",                                 # only what a fix needs
    f"GPGGA,,{POSITION},2,09,0.9,,,,,,",                             # no time
])
def test_gga_field_counts_and_empty_optional_fields(body):
    fix = decode(body).sample
    assert isinstance(fix, PositionFix) and fix.quality == 2
    assert fix.lat_deg == pytest.approx(53.6012345) and fix.lon_deg == pytest.approx(19.6012345)


def test_gga_empty_satellites_hdop_become_none():
    fix = decode(f"GPGGA,100000.50,{POSITION},1,,,,,,,,").sample
    assert fix.num_satellites is None and fix.hdop is None and fix.utc_s == 36000.5


@pytest.mark.parametrize("body, sog, cog", [
    (f"GPRMC,100000,A,{POSITION},1.5,10.0,010616,3.1,W", 1.5, 10.0),       # 11: NMEA 2.0
    (f"GPRMC,100000,A,{POSITION},1.5,10.0,010616,,A", 1.5, 10.0),          # 11: mode for E/W (Saab)
    (f"GPRMC,100000,A,{POSITION},1.5,10.0,010616,,,D", 1.5, 10.0),         # 12: NMEA 2.3
    (f"GPRMC,100000,A,{POSITION},1.5,10.0,010616,,,D,V", 1.5, 10.0),       # 13: NMEA 4.10
    (f"GPRMC,100000,A,{POSITION},1.5,10.0,010616,,,D,V,X", 1.5, 10.0),     # 14: one more
    (f"GPRMC,100000,A,{POSITION},0.02,,010616,,,A", 0.02, None),           # slow: empty COG
    (f"GPRMC,100000,A,{POSITION},,,010616,,,A,V", None, None),             # empty SOG and COG
    (f"GPRMC,100000,A,{POSITION},1.5,350.0,,,", 1.5, -10.0),               # empty date
])
def test_rmc_field_counts_and_empty_speed_course(body, sog, cog):
    course = decode(body).sample
    assert isinstance(course, CourseSpeed)
    assert course.speed_over_ground_m_s == (None if sog is None else pytest.approx(sog * 1852 / 3600))
    assert course.course_over_ground_deg == (None if cog is None else pytest.approx(cog))


@pytest.mark.parametrize("body", [
    f"GPRMC,100000,V,{POSITION},1.5,10.0,010616,,,A",  # status V
    f"GPRMC,100000,A,{POSITION},1.5,10.0,010616,,,N",  # mode N
    f"GPRMC,100000,A,{POSITION},1.5,10.0,010616,,N",   # mode N where E/W would be (Saab form)
])
def test_rmc_status_v_or_mode_n_gives_no_course(body):
    assert decode(body).error == "no fix"


def test_either_hex_case_and_a_wrong_one_still_refused():
    line = with_checksum("HEHDT,274.07,T").rstrip(b"\r\n")
    star = line.index(b"*")
    for hexdigits in (line[star + 1:].upper(), line[star + 1:].lower()):
        assert NmeaDecoder().decode(line[:star + 1] + hexdigits, 0.0).error is None
    wrong = b"%02x" % (int(line[star + 1:], 16) ^ 0x01)
    assert NmeaDecoder().decode(line[:star + 1] + wrong, 0.0).error == "bad checksum"


@pytest.mark.parametrize("talker", ["GP", "GN", "GL", "GA", "GB", "BD", "GQ", "HE", "HC", "IN", "AP", "II"])
def test_any_talker(talker):
    assert isinstance(decode(f"{talker}GGA,100000,{POSITION},1").sample, PositionFix)
    assert isinstance(decode(f"{talker}THS,12.5,A").sample, Heading)
    assert isinstance(decode(f"{talker}ROT,12.5,A").sample, RateOfTurn)


@pytest.mark.parametrize("quality, usable", [
    (1, False), (2, True), (3, False), (4, True), (5, True),
    (6, False), (7, False), (8, False)])
def test_gga_quality_is_carried_and_graded(quality, usable):
    fix = decode(f"GPGGA,100000,{POSITION},{quality},09,0.9,,,,,,").sample
    assert fix.quality == quality
    assert (not_usable(fix, DEFAULT_ACCEPTANCE) is None) == usable
    if not usable:
        assert not_usable(fix, DEFAULT_ACCEPTANCE) == {
            1: "quality 1 (GPS)", 3: "quality 3 (PPS)", 6: "quality 6 (dead reckoning)",
            7: "quality 7 (manual input)", 8: "quality 8 (simulator)"}[quality]


def test_gga_quality_0_is_no_fix_even_with_a_position():
    assert decode(f"GPGGA,100000,{POSITION},0,09,0.9,,,,,,").error == "no fix"


@pytest.mark.parametrize("mode, usable", [("A", True), ("E", False), ("M", False), ("S", False)])
def test_ths_mode_is_carried_and_graded(mode, usable):
    heading = decode(f"HETHS,274.07,{mode}").sample
    assert heading.mode == mode and heading.heading_deg == pytest.approx(-85.93)
    assert (not_usable(heading, DEFAULT_ACCEPTANCE) is None) == usable


def test_ths_mode_v_and_rot_status_v_are_invalid():
    assert decode("HETHS,274.07,V").error == "invalid"
    assert decode("HEROT,12.0,V").error == "invalid"


def test_hdt_without_its_t_and_gst_without_altitude_sigma():
    assert decode("HEHDT,10.5").sample == Heading(t_s=1.0, heading_deg=10.5, mode="")
    assert decode("HEHDT,10.5,").sample.heading_deg == 10.5
    sigma = decode("GPGST,100000,,,,,0.5,0.6").sample
    assert sigma == PositionSigma(t_s=1.0, sigma_lat_m=0.5, sigma_lon_m=0.6, utc_s=36000.0)


def test_no_non_finite_number_leaves_the_decoder():
    for body in ("HEHDT,nan,T", "HETHS,inf,A", "HEROT,-inf,A", "GPGST,100000,,,,,nan,0.5",
                 f"GPGGA,100000,{POSITION},1,09,nan,,,,,,", f"GPRMC,100000,A,{POSITION},inf,,,,"):
        assert decode(body).error == "out of range", body
