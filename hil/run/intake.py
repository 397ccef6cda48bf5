"""Where arrived sentences enter the gateway: decoded by the drivers' back ends, raw text and
rejections turned into log records. The same intake serves lockstep, the real-time loop and replay,
so only the transport that delivers the bytes differs between them.
"""
from __future__ import annotations

from collections import Counter

from drivers.nmea import INVALID, NO_FIX, NmeaDecoder
from hil.core.records import Record, event
from hil.base.samples import Sample, SensorInvalid

SOURCES = ("dgps", "gyro")


class Intake:
    """One NMEA decoder per source; raw sentences logged on /<source>/nmea, rejections on /events."""

    def __init__(self) -> None:
        self.decoders = {source: NmeaDecoder() for source in SOURCES}
        self.rejected: Counter[str] = Counter()

    def receive(self, source: str, t_s: float, line: bytes) -> tuple[Sample | None, list[Record]]:
        """Decode one sentence received at t_s; never raises for any bytes. A sensor's own report
        of no valid value (no fix, invalid) is logged as a rejection and handed on as a
        SensorInvalid sample, so the alarms hear it at once."""
        decoded = self.decoders[source].decode(line, t_s)
        records = [Record(f"/{source}/nmea", t_s, {"sentence": decoded.raw})]
        if decoded.error is not None:
            self.rejected[f"{source}: {decoded.error}"] += 1
            records.append(event(t_s, "warning", f"{source}.rejected",
                                 f"rejected {source} sentence ({decoded.error}): {decoded.raw[:90]}"))
            if decoded.error in (NO_FIX, INVALID):
                return SensorInvalid(t_s, source, decoded.talker_sentence[2:], decoded.error), records
        return decoded.sample, records
