"""drivers.nmea_direct reads a sentence to the sample the general path and pynmeagps give, or not at all.

The decoder reads the sentences of the simulator's forms by one regular expression each, and sends
everything else down its general path (pynmeagps's payload definitions and converters). Two
references here: the general path itself (``NmeaDecoder(direct=False)``: every line must decode to
the same ``Decoded`` and the same counts either way) and pynmeagps's own ``NMEAReader.parse``,
whose message goes through the decoder's sample rules: wherever the direct reader gives a sample,
it is that one, bit for bit. On every line of the real receivers' captures (tests/data/nmea-corpus),
on the simulator's own sentences (all four hemispheres, outages, headings across north) and on
generated sentences whose fields mix the plain forms with odd ones that are still valid ("+1.5",
"1e2", ".5", a leading zero, empty fields, more fields or fewer, lower-case checksums).
"""
from __future__ import annotations

import random
from datetime import UTC, datetime
from functools import reduce
from operator import xor
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pynmeagps import NMEAReader, NMEATypeError
from pynmeagps.nmeatypes_core import GET

from drivers.nmea import _TO_SAMPLE, SAMPLE_FIELDS, NmeaDecoder, _Rejected
from drivers.nmea_direct import nmea_checksum, read_direct
from hil.base.frames import LocalFrame
from sim.sensors import DgpsConfig, DgpsSim, GyroConfig, GyroSim
from sim.truth import Truth

CORPUS = Path(__file__).parent / "data" / "nmea-corpus"
EPOCH = datetime(2016, 6, 1, 23, 59, 0, tzinfo=UTC)   # the UTC clock crosses midnight in a run
T_S = 12.5


def corpus_lines() -> list[bytes]:
    return [line for capture in sorted(CORPUS.glob("*.nmea"))
            for line in capture.read_bytes().split(b"\n")]


def direct(line: bytes):
    """read_direct's sample of a line, or None; its raw text is the line as the decoder strips it
    (LF, then CR)."""
    read = read_direct(line, T_S)
    if read is None:
        return None
    raw, header, sample, error = read
    assert raw == line.removesuffix(b"\n").removesuffix(b"\r").decode("ascii"), line
    assert header == raw[1:6] and error is None, line
    return sample


def pynmeagps_sample(line: bytes):
    """The sample the decoder's rules make of pynmeagps's own parse of the line (None: refused).

    One of those rules (drivers.nmea SAMPLE_FIELDS): a field the sample does not need never
    refuses a sentence. Where pynmeagps cannot type the line, it parses the line again with only
    those fields emptied, as the decoder reads it."""
    data = line.removesuffix(b"\n").removesuffix(b"\r")
    text = data.decode("ascii")
    header, _, payload = text[1:text.index("*")].partition(",")
    fields = payload.split(",")
    try:
        try:
            message = NMEAReader.parse(data, msgmode=GET, validate=0)
        except NMEATypeError:
            message = NMEAReader.parse(sample_fields_only(header, fields), msgmode=GET, validate=0)
        return _TO_SAMPLE[header[2:]](message, fields, T_S)
    except (NMEATypeError, _Rejected):
        return None


def sample_fields_only(header: str, fields: list[str]) -> bytes:
    """The sentence with every field its sample does not need emptied, and its checksum."""
    needed = SAMPLE_FIELDS[header[2:]]
    body = f"{header},{','.join(text if i in needed else '' for i, text in enumerate(fields))}".encode()
    return b"$" + body + b"*%02X" % nmea_checksum(body)


def assert_same_decoding(lines: list[bytes]) -> int:
    """Both paths give the same Decoded and counts; a direct sample is pynmeagps's. How many
    lines the direct reader took."""
    both, general = NmeaDecoder(), NmeaDecoder(direct=False)
    taken = 0
    for line in lines:
        decoded = both.decode(line, T_S)
        assert decoded == general.decode(line, T_S), line
        sample = direct(line)
        if sample is not None:
            taken += 1
            assert decoded.sample == sample and sample == pynmeagps_sample(line), line
            assert repr(sample) == repr(pynmeagps_sample(line)), line   # -0.0 and 0.0 alike
    assert both.counts == general.counts
    return taken


def test_every_corpus_line_decodes_as_the_general_path_and_pynmeagps_decode_it():
    lines = corpus_lines()
    taken = assert_same_decoding(lines)
    kinds = {line[3:6] for line in lines if direct(line) is not None}
    assert kinds == {b"GGA", b"RMC", b"GST", b"HDT", b"THS", b"ROT"}
    assert taken > 300   # real receivers' sentences of these forms are read directly too


def truth(t_s: float, rng: random.Random) -> Truth:
    psi_deg = rng.uniform(-180.0, 180.0)
    return Truth(t_s=t_s, north_m=rng.uniform(-3000.0, 3000.0), east_m=rng.uniform(-3000.0, 3000.0),
                 psi_deg=psi_deg, u_m_s=0.8, v_m_s=0.0, r_deg_s=rng.uniform(-8.0, 8.0),
                 speed_over_ground_m_s=rng.choice([0.0, 0.8, 3.0]), course_over_ground_deg=psi_deg,
                 rudder_deg=0.0, propeller=230.0)


@pytest.mark.parametrize("origin", [(53.6, 19.6), (-33.9, 18.4), (47.6, -122.3), (-54.8, -68.3),
                                    (0.0001, -0.0001), (89.9, 179.999)])
