"""NMEA decoder and line splitter: real sentences in, samples out; anything else rejected, never raised."""
from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.lines import MAX_SENTENCE_BYTES, LineSplitter
from drivers.nmea import REASONS, Decoded, NmeaDecoder
from hil.base.samples import CourseSpeed, Heading, PositionFix, PositionSigma, RateOfTurn

KNOT_M_S = 1852.0 / 3600.0

# Well-known receiver output, checksums as published with them (not computed here):
# the NMEA reference examples for GGA/RMC (NMEA 2.0 RMC: 11 fields), a SiRF-style pair with
# 3-decimal time and NMEA 2.3 RMC (12 fields), and a Trimble GST.
GGA_REFERENCE = b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n"
RMC_REFERENCE = b"$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A\r\n"
GGA_WEST = b"$GPGGA,092750.000,5321.6802,N,00630.3372,W,1,8,1.03,61.7,M,55.2,M,,*76\r\n"
RMC_WEST = b"$GPRMC,092750.000,A,5321.6802,N,00630.3372,W,0.02,31.66,280511,,,A*43\r\n"
GST_TRIMBLE = b"$GPGST,172814.0,0.006,0.023,0.020,273.6,0.023,0.020,0.031*6A\r\n"


def with_checksum(body: str) -> bytes:
    """'$' + body + '*hh' CR LF, the checksum an XOR of the body's bytes (computed by hand here)."""
    xor = 0
    for char in body.encode("ascii"):
        xor ^= char
    return f"${body}*{xor:02X}\r\n".encode("ascii")


# Sentences as our simulator writes them (NMEA 4.10 RMC: 13 fields), re-checksummed by hand here
GGA_LAKE = with_checksum("GPGGA,100000.50,5336.07407,N,01936.07407,E,2,09,0.9,100.3,M,29.0,M,1.0,0000")
RMC_LAKE = with_checksum("GPRMC,100000.50,A,5336.07407,N,01936.07407,E,1.555,350.00,010616,,,D,")
GST_LAKE = with_checksum("GPGST,100000.50,1.000,0.500,0.500,0.0,0.500,0.500,1.000")
HDT_LAKE = with_checksum("HEHDT,274.07,T")
THS_LAKE = with_checksum("HETHS,274.07,A")
ROT_LAKE = with_checksum("HEROT,-12.60,A")
VALID = [GGA_REFERENCE, RMC_REFERENCE, GGA_WEST, RMC_WEST, GST_TRIMBLE,
         GGA_LAKE, RMC_LAKE, GST_LAKE, HDT_LAKE, THS_LAKE, ROT_LAKE]


def decode(line, decoder: NmeaDecoder | None = None) -> Decoded:
    return (decoder or NmeaDecoder()).decode(line, 12.5)


def assert_rejected(line, reason: str | None = None) -> Decoded:
    decoded = decode(line)
    assert decoded.sample is None and decoded.error in REASONS, (line, decoded)
    if reason is not None:
        assert decoded.error == reason, (line, decoded.error)
    return decoded


# --- valid sentences --------------------------------------------------------------------------

def test_reference_gga_and_rmc():
    fix = decode(GGA_REFERENCE).sample
    assert fix == PositionFix(t_s=12.5, lat_deg=pytest.approx(48 + 7.038 / 60),
                              lon_deg=pytest.approx(11 + 31.0 / 60), quality=1, num_satellites=8,
                              hdop=0.9, utc_s=12 * 3600 + 35 * 60 + 19.0,
                              altitude_msl_m=545.4, geoid_separation_m=46.9)
    course = decode(RMC_REFERENCE).sample
    assert isinstance(course, CourseSpeed) and course.valid
    assert course.speed_over_ground_m_s == pytest.approx(22.4 * 1852 / 3600)
    assert course.course_over_ground_deg == pytest.approx(84.4)
    assert (course.lat_deg, course.lon_deg) == pytest.approx((fix.lat_deg, fix.lon_deg))


def test_west_longitude_is_negative_and_fraction_of_second_kept():
    fix = decode(GGA_WEST).sample
    assert fix.lon_deg == pytest.approx(-(6 + 30.3372 / 60)) and fix.lat_deg > 0
    assert fix.utc_s == 9 * 3600 + 27 * 60 + 50.0
    assert decode(RMC_WEST).sample.lon_deg == pytest.approx(fix.lon_deg)
    assert decode(with_checksum("GPGGA,000001.25,3400.00000,S,05800.00000,W,1,5,1.2,3.0,M,,M,,")
                  ).sample.lat_deg == pytest.approx(-34.0)


