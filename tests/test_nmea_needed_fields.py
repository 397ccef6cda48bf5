"""Decode by meaning, again (issue 22 part 8): a field the sample does not need never refuses the
sentence, and a sentence cut short is counted by what it lacks ("field count", never "parse
error"). Real lines of the corpus (tests/data/nmea-corpus/), changed in one field or cut, with a
correct checksum, through the real decoder."""
from __future__ import annotations

from functools import reduce
from operator import xor
from pathlib import Path

import pytest

from drivers.nmea import NmeaDecoder
from hil.base.samples import CourseSpeed, PositionFix, PositionSigma

CORPUS = Path(__file__).resolve().parent / "data" / "nmea-corpus"


def corpus_line(capture: str, prefix: str, containing: bytes = b"") -> bytes:
    """The first line of a capture that starts with prefix and contains containing."""
    for line in (CORPUS / capture).read_bytes().splitlines():
        if line.startswith(prefix.encode()) and containing in line:
            return line
    raise AssertionError(f"no {prefix} line in {capture}")


def body_fields(line: bytes) -> list[str]:
    """The fields of a sentence between $ and *, header first."""
    return line[1:line.index(b"*")].decode("ascii").split(",")


def sentence(fields: list[str]) -> bytes:
    """$ + the fields + a correct checksum."""
    body = ",".join(fields).encode("ascii")
    return b"$%s*%02X\r\n" % (body, reduce(xor, body, 0))


def changed(line: bytes, index: int, text: str) -> bytes:
    """The line with payload field index (0-based, after the header) replaced by text."""
    fields = body_fields(line)
    fields[1 + index] = text
    return sentence(fields)


def decode(line: bytes):
    decoder = NmeaDecoder()
    return decoder.decode(line, 1.0), decoder


# a receiver's RMC (Saab R4, NMEA 2.3 with the mode in place of E/W) and an NMEA 4.10 one (u-blox)
RMC_LINES = [corpus_line("saab-r4.nmea", "$GPRMC", b",A,"),
             corpus_line("neo-m8n.nmea", "$GNRMC", b",A,")]


@pytest.mark.parametrize("line", RMC_LINES, ids=["saab-r4", "neo-m8n"])
@pytest.mark.parametrize("index, text", [
    (8, "310216"),      # 31 February: not on the calendar
    (8, "0106"),        # too short
    (8, "01XX11"),      # not digits
    (9, "3.X"),         # magnetic variation that is not a number
    (9, "nan"),
])
def test_an_rmc_with_a_malformed_date_or_variation_still_gives_course_speed_and_position(
        line, index, text):
    original, _ = decode(line)
    assert isinstance(original.sample, CourseSpeed), original
    if len(body_fields(line)) - 1 <= index:
        pytest.skip("this receiver's RMC has no such field")
    damaged, decoder = decode(changed(line, index, text))
    assert damaged.error is None and decoder.counts == {"accepted": 1}
    assert damaged.sample == original.sample  # course, speed, position and time, all of them


def test_an_rmc_cut_after_its_speed_is_a_field_count():
    line = RMC_LINES[0]
    fields = body_fields(line)  # header, time, status, lat, N/S, lon, E/W, SOG, COG, ...
    for keep in (7, 6, 4):  # cut after SOG, after E/W (no SOG or COG), inside the position
        decoded, decoder = decode(sentence(fields[:1 + keep]))
        assert decoded.error == "field count", (keep, decoded)
        assert decoder.counts == {"field count": 1}
    whole, _ = decode(sentence(fields[:1 + 8]))  # cut after COG: all it needs
    assert isinstance(whole.sample, CourseSpeed)
    assert whole.sample.course_over_ground_deg == decode(line)[0].sample.course_over_ground_deg


def test_a_gga_with_malformed_units_and_correction_age_still_gives_its_fix():
    line = corpus_line("skytraq-PX1172RH_DS.nmea", "$GPGGA")
    original, _ = decode(line)
    assert isinstance(original.sample, PositionFix)
    for index, text in ((11, "1.X"), (12, "00A0"), (9, "X"), (11, "inf")):
        damaged, decoder = decode(changed(line, index, text))
        assert damaged.sample == original.sample and decoder.counts == {"accepted": 1}, (index, text)
    # a field it needs is still refused
    assert decode(changed(line, 6, "1X"))[0].error == "bad field"     # satellites
    assert decode(changed(line, 1, "44X4.12"))[0].error == "bad field"  # latitude


def test_a_gst_with_a_malformed_ellipse_still_gives_its_sigmas():
    line = corpus_line("ublox-zed-f9p-nmea.nmea", "$GNGST")
    original, _ = decode(line)
    assert isinstance(original.sample, PositionSigma)
    for index in (1, 2, 3, 4):
        damaged, _ = decode(changed(line, index, "x.y"))
        assert damaged.sample == original.sample, index
    assert decode(changed(line, 5, "x.y"))[0].error == "bad field"  # σlat is the sample


def test_no_cut_of_a_real_sentence_is_a_parse_error():
    """Every prefix (by field) of every decoded corpus sentence: never "parse error"."""
    for capture in sorted(CORPUS.glob("*.nmea")):
        for line in capture.read_bytes().splitlines():
            if not line.startswith(b"$") or b"*" not in line:
                continue
            fields = body_fields(line)
            if fields[0][2:] not in ("GGA", "RMC", "GST", "HDT", "THS", "ROT"):
                continue
            for keep in range(1, len(fields)):
                decoded, _ = decode(sentence(fields[:keep]))
                assert decoded.error != "parse error", (capture.name, fields[:keep])
