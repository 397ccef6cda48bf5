"""Where arrived sentences enter the gateway: decoded by the drivers' back ends, raw text and
rejections turned into log records. The same intake serves lockstep, the real-time loop and replay,
so only the transport that delivers the bytes differs between them.

Every sentence is logged raw on ``/<source>/nmea`` and counted, per source, in one of five
categories (``counts``, the ``/diagnostics`` topic, the run summary):

- ``used``: a sample handed to the step, by sentence (e.g. "GPGGA"); the step's gates then give
  their one verdict on it, and the plausibility counts' ``used`` (also on ``/diagnostics``) are the
  samples the filter took;
- ``unused``: valid NMEA of a type the gateway does not need (GSV, GSA, VTG, ZDA, AIS, ``$P...``),
  by sentence;
- ``wrong_port``: a type the gateway uses, arriving on a port whose devices-file ``sentences`` do
  not list it (a GNSS compass's GGA on the gyro port), by sentence, whether or not it holds a fix
  (only a checksum or header the decoder could not read goes to ``rejected`` instead): never used;
- ``rejected``: the decoder's refusals ("GPGGA: no fix", "bad checksum", ...), by sentence and
  reason;
- ``non_nmea``: lines that are not sentences ("no start", "bad characters", "too long") and, from
  the real-time run, the line reader's dropped bytes ("garbage", "garbage_bytes", "overlong").

Events: a warning ``<source>.unused`` / ``.wrong_port`` / ``.rejected`` / ``.non_nmea`` for the
first occurrence of each kind (category and sentence or reason), then at most one per kind every
10 s (hil.core.plausibility.EVENT_INTERVAL_S), counting those held back: counts, not floods.

``/diagnostics`` (at most every :data:`DIAGNOSTICS_INTERVAL_S`) carries these counts and the step's
plausibility counts. A run whose DGPS never gave a usable fix gets an error event
``gateway.no_fix`` after :data:`NO_FIX_REPORT_S` and at its end, with the reason
(:meth:`Intake.no_fix_reason`).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Mapping

from drivers.nmea import CHECKSUM_REASONS, FRAME_REASONS, INVALID, NO_FIX, SENTENCE_TYPES, NmeaDecoder
from hil.base.samples import Sample, SensorInvalid
from hil.config.devices import DEFAULT_ROLES, NMEA_SOURCES
from hil.core.plausibility import EventLimiter, Plausibility
from hil.core.records import Record, event, make_record

SOURCES = NMEA_SOURCES
CATEGORIES = ("used", "unused", "wrong_port", "rejected", "non_nmea")
DIAGNOSTICS_INTERVAL_S = 1.0
"""/diagnostics at most once per this many seconds of the run clock."""
NO_FIX_REPORT_S = 60.0
"""A run without a usable DGPS fix this long says so (error event gateway.no_fix)."""
_RAW_TOPICS = {source: f"/{source}/nmea" for source in SOURCES}
"""The raw sentences' topic by source (one per sentence received)."""