def test_gst_heading_and_rate_of_turn():
    sigma = decode(GST_TRIMBLE).sample
    assert sigma == PositionSigma(t_s=12.5, sigma_lat_m=0.023, sigma_lon_m=0.020,
                                  utc_s=17 * 3600 + 28 * 60 + 14.0, sigma_alt_m=0.031)
    # 274.07° in NMEA's [0, 360) is -85.93° in hil.base.frames' (-180, 180]
    assert decode(HDT_LAKE).sample == Heading(t_s=12.5, heading_deg=pytest.approx(-85.93), mode="")
    assert decode(THS_LAKE).sample == Heading(t_s=12.5, heading_deg=pytest.approx(-85.93), mode="A")
    assert decode(ROT_LAKE).sample == RateOfTurn(t_s=12.5, rate_of_turn_deg_s=pytest.approx(-0.21))
    assert decode(with_checksum("HEHDT,180.00,T")).sample.heading_deg == 180.0
    assert decode(with_checksum("HEHDT,360.0,T")).sample.heading_deg == 0.0
    assert decode(with_checksum("HETHS,12.5,E")).sample.mode == "E"  # estimated: passed through


def test_our_own_sentence_forms():
    fix = decode(GGA_LAKE).sample
    assert (fix.lat_deg, fix.lon_deg, fix.quality, fix.num_satellites) == \
        pytest.approx((53.6012345, 19.6012345, 2, 9))
    course = decode(RMC_LAKE).sample
    assert course.speed_over_ground_m_s == pytest.approx(1.555 * KNOT_M_S)
    assert course.course_over_ground_deg == pytest.approx(-10.0)
    assert decode(GST_LAKE).sample.sigma_lon_m == 0.5
    assert decode(GST_LAKE).sample.sigma_alt_m == 1.0
    assert decode(GST_TRIMBLE).sample.sigma_alt_m == pytest.approx(0.031)


def test_gga_without_altitude_leaves_it_unknown():
    line = with_checksum("GPGGA,100000.00,5336.0000,N,01933.0000,E,2,09,0.8,,M,,M,1.0,0001")
    fix = decode(line).sample
    assert fix.altitude_msl_m is None and fix.geoid_separation_m is None


def test_any_talker_and_line_endings():
    for talker in ("GP", "GN", "GL", "HE", "HC", "IN", "II"):
        assert decode(with_checksum(f"{talker}HDT,10.0,T")).error is None
        assert decode(with_checksum(f"{talker}GGA,100000,5336.0,N,01936.0,E,1,4,2.0,,,,,,")).error is None
    bare = GGA_REFERENCE.rstrip(b"\r\n")
    for line in (bare, bare + b"\n", bare + b"\r\n", bytearray(bare), memoryview(bare)):
        assert decode(line).error is None
    decoded = decode(GGA_REFERENCE)
    assert decoded.raw == bare.decode() and decoded.talker_sentence == "GPGGA"


def test_counts_accepted_and_each_reason():
    decoder = NmeaDecoder()
    for line in VALID:
        decode(line, decoder)
    decode(b"garbage", decoder)
    decode(with_checksum("GPGGA,100000,,,,,0,00,99.99,,,,,,"), decoder)
    decode(with_checksum("GPGSV,1,1,01,05,40,083,46"), decoder)
    decode(with_checksum("GPGSV,1,1,01,05,40,083,46"), decoder)
    assert decoder.counts == {"accepted": len(VALID), "no start": 1, "no fix": 1, "unsupported": 2}
    assert decoder.rejected == 4


# --- validity ---------------------------------------------------------------------------------

