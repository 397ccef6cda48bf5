"""drivers.nmea.typed_fields reads a sentence's fields as pynmeagps's own parser does.

The decoder types the fields with pynmeagps's payload definitions and converters instead of
building an NMEAMessage per sentence (the message object costs three to seven times the
conversions). The reference here is ``pynmeagps.NMEAReader.parse`` itself: on every sentence of the
six decoded types in the real receivers' corpus (tests/data/nmea-corpus) and on generated field
lists, both must give the same attributes with the same values, and refuse the same sentences.
"""
from __future__ import annotations

import datetime
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pynmeagps import NMEAMessage, NMEAReader, NMEATypeError
from pynmeagps.nmeatypes_core import GET, TM
from pynmeagps.nmeatypes_get import NMEA_PAYLOADS_GET

from drivers.nmea import SENTENCE_TYPES, _utc_time, typed_fields

CORPUS = Path(__file__).parent / "data" / "nmea-corpus"
_SENTENCE = re.compile(rb"\$([A-Z0-9]{2}(GGA|RMC|GST|HDT|THS|ROT)),([\x20-\x29\x2b-\x7e]*)\*[0-9A-Fa-f]{2}")

# the field values that matter to the converters: numbers of every form float() and int() take or
# refuse, non-finite spellings, times and dates that are not on the clock or calendar, (d)ddmm.mm
# forms, flags, and empty fields
TRICKY = ["", "0", "-0", "1", "09", "0.9", "-12.60", "1e5", "1e400", "-1e400", "nan", "inf",
          "-inf", "NaN", "1_0", " 1", "0x1F", "1.2.3", "abc", "100000.50", "100000", "235959.999",
          "246060", "240000", "1000", "010616", "310299", "290223", "290224", "5335.74953",
          "01933.78037", "5360.0", "-5335.7", "0000", "N", "S", "E", "W", "A", "V", "T", "M", "D",
          "ΑΒΓ"]
FIELD = st.one_of(st.sampled_from(TRICKY),
                  st.text(alphabet="0123456789.-+eEnaifNSEWAVTMD _", max_size=12))


def reference(line: bytes) -> dict[str, str] | None:
    """The attributes pynmeagps's parser gives the sentence (repr of each value, so NaN compares),
    or None when it refuses a field's type."""
    kind = line[3:6].decode()
    try:
        message = NMEAReader.parse(line, msgmode=GET, validate=0)
    except NMEATypeError:
        return None
    return {name: repr(getattr(message, name)) for name in NMEA_PAYLOADS_GET[kind]
            if hasattr(message, name)}


def lean(line: bytes) -> dict[str, str] | None:
    text = line.decode()
    header, _, payload = text[1:text.index("*")].partition(",")
    try:
        typed = typed_fields(header[2:], payload.split(","))
    except (AttributeError, OverflowError, TypeError, ValueError):
        return None
    return {name: repr(value) for name, value in vars(typed).items()}


def corpus_sentences() -> list[bytes]:
    lines = []
    for capture in sorted(CORPUS.glob("*.nmea")):
        lines.extend(match.group(0) for match in _SENTENCE.finditer(capture.read_bytes()))
    return lines


def test_the_corpus_holds_every_decoded_type():
    kinds = {line[3:6].decode() for line in corpus_sentences()}
    assert {"GGA", "RMC", "GST", "HDT", "ROT"} <= kinds, kinds


def test_every_corpus_sentence_is_typed_as_pynmeagps_types_it():
    lines = corpus_sentences()
    assert len(lines) > 250   # 802 in the thirteen captures
    differing = [line for line in lines if lean(line) != reference(line)]
    assert differing == []


@pytest.mark.parametrize("kind", SENTENCE_TYPES)
@settings(max_examples=400, deadline=None)
@given(data=st.data())
def test_generated_fields_are_typed_and_refused_as_pynmeagps_does(kind, data):
    width = len(NMEA_PAYLOADS_GET[kind])
    fields = data.draw(st.lists(FIELD, min_size=0, max_size=width + 2))
    line = f"$GP{kind},{','.join(fields)}*00".encode()
    assert lean(line) == reference(line)


def test_a_field_of_the_wrong_type_is_refused_and_hemispheres_sign_the_position():
    assert lean(b"$GPGGA,100000,5335.7,N,01933.7,E,x,09*00") is None     # quality is an integer
    west = lean(b"$GPGGA,100000,5335.7,S,01933.7,W,2,09*00")
    assert float(west["lat"]) < 0 and float(west["lon"]) < 0
    assert "HDOP" not in west     # beyond the sentence's last field: absent, as in pynmeagps


TIME_FRACTIONS = ("", ".0", ".5", ".25", ".125", ".999999", ".1234567", ".")


def test_a_time_field_is_read_as_pynmeagps_reads_it_across_the_clock():
    """The decoder reads a plain hhmmss[.f] itself (strptime is a fifth of a GGA's cost): every hour
    0-25, minutes and seconds at and past their ends, fractions of 0 to 7 digits and a bare point."""
    texts = [f"{hours:02d}{minutes:02d}{seconds:02d}{fraction}" for hours in range(26)
             for minutes in (0, 1, 9, 10, 59, 60, 61) for seconds in (0, 9, 59, 60, 61)
             for fraction in TIME_FRACTIONS]
    differing = [text for text in texts if repr(_utc_time(text)) != repr(NMEAMessage.str2val(text, TM))]
    assert differing == []
    assert _utc_time("235959.125") == datetime.time(23, 59, 59, 125000)


@settings(max_examples=600, deadline=None)
@given(text=st.text(alphabet="0123456789. +-", max_size=14))
def test_any_time_text_is_read_or_refused_as_pynmeagps_does(text):
    assert repr(_utc_time(text)) == repr(NMEAMessage.str2val(text, TM))