class Intake:
    """One NMEA decoder per source; raw sentences logged on /<source>/nmea, counts and
    rate-limited events for everything not used. roles: sentence types used per source."""

    def __init__(self, roles: Mapping[str, Iterable[str]] | None = None) -> None:
        self.decoders = {source: NmeaDecoder() for source in SOURCES}
        self.roles = {source: frozenset((roles or DEFAULT_ROLES).get(source, ()))
                      for source in SOURCES}
        self.rejected: Counter[str] = Counter()
        # per source and category, the count by kind: plain dicts, whose increment costs half a
        # Counter's, and one is counted per sentence
        self.counts: dict[str, dict[str, dict[str, int]]] = {
            source: {category: {} for category in CATEGORIES} for source in SOURCES}
        self._ports = {source: (self.decoders[source], self.counts[source]["used"])
                       for source in SOURCES}
        self._limiter = EventLimiter()
        self._last_diagnostics_s: float | None = None
        self._no_fix_reported = False

    def receive(self, source: str, t_s: float, line: bytes) -> tuple[Sample | None, list[Record]]:
        """Decode one sentence received at t_s; never raises for any bytes. A sensor's own report
        of no valid value (no fix, invalid) is logged as a rejection and handed on as a
        SensorInvalid sample, so the alarms hear it at once."""
        decoder, used = self._ports[source]
        raw, sentence, sample, error = decoder.decode(line, t_s)
        records = [make_record((_RAW_TOPICS[source], t_s, {"sentence": raw}))]
        if error is None:
            count = used.get(sentence)
            if count is not None:   # nearly every sentence: one used before, so one of the port's
                used[sentence] = count + 1
                return sample, records
        return self._first_or_not_used(source, t_s, raw, sentence, sample, error, records), records

    def _first_or_not_used(self, source: str, t_s: float, raw: str, sentence: str,
                           sample: Sample | None, error: str | None,
                           records: list[Record]) -> Sample | None:
        """Count a decoded sentence that is not one used before (by header): the sample when the
        port is configured for its type; else (with a rate-limited event in records) the
        SensorInvalid sample of a sensor's own no-fix or invalid report, or None."""
        sentence_type = sentence[2:]
        if (sentence_type in SENTENCE_TYPES and sentence_type not in self.roles[source]
                and error not in (*FRAME_REASONS, *CHECKSUM_REASONS, "bad header", "unsupported")):
            # the port should not carry it at all, whether it holds a fix or not
            self._count(source, "wrong_port", sentence, t_s, records,
                        f"{sentence} on the {source} port, which is not configured for "
                        f"{sentence_type} (devices file 'sentences'): not used")
            return None
        if error is None:
            self.counts[source]["used"][sentence] = 1
            return sample
        self.rejected[f"{source}: {error}"] += 1
        if error in FRAME_REASONS:
            self._count(source, "non_nmea", error, t_s, records,
                        f"not an NMEA sentence ({error}): {raw[:60]}")
        elif error == "unsupported" and sentence:
            self._count(source, "unused", sentence, t_s, records,
                        f"{sentence} is valid NMEA the gateway does not use")
        else:
            kind = f"{sentence}: {error}" if sentence and error not in CHECKSUM_REASONS else error
            self._count(source, "rejected", kind, t_s, records,
                        f"rejected {source} sentence ({error}): {raw[:90]}")
            if error in (NO_FIX, INVALID):  # the sensor's own report: the alarms hear it at once
                return SensorInvalid(t_s, source, sentence_type, error)
        return None

    def _count(self, source: str, category: str, kind: str, t_s: float, records: list[Record],
               text: str) -> None:
        counter = self.counts[source][category]
        counter[kind] = counter.get(kind, 0) + 1
        record = self._limiter.event(t_s, "warning", f"{source}.{category}",
                                     f"{text}; {counter[kind]} so far",
                                     key=f"{source}.{category}.{kind}")
        if record is not None:
            records.append(record)

    # -- what the run reports --------------------------------------------------------------------
    def summary(self, framing: Mapping[str, Mapping[str, int]] | None = None) -> dict:
        """The counts as plain dicts, by source then category; framing adds a line reader's
        dropped-byte counts (garbage, garbage_bytes, overlong) to non_nmea."""
        result = {source: {category: dict(counter) for category, counter in categories.items()}
                  for source, categories in self.counts.items()}
        for source, counts in (framing or {}).items():
            for name in ("garbage", "garbage_bytes", "overlong"):
                if counts.get(name):
                    result[source]["non_nmea"][name] = int(counts[name])
        return result

    def after_tick(self, t_s: float, plausibility: Plausibility,
                   framing: Callable[[], Mapping[str, Mapping[str, int]]] | None = None
                   ) -> list[Record]:
        """Records due after the step at t_s: /diagnostics (at most 1 Hz) and, once, the no-fix
        error event when NO_FIX_REPORT_S have passed without a usable fix. framing: called only
        when /diagnostics is due, for the line readers' counts."""
        records: list[Record] = []
        if (self._last_diagnostics_s is None
                or t_s - self._last_diagnostics_s >= DIAGNOSTICS_INTERVAL_S - 1e-9):
            records.append(self.diagnostics(t_s, plausibility,
                                            framing() if framing is not None else None))
        if not self._no_fix_reported and t_s >= NO_FIX_REPORT_S and plausibility.dgps.used == 0:
            self._no_fix_reported = True
            records.append(event(t_s, "error", "gateway.no_fix", self.no_fix_reason(t_s, plausibility)))
        return records

    def diagnostics(self, t_s: float, plausibility: Plausibility,
                    framing: Mapping[str, Mapping[str, int]] | None = None) -> Record:
        """A /diagnostics record now (cumulative counts)."""
        self._last_diagnostics_s = t_s
        return Record("/diagnostics", t_s, {"sentences": self.summary(framing),
                                            "plausibility": plausibility.counts()})

    def finish(self, t_s: float, plausibility: Plausibility,
               framing: Mapping[str, Mapping[str, int]] | None = None
               ) -> tuple[list[Record], str | None]:
        """The run's last records (a final /diagnostics; gateway.no_fix if no fix was ever used)
        and the no-fix reason (None when the DGPS gave a usable fix)."""
        records = [self.diagnostics(t_s, plausibility, framing)]
        if plausibility.dgps.used:
            return records, None
        reason = self.no_fix_reason(t_s, plausibility)
        records.append(event(t_s, "error", "gateway.no_fix", reason))
        return records, reason

    def no_fix_reason(self, t_s: float, plausibility: Plausibility) -> str:
        """Why no DGPS fix was usable in the t_s seconds so far, from the counts."""
        parts = []
        refused = plausibility.dgps.refused
        if refused:
            kinds = Counter({reason: n for reason, n in refused.items() if reason != "quality"})
            kinds.update(plausibility.dgps.detail)
            steers = (f" (the mission steers on {plausibility.acceptance.usable_text()}: "
                      "[failsafe] fix_qualities)" if "quality" in refused else "")
            parts.append(f"{sum(refused.values())} GGA refused by plausibility: "
                         + ", ".join(f"{n} {kind}" for kind, n in kinds.most_common()) + steers)
        for source in SOURCES:
            counts = self.counts[source]
            gga = {kind: n for kind, n in counts["rejected"].items() if kind[2:5] == "GGA"}
            if gga:
                parts.append(f"{sum(gga.values())} GGA rejected on the {source} port ("
                             + ", ".join(f"{kind[7:]}: {n}" for kind, n in sorted(gga.items())) + ")")
            wrong = {kind: n for kind, n in counts["wrong_port"].items() if kind[2:5] == "GGA"}
            if wrong:
                parts.append(f"{sum(wrong.values())} GGA on the {source} port, which is not "
                             "configured for GGA (devices file 'sentences')")
        if not parts:
            heard = sum(sum(counter.values()) for counter in self.counts["dgps"].values())
            parts.append(f"no GGA received ({heard} lines heard on the dgps port)")
        return f"no usable DGPS fix in {t_s:.0f} s: " + "; ".join(parts)