@pytest.mark.parametrize("body, reason", [
    ("GPGGA,100000.50,,,,,0,00,99.99,,,,,,", "no fix"),  # receiver without a fix
    ("GPGGA,100000.50,5336.0,N,01936.0,E,0,09,0.9,100.0,M,29.0,M,,", "no fix"),  # q 0, old position
    ("GPRMC,100000.50,V,,,,,,,010616,,,N,", "no fix"),
    ("GPRMC,100000.50,V,5336.0,N,01936.0,E,0.0,0.0,010616,,", "no fix"),  # V with a stale position
    ("GPRMC,100000.50,A,5336.0,N,01936.0,E,0.0,0.0,010616,,,N,", "no fix"),  # mode N overrides A
    ("HETHS,,V", "invalid"),
    ("HETHS,123.4,V", "invalid"),
    ("HEROT,,V", "invalid"),
    ("HEROT,12.0,V", "invalid"),
])
def test_validity_flags_are_honoured(body, reason):
    assert_rejected(with_checksum(body), reason)


# --- corruption suite -------------------------------------------------------------------------

def test_missing_checksum_is_rejected():
    for line in VALID:
        assert_rejected(line.rstrip(b"\r\n")[:-3] + b"\r\n", "no checksum")  # '*hh' removed
        assert_rejected(line.rstrip(b"\r\n")[:-2] + b"\r\n", "bad checksum")  # '*' alone


def test_every_wrong_checksum_is_rejected():
    for line in VALID:
        body = line.rstrip(b"\r\n")[:-3]
        right = int(line.rstrip(b"\r\n")[-2:], 16)
        for value in range(256):
            if value != right:
                assert_rejected(body + b"*%02X" % value, "bad checksum")
        # the XOR, not the case of its hex digits, protects the sentence: Magellan writes "*6a"
        assert decode(body + b"*" + line.rstrip(b"\r\n")[-2:].lower()).error is None


def test_every_truncation_is_rejected():
    for line in VALID:
        bare = line.rstrip(b"\r\n")
        for cut in range(len(bare)):
            assert_rejected(bare[:cut])


def test_every_single_bit_flip_is_rejected():
    """Except the one flip that changes nothing: the case of a hex letter of the checksum."""
    n_flips = n_case_flips = 0
    for line in VALID:
        star = line.index(b"*")
        for position in range(len(line)):
            for bit in range(8):
                flipped = bytearray(line)
                flipped[position] ^= 1 << bit
                if (position in (star + 1, star + 2) and bit == 5
                        and chr(line[position]) in "ABCDEF"):
                    assert decode(bytes(flipped)).sample == decode(line).sample
                    n_case_flips += 1
                else:
                    assert_rejected(bytes(flipped))
                n_flips += 1
    assert n_flips == 8 * sum(len(line) for line in VALID) and n_case_flips > 0


def test_random_bytes_never_raise_and_are_rejected():
    rng = np.random.default_rng(20160601)
    decoder = NmeaDecoder()
    for _ in range(10_000):
        line = rng.integers(0, 256, size=int(rng.integers(0, 140)), dtype=np.uint8).tobytes()
        decoded = decoder.decode(line, 0.0)
        assert decoded.sample is None and decoded.error in REASONS
    assert decoder.counts["accepted"] == 0 and decoder.rejected == 10_000


def test_random_payloads_behind_a_valid_header_and_checksum_never_raise():
    """Reach past framing and checksum into syntax, pynmeagps and the range checks."""
    rng = np.random.default_rng(7)
    alphabet = np.frombuffer(b"0123456789.,-+ NSEWAVTDM*$eE_naif", dtype=np.uint8)
    decoder = NmeaDecoder()
    for _ in range(10_000):
        header = ("GPGGA", "GPRMC", "GPGST", "HEHDT", "HETHS", "HEROT")[int(rng.integers(0, 6))]
        payload = rng.choice(alphabet, size=int(rng.integers(0, 70))).tobytes().decode()
        decoded = decoder.decode(with_checksum(header + "," + payload), 0.0)
        assert (decoded.sample is None) != (decoded.error is None)
        assert decoded.error is None or decoded.error in REASONS
    assert sum(decoder.counts.values()) == 10_000


