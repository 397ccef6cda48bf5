"""hil.run.intake.Intake: every sentence counted once, in its category, whether it is the first of
its header or one of many (a header used before takes a shorter way through receive)."""
from __future__ import annotations

from functools import reduce
from operator import xor

from hil.base.samples import Heading, PositionFix, SensorInvalid
from hil.run.intake import Intake


def sentence(body: str) -> bytes:
    """'$' + body + '*hh' CR LF, the checksum the XOR of the body's bytes."""
    return f"${body}*{reduce(xor, body.encode(), 0):02X}\r\n".encode()


GGA = "GPGGA,100000.00,5336.07407,N,01936.07407,E,2,09,0.9,100.3,M,29.0,M,1.0,0000"
NO_FIX_GGA = "GPGGA,100000.00,5336.07407,N,01936.07407,E,0,00,99.9,,M,,M,,"
THS = "HETHS,274.07,A"


def test_each_sentence_is_counted_once_in_its_category_first_or_repeated():
    intake = Intake()
    arrivals = [("dgps", GGA), ("gyro", GGA), ("gyro", THS), ("dgps", GGA), ("gyro", GGA),
                ("dgps", NO_FIX_GGA), ("gyro", THS), ("dgps", GGA), ("dgps", "GPGSV,1,1,01"),
                ("dgps", NO_FIX_GGA), ("gyro", THS)]
    samples = [intake.receive(source, 0.1 * k, sentence(body))[0]
               for k, (source, body) in enumerate(arrivals)]
    assert intake.summary() == {
        "dgps": {"used": {"GPGGA": 3}, "unused": {"GPGSV": 1}, "wrong_port": {},
                 "rejected": {"GPGGA: no fix": 2}, "non_nmea": {}},
        "gyro": {"used": {"HETHS": 3}, "unused": {}, "wrong_port": {"GPGGA": 2},
                 "rejected": {}, "non_nmea": {}}}
    fixes = [sample for sample in samples if isinstance(sample, PositionFix)]
    assert len(fixes) == 3 and all(fix.lat_deg == fixes[0].lat_deg for fix in fixes)
    assert [sample.t_s for sample in samples if isinstance(sample, Heading)] == [0.1 * k for k in (2, 6, 10)]
    assert [type(samples[k]) for k in (1, 4, 8)] == [type(None)] * 3   # wrong port, unused
    assert [sample.reason for sample in samples if isinstance(sample, SensorInvalid)] == ["no fix"] * 2


def test_every_sentence_is_logged_raw_whatever_its_category():
    intake = Intake()
    for body in (GGA, GGA, NO_FIX_GGA):
        _, records = intake.receive("dgps", 1.0, sentence(body))
        assert records[0].topic == "/dgps/nmea" and records[0].message == {
            "sentence": sentence(body).decode().rstrip()}
    _, records = intake.receive("gyro", 1.0, b"\x00garbage\r\n")
    assert records[0].topic == "/gyro/nmea" and intake.summary()["gyro"]["non_nmea"] == {"no start": 1}