def test_the_simulators_sentences_are_all_read_directly(origin):
    rng = random.Random(str(origin))
    dgps = DgpsSim(DgpsConfig(outages=((30.0, 33.0),)), LocalFrame(*origin),
                   np.random.default_rng(1), EPOCH)
    gyro = GyroSim(GyroConfig(outages=((40.0, 41.0),), hdt_every=1), np.random.default_rng(2), EPOCH)
    sentences = [line for k in range(1200) for sensor in (dgps, gyro)
                 for _, line in sensor.poll(truth(k * 0.05, rng))]
    assert assert_same_decoding(sentences) == sum(b",V" not in line and b",0,00," not in line
                                                  for line in sentences)
    assert any(b",V" in line for line in sentences)   # the outages' sentences went the general way


# Field texts: the plain forms the direct reader takes, and valid or invalid ones it must leave to
# the general path (which accepts "+1.5", "1e2", ".5", "5." and refuses "nan", "1_0" ...)
NUMBERS = ["0", "0.0", "-0.0", "1.555", "274.07", "360.00", "360.01", "-12.60", "3600", "-3601",
           "0.9", "100.3", "-31.442", "29.0", "+1.5", "1e2", ".5", "5.", "nan", "inf", "1_0", " 1",
           "", "12345678901", "0.1234567891"]
TIMES = ["100000.50", "235959.99", "000000", "120000.123456", "120000.1234567", "235960.00",
         "240000.00", "1200", "120000.", ""]
POSITIONS = ["5336.07407", "01936.07407", "4134.49821229", "09345.03351845", "5360.00000",
             "9000.00000", "9000.00001", "18000.00000", "18000.1", "0000.00000", "123.4", "05336.0",
             "5336", ""]
FLAGS = ["A", "V", "D", "N", "T", "M", "E", "S", "W", "", "x"]


def field(kind: str, index: int) -> st.SearchStrategy[str]:
    """A strategy for field index of a sentence of kind, by what the field holds there."""
    time_first = kind in ("GGA", "RMC", "GST")
    if time_first and index == 0:
        return st.sampled_from(TIMES)
    positions = {"GGA": (1, 3), "RMC": (2, 4)}.get(kind, ())
    flags = {"GGA": (2, 4, 9, 11), "RMC": (1, 3, 5, 10, 11, 12), "HDT": (1,), "THS": (1,),
             "ROT": (1,)}.get(kind, ())
    if index in positions:
        return st.sampled_from(POSITIONS)
    if index in flags:
        return st.sampled_from(FLAGS)
    if kind == "GGA" and index in (5, 6, 13):
        return st.sampled_from(["0", "1", "2", "8", "9", "02", "09", "12", "", "x"])
    return st.sampled_from(NUMBERS)


PLAIN = {
    "GGA": "100000.50,5336.07407,N,01936.07407,E,2,09,0.9,100.3,M,29.0,M,1.0,0000",
    "RMC": "100000.50,A,5336.07407,N,01936.07407,E,1.555,350.00,010616,,,D,",
    "GST": "100000.50,1.000,0.500,0.500,0.0,0.500,0.500,1.000",
    "HDT": "274.07,T", "THS": "274.07,A", "ROT": "-12.60,A"}


@pytest.mark.parametrize("kind", sorted(PLAIN))
@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_generated_sentences_decode_as_the_general_path_and_pynmeagps_decode_them(kind, data):
    fields = PLAIN[kind].split(",")
    for index in data.draw(st.sets(st.integers(0, len(fields) - 1), max_size=4)):
        fields[index] = data.draw(field(kind, index))
    cut = data.draw(st.integers(-3, 2))   # fewer fields, or more
    fields = fields[:cut] if cut < 0 else fields + ["1.0"] * cut
    talker = data.draw(st.sampled_from(["GP", "GN", "HE", "IN", "P1"]))
    body = f"{talker}{kind},{','.join(fields)}".encode()
    checksum = f"{nmea_checksum(body):02x}" if data.draw(st.booleans()) else f"{nmea_checksum(body):02X}"
    end = data.draw(st.sampled_from([b"\r\n", b"\n", b"", b"\r"]))
    assert_same_decoding([b"$" + body + b"*" + checksum.encode() + end])


def test_a_valid_form_the_direct_reader_leaves_is_still_accepted():
    """Never stricter than the parser: a "+" sign, an exponent, a bare point go the general way."""
    for body in (b"HEHDT,+274.07,T", b"HETHS,2.7407e2,A", b"HEROT,-12.,A", b"GPGST,,,,,,.5,0.5,1"):
        line = b"$" + body + b"*%02X\r\n" % nmea_checksum(body)
        assert direct(line) is None
        decoded = NmeaDecoder().decode(line, T_S)
        assert decoded.error is None and decoded.sample == pynmeagps_sample(line), decoded


def test_the_checksum_is_the_xor_of_the_bytes():
    rng = random.Random(5)
    for length in [*range(0, 140), 200, 1000]:
        body = bytes(rng.randrange(256) for _ in range(length))
        assert nmea_checksum(body) == reduce(xor, body, 0), length
    assert nmea_checksum(b"GPGGA") == 0x56   # G ^ P ^ G ^ G ^ A


def test_a_station_id_pynmeagps_cannot_type_refuses_neither_path():
    """Found by the generated test: GGA's DGPS station id "x" makes pynmeagps refuse the line; the
    sample does not need it, so both paths decode it, to the fix pynmeagps reads from the rest."""
    body = b"GPGGA,100000.50,5336.07407,N,01936.07407,E,2,0,0,100.3,M,29.0,M,1.0,x"
    line = b"$" + body + b"*%02X\r\n" % nmea_checksum(body)
    with pytest.raises(NMEATypeError):
        NMEAReader.parse(line.rstrip(), msgmode=GET, validate=0)
    assert assert_same_decoding([line]) == 1
    assert direct(line).quality == 2 and direct(line).altitude_msl_m == 100.3