def test_random_mutations_of_valid_fields_never_raise():
    """Swap one field of a valid sentence for random text, re-checksum: whatever comes out is
    either a sample whose numbers are finite or a rejection with a reason."""
    rng = np.random.default_rng(11)
    pieces = ["", "0", "-1", "360.0", "9999999", "nan", "inf", "1e3", "5960.0", "12.3.4", "A", "V",
              "N", "S", "W", "T", "-", ".", "000000", "246060", "999999.99", "310299", "1_0", " 5"]
    decoder = NmeaDecoder()
    for _ in range(5_000):
        line = VALID[int(rng.integers(0, len(VALID)))].rstrip(b"\r\n")[1:-3].decode()
        fields = line.split(",")
        fields[int(rng.integers(1, len(fields)))] = pieces[int(rng.integers(0, len(pieces)))]
        decoded = decoder.decode(with_checksum(",".join(fields)), 0.0)
        if decoded.sample is not None:
            assert all(math.isfinite(v) for v in vars_of(decoded.sample) if isinstance(v, float))
        else:
            assert decoded.error in REASONS


def vars_of(sample) -> list:
    return [getattr(sample, name) for name in sample.__slots__]


@pytest.mark.parametrize("body, reason", [
    # re-checksummed, syntax valid: only the range checks can catch these
    ("GPGGA,100000,9100.000,N,01936.0,E,2,09,0.9,100.0,M,29.0,M,,", "out of range"),  # lat 91°
    ("GPGGA,100000,5360.500,N,01936.0,E,2,09,0.9,100.0,M,29.0,M,,", "out of range"),  # 60.5'
    ("GPGGA,100000,5336.0,N,18100.0,E,2,09,0.9,100.0,M,29.0,M,,", "out of range"),  # lon 181°
    ("GPGGA,100000,5336.0,N,01975.0,E,2,09,0.9,100.0,M,29.0,M,,", "out of range"),  # 75'
    ("GPGGA,100000,5336.0,N,01936.0,E,9,09,0.9,100.0,M,29.0,M,,", "out of range"),  # quality 9
    ("GPGGA,100000,5336.0,N,01936.0,E,-1,09,0.9,100.0,M,29.0,M,,", "out of range"),
    ("GPGGA,100000,5336.0,N,01936.0,E,2,-3,0.9,100.0,M,29.0,M,,", "out of range"),  # satellites
    ("GPGGA,100000,5336.0,N,01936.0,E,2,09,-0.9,100.0,M,29.0,M,,", "out of range"),  # HDOP
    ("GPRMC,100000,A,5336.0,N,01936.0,E,-1.5,10.0,010616,,,D,", "out of range"),  # SOG < 0
    ("GPRMC,100000,A,5336.0,N,01936.0,E,1.5,360.5,010616,,,D,", "out of range"),  # COG
    ("GPRMC,100000,A,5336.0,N,01936.0,E,1.5,-0.5,010616,,,D,", "out of range"),
    ("GPGST,100000,1.0,0.5,0.5,0.0,-0.5,0.5,1.0", "out of range"),  # σ < 0
    ("GPGST,246000,1.0,0.5,0.5,0.0,0.5,0.5,1.0", "bad field"),  # 24 h: not a time pynmeagps reads
    ("GPGGA,106100,5336.0,N,01936.0,E,2,09,0.9,100.0,M,29.0,M,,", "bad field"),  # 61 min
    ("GPGGA,100000,-5336.0,N,01936.0,E,2,09,0.9,100.0,M,29.0,M,,", "out of range"),  # sign in N/S
    ("GPGGA,100000,5336.0,N,01936.0,E,2,09,inf,100.0,M,29.0,M,,", "out of range"),  # optional, inf
    ("HEHDT,nan,T", "out of range"),  # pynmeagps reads nan and inf as floats: not finite
    ("HEHDT,inf,T", "out of range"),
    ("GPGST,100000,1.0,0.5,0.5,0.0,nan,0.5,1.0", "out of range"),
    ("HEHDT,360.01,T", "out of range"),
    ("HEHDT,-0.01,T", "out of range"),
    ("HETHS,400.0,A", "out of range"),
    ("HEROT,3600.5,A", "out of range"),
    ("HEROT,-4000,A", "out of range"),
    # not numbers pynmeagps can read, or a flag the sentence does not define
    ("HEHDT,x,T", "bad field"),
    ("GPGGA,100000,5336.0,N,01936.0,E,x,09,0.9,100.0,M,29.0,M,,", "bad field"),
    ("GPGGA,100000,5336.0,N,01936.0,E,2,9.5,0.9,100.0,M,29.0,M,,", "bad field"),
    ("HEROT,12.0,X", "bad field"),
    ("GPRMC,100000,X,5336.0,N,01936.0,E,1.0,10.0,010616,,,D,", "bad field"),
    ("HEHDT,12.0,M", "bad field"),  # magnetic in a true-heading sentence
    ("HETHS,12.0,X", "bad field"),  # no such mode
    ("GPGGA,100000,5336.0,X,01936.0,E,2,09,0.9,100.0,M,29.0,M,,", "bad field"),
    ("GPGGA,10000,5336.0,N,01936.0,E,2,09,0.9,100.0,M,29.0,M,,", "bad field"),  # 5-digit time
    ("GPGGA,100000,536.0,N,01936.0,E,2,09,0.9,100.0,M,29.0,M,,", "bad field"),  # dmm.m
    # a field the sample needs is empty
    ("GPGGA,100000,,N,01936.0,E,2,09,0.9,100.0,M,29.0,M,,", "missing field"),
    ("GPGGA,100000,5336.0,N,,E,2,09,0.9,100.0,M,29.0,M,,", "missing field"),
    ("GPGGA,100000,5336.0,N,01936.0,E,,09,0.9,100.0,M,29.0,M,,", "missing field"),
    ("GPRMC,100000,,5336.0,N,01936.0,E,1.0,10.0,010616,,,D,", "missing field"),
    ("HEHDT,,T", "missing field"),
    ("HETHS,12.0,", "missing field"),
    ("HEROT,,A", "missing field"),
    ("GPGST,100000,1.0,0.5,0.5,0.0,,0.5,1.0", "missing field"),
    # fewer fields than the sentence's meaning needs
    ("GPGGA,100000,5336.0,N,01936.0,E", "field count"),
    ("GPRMC,100000,A,5336.0,N", "field count"),
    ("GPGST,100000,1.0,0.5,0.5,0.0,0.5", "field count"),
    ("HETHS,12.0", "field count"),
    ("HEROT,12.0", "field count"),
    # header and type
    ("GPGSV,1,1,01,05,40,083,46", "unsupported"),
    ("GPVTG,10.0,T,,M,1.5,N,2.8,K,D", "unsupported"),
    ("PUBX,00,100000.00,5336.0,N", "unsupported"),
    ("AIVDM,1,1,,A,13aEOK?P00PD2wVMdLDRhgvL289?,0", "unsupported"),
    ("GPGG,1", "bad header"),
    ("gpgga,100000", "bad header"),
    ("GP-GA,100000", "bad header"),
    ("", "bad header"),
])
def test_bad_values_are_rejected_with_their_reason(body, reason):
    assert_rejected(with_checksum(body), reason)


