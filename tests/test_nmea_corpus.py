"""The decoder and `hil nmea check` on real receivers' captures (tests/data/nmea-corpus, from the
gpsd project's regression logs), against counts this test derives on its own: a regular expression
for sentences, a hand-written XOR for checksums and plain field splitting for what each sentence
means. Nothing here calls pynmeagps or the decoder to make the expected numbers."""
from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import pytest

from hil.run.nmea_check import check_capture, read_chunks

CORPUS = Path(__file__).parent / "data" / "nmea-corpus"
CAPTURES = sorted(CORPUS.glob("*.nmea"))

# a sentence as a line reader frames it: a start character, printable ASCII without another start
# character, '*' and two hex digits, then the line end (CR LF, CR CR LF, LF, a CR before the next
# start character, or the end of the file)
_SENTENCE = re.compile(rb"([$!])([\x20-\x7e]*?)\*([0-9A-Fa-f]{2})(?=\r{0,2}\n|\r[$!]|\r?\Z)")


def reference(data: bytes) -> tuple[Counter, Counter]:
    """(valid sentences by header, samples the gateway would use by kind), by hand."""
    by_type, samples = Counter(), Counter()
    for match in _SENTENCE.finditer(data):
        body = match.group(2)
        if b"$" in body or b"!" in body or b"*" in body:
            continue
        xor = 0
        for byte in body:
            xor ^= byte
        if xor != int(match.group(3), 16):
            continue
        header, *fields = body.decode("ascii").split(",")
        by_type[header] += 1
        kind = _meaning(header, fields) if match.group(1) == b"$" else None
        if kind:
            samples[kind] += 1
    return by_type, samples


def _meaning(header: str, f: list[str]) -> str | None:
    """What a sentence is by its own fields (issue 9 part 1), written out plainly."""
    if len(header) != 5 or header.startswith("P"):
        return None
    kind = header[2:]
    position = lambda i: all(f[i:i + 4]) and f[i + 1] in "NS" and f[i + 3] in "EW"  # noqa: E731
    if kind == "GGA" and len(f) >= 6:
        # the qualities that steer by default (docs/nmea.md): DGPS, RTK fixed, RTK float
        return "fix" if f[5] in ("2", "4", "5") and position(1) else None
    if kind == "RMC" and len(f) >= 6:
        mode = f[11] if len(f) > 11 and f[11] else (
            f[10] if len(f) == 11 and not f[9] and f[10] in "ADEFMNPRSV" else "")
        return "course" if f[1] == "A" and mode not in ("N", "V") and position(2) else None
    if kind == "GST" and len(f) >= 7:
        return "sigma" if f[5] and f[6] else None
    if kind == "HDT" and len(f) >= 1:
        return "heading" if f[0] else None
    if kind == "THS" and len(f) >= 2:
        return "heading" if f[0] and f[1] == "A" else None
    if kind == "ROT" and len(f) >= 2:
        return "rate_of_turn" if f[0] and f[1] == "A" else None
    return None


def test_the_corpus_copy_is_there():
    assert len(CAPTURES) >= 8 and (CORPUS / "README.md").exists()


@pytest.mark.parametrize("capture", CAPTURES, ids=lambda p: p.stem)
def test_check_matches_the_hand_count(capture):
    data = capture.read_bytes()
    by_type, samples = reference(data)
    report = check_capture(read_chunks(capture))
    assert report["by_type"] == dict(by_type)
    assert report["sentences"]["valid"] == sum(by_type.values())
    assert {k: v for k, v in report["samples"].items() if v} == dict(samples)
    # every framed line is either a sample used or a reason it was not
    assert sum(report["samples"].values()) + sum(report["not_used"].values()) == report["lines"]
    # the result does not depend on how the bytes are cut
    cut = [data[i:i + 7] for i in range(0, len(data), 7)]
    assert check_capture(cut) == report


def test_what_the_devices_send_is_taken():
    """Per device, the classes of the issue: each is now decoded (numbers from the hand count)."""
    saab = check_capture(read_chunks(CORPUS / "saab-r4.nmea"))  # GGA 13 fields, RMC 11
    assert saab["samples"] == {"fix": 12, "course": 12, "sigma": 0, "heading": 12, "rate_of_turn": 12}
    magellan = check_capture(read_chunks(CORPUS / "magellan-ec10.nmea"))  # lower-case hex
    assert magellan["sentences"]["bad_checksum"] == 0 and magellan["samples"]["course"] == 21
    garmin = check_capture(read_chunks(CORPUS / "garmin-geko201.nmea"))  # demo mode
    assert garmin["samples"]["fix"] == 0 and garmin["not_used"]["quality 8 (simulator)"] == 18
    assert garmin["sentences"]["bad_checksum"] == 1
    compass = check_capture(read_chunks(CORPUS / "skytraq-PX1172RH_DS.nmea"))  # THS + HDT
    assert compass["samples"]["heading"] == 18 and compass["samples"]["fix"] == 9
    low, high = compass["heading_bounds"]["min_deg"], compass["heading_bounds"]["max_deg"]
    assert -180.0 < low <= high <= 180.0 and low < -100.0  # 244° is -116° in (-180, 180]
    ublox = check_capture(read_chunks(CORPUS / "ublox-zed-f9p-nmea.nmea"))  # empty course
    assert ublox["samples"]["course"] == 29
    binary = check_capture(read_chunks(CORPUS / "geostar-geos1m-binary.nmea"))
    assert binary["sentences"]["valid"] == 0 and binary["sentences"]["non_nmea"] > 0
    assert binary["fix_bounds"] is None and binary["heading_bounds"] is None


def test_roles_of_a_port_apply():
    """The same GNSS-compass capture as the gyro port with default roles: no fix, no course."""
    as_gyro = check_capture(read_chunks(CORPUS / "skytraq-PX1172RH_DS.nmea"),
                            ("HDT", "THS", "ROT"))
    assert as_gyro["samples"]["fix"] == as_gyro["samples"]["course"] == 0
    assert as_gyro["not_used"]["wrong port"] == 9 + 9  # its GGA and RMC
    assert as_gyro["samples"]["heading"] == 18


def test_a_wrong_port_sentence_is_wrong_port_with_or_without_a_fix():
    """BeiDou receiver as the gyro port: every valid GGA and RMC is 'wrong port', including those
    without a fix (the port should not carry them at all)."""
    capture = CORPUS / "beidou-gb.nmea"
    by_type, _ = reference(capture.read_bytes())
    positions = sum(n for header, n in by_type.items() if header[2:] in ("GGA", "RMC"))
    report = check_capture(read_chunks(capture), ("HDT", "THS", "ROT"))
    assert report["not_used"]["wrong port"] == positions == 10
    assert "no fix" not in report["not_used"]