def test_framing_rejections():
    assert_rejected(b"", "empty")
    assert_rejected(b"\r\n", "empty")
    assert_rejected(b"GPGGA,1*00", "no start")
    assert_rejected(b"\x00$GPGGA*00", "no start")
    assert_rejected(with_checksum("HEHDT,12.0,T").replace(b"12", b"\xb12"), "bad characters")
    assert_rejected(with_checksum("HEHDT,12\t0,T"), "bad characters")
    assert_rejected(with_checksum("GPGGA," + "1" * MAX_SENTENCE_BYTES), "too long")
    assert_rejected(b"!" + with_checksum("AIVDM,1,1,,A,13aEOK,0")[1:], "unsupported")
    for not_bytes in (None, 42, "$HEHDT,12.0,T*2B", [36, 71]):
        assert_rejected(not_bytes, "not bytes")


def test_every_reason_is_reachable():
    """No dead reason in REASONS: each has a line that produces it."""
    lines = {
        "not bytes": None, "empty": b"", "too long": b"$" + b"A" * 200, "no start": b"x",
        "bad characters": b"$\x7f*00", "no checksum": b"$HEHDT,1.0,T",
        "bad checksum": b"$HEHDT,1.0,T*00", "bad header": with_checksum("H"),
        "unsupported": with_checksum("GPGSV,1"), "field count": with_checksum("HETHS,1.0"),
        "bad field": with_checksum("HEHDT,x,T"), "no fix": with_checksum("GPRMC,,V,,,,,,,,,"),
        "invalid": with_checksum("HETHS,,V"), "missing field": with_checksum("HEHDT,,T"),
        "out of range": with_checksum("HEHDT,400,T"),
    }
    seen = {reason: assert_rejected(line).error for reason, line in lines.items()}
    assert seen == {reason: reason for reason in lines}
    assert set(REASONS) - set(lines) == {"parse error"}  # pynmeagps refusing in another way


# --- line splitter ----------------------------------------------------------------------------

STREAM = (b"\x00\xffnoise" + GGA_LAKE + b"\r\n"  # garbage before a sentence, then a blank line
          + RMC_LAKE.rstrip(b"\r\n") + b"\n"  # bare LF
          + b"$GPGGA,100001.00,53"  # a sentence cut short by a receiver restart ...
          + GST_LAKE  # ... and the next one, no LF between them
          + b"$" + b"9" * 300 + b"\r\n"  # overlong
          + b"trailing junk without start\r\n"
          + HDT_LAKE + THS_LAKE + b"!" + ROT_LAKE[1:] + ROT_LAKE
          + b"$HEHDT,12")  # incomplete: held until its LF comes
EXPECTED_LINES = [s.rstrip(b"\r\n") for s in (GGA_LAKE, RMC_LAKE, GST_LAKE, HDT_LAKE, THS_LAKE)] \
    + [b"!" + ROT_LAKE[1:].rstrip(b"\r\n"), ROT_LAKE.rstrip(b"\r\n")]
EXPECTED_COUNTS = {"lines": 7, "empty": 1, "overlong": 1, "garbage": 3,
                   "garbage_bytes": 7 + len(b"$GPGGA,100001.00,53") + len(b"trailing junk without start")}


def split_all(chunks: list[bytes]) -> tuple[list[bytes], LineSplitter]:
    splitter = LineSplitter()
    lines = []
    for chunk in chunks:
        lines.extend(splitter.feed(chunk))
    return lines, splitter


def test_splitter_whole_stream():
    lines, splitter = split_all([STREAM])
    assert lines == EXPECTED_LINES
    assert splitter.counts == EXPECTED_COUNTS
    assert splitter.pending_bytes == len(b"$HEHDT,12")
    assert [decode(line).error for line in lines] == [None] * 5 + ["unsupported", None]


def test_splitter_split_at_every_byte_position():
    for cut in range(len(STREAM) + 1):
        lines, splitter = split_all([STREAM[:cut], STREAM[cut:]])
        assert lines == EXPECTED_LINES, cut
        assert splitter.counts == EXPECTED_COUNTS, cut


def test_splitter_byte_by_byte_and_random_chunks():
    lines, splitter = split_all([STREAM[i:i + 1] for i in range(len(STREAM))])
    assert lines == EXPECTED_LINES and splitter.counts == EXPECTED_COUNTS
    rng = np.random.default_rng(5)
    for _ in range(200):
        cuts = sorted(rng.integers(0, len(STREAM) + 1, size=int(rng.integers(1, 12))))
        bounds = [0, *cuts, len(STREAM)]
        lines, splitter = split_all([STREAM[a:b] for a, b in zip(bounds, bounds[1:])])
        assert lines == EXPECTED_LINES and splitter.counts == EXPECTED_COUNTS


def test_splitter_bounded_on_endless_noise():
    splitter = LineSplitter()
    rng = np.random.default_rng(3)
    for _ in range(200):
        noise = rng.integers(0, 256, size=1000, dtype=np.uint8).tobytes().replace(b"\n", b"")
        for line in splitter.feed(noise):
            assert len(line) <= MAX_SENTENCE_BYTES  # whatever falls out is short, and is rejected
            assert decode(line).sample is None
        assert splitter.pending_bytes <= MAX_SENTENCE_BYTES + 1
    *noise_lines, last = splitter.feed(b"\n" + GGA_LAKE)  # the LF ends whatever noise was held
    assert last == GGA_LAKE.rstrip(b"\r\n") and len(noise_lines) <= 1  # and it resynchronizes


def test_splitter_rejects_a_cap_below_the_nmea_length():
    with pytest.raises(ValueError):
        LineSplitter(max_line_bytes=40)


def test_splitter_takes_bare_cr_line_ends():
    stream = GGA_LAKE.replace(b"\r\n", b"\r") + RMC_LAKE.replace(b"\r\n", b"\r") + HDT_LAKE
    lines, splitter = split_all([stream])
    assert lines == [s.rstrip(b"\r\n") for s in (GGA_LAKE, RMC_LAKE, HDT_LAKE)]
    assert splitter.counts["garbage"] == 0
