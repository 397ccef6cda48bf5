"""What the gateway would make of a raw NMEA capture (``hil nmea check``), before a trial.

A capture is the bytes a receiver sends (``cat /dev/ttyUSB0 > capture.nmea``): any line ends,
binary mixed in. It goes through the gateway's own line splitter (:class:`drivers.lines.LineSplitter`,
the framing of the line reader), intake (:class:`hil.run.intake.Intake`: decoder and port roles)
and the plausibility grading that needs no route (:func:`hil.core.plausibility.not_usable`:
GGA quality, THS mode, by the defaults of :mod:`hil.base.fix_quality`). The operating area and
the innovation gates need a mission and the boat's history, so they are not applied.

The report (:func:`check_capture`), also the JSON object of ``hil nmea check --json``:

- ``lines``: lines the splitter framed (a start character to a line end) and handed on;
- ``sentences``: ``valid`` (checksum right, either hex case), ``bad_checksum``, ``no_checksum``,
  ``non_nmea`` (runs of bytes outside any sentence, overlong lines, framed lines that are not
  printable NMEA);
- ``by_type``: valid sentences per header ("GPGGA", "GPGSV", "AIVDM", "PGRME", ...);
- ``samples``: what the gateway would use: ``fix`` (GGA), ``course`` (RMC), ``sigma`` (GST),
  ``heading`` (HDT, THS; the step drops an HDT that repeats a THS of the same instant),
  ``rate_of_turn`` (ROT);
- ``not_used``: every other framed line, by reason (the decoder's, "not needed by the gateway",
  "wrong port", a quality or mode that does not steer: "quality 1 (GPS)"); samples + not_used
  add up to lines;
- ``fix_bounds`` (lat/lon min/max, degrees) of the fixes used, ``heading_bounds`` (min/max, degrees
  in (−180, 180]) of the headings used, or null.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from pathlib import Path

from drivers.lines import LineSplitter
from drivers.nmea import CHECKSUM_REASONS, FRAME_REASONS, SENTENCE_TYPES
from hil.base.fix_quality import DEFAULT_ACCEPTANCE
from hil.base.samples import CourseSpeed, Heading, PositionFix, PositionSigma, RateOfTurn, SensorInvalid
from hil.core.plausibility import not_usable
from hil.run.intake import Intake

CHUNK_BYTES = 4096
SAMPLE_KINDS = ((PositionFix, "fix"), (CourseSpeed, "course"), (PositionSigma, "sigma"),
                (Heading, "heading"), (RateOfTurn, "rate_of_turn"))
NOT_NEEDED = "not needed by the gateway"
WRONG_PORT = "wrong port"


def check_capture(chunks: Iterable[bytes], roles: Iterable[str] = SENTENCE_TYPES) -> dict:
    """The report of a capture's bytes (any chunking) read as one port with these roles."""
    splitter = LineSplitter()
    intake = Intake({"dgps": tuple(roles)})
    tally = _SampleTally()

    def take(lines: list[bytes]) -> None:
        for line in lines:
            tally.take(intake.receive("dgps", 0.0, line)[0])

    for chunk in chunks:
        take(splitter.feed(chunk))
    take(splitter.feed(b"\n"))  # the end of the file ends its last line
    by_type = _count_by_type(intake.counts["dgps"], tally.not_used)
    decoder = intake.decoders["dgps"].counts
    framing_rejected = sum(decoder[reason] for reason in FRAME_REASONS)
    checksum_rejected = sum(decoder[reason] for reason in CHECKSUM_REASONS)
    return {
        "lines": splitter.counts["lines"],
        "sentences": {"valid": splitter.counts["lines"] - framing_rejected - checksum_rejected,
                      "bad_checksum": decoder["bad checksum"],
                      "no_checksum": decoder["no checksum"],
                      "non_nmea": (splitter.counts["garbage"] + splitter.counts["overlong"]
                                   + framing_rejected)},
        "by_type": dict(sorted(by_type.items())),
        "samples": dict(tally.samples),
        "not_used": dict(tally.not_used.most_common()),
        "fix_bounds": ({"lat_min_deg": min(tally.lats), "lat_max_deg": max(tally.lats),
                        "lon_min_deg": min(tally.lons), "lon_max_deg": max(tally.lons)}
                       if tally.lats else None),
        "heading_bounds": ({"min_deg": min(tally.headings), "max_deg": max(tally.headings)}
                           if tally.headings else None),
    }


class _SampleTally:
    """The samples the gateway would use, by kind; those it would not, by reason; and the
    positions (deg) and headings (deg) of those used."""

    def __init__(self) -> None:
        self.samples: Counter[str] = Counter({kind: 0 for _, kind in SAMPLE_KINDS})
        self.not_used: Counter[str] = Counter()
        self.lats: list[float] = []
        self.lons: list[float] = []
        self.headings: list[float] = []

    def take(self, sample) -> None:
        if sample is None or isinstance(sample, SensorInvalid):
            return  # a sensor's own "no fix"/"invalid" is counted among the rejected (_count_by_type)
        problem = not_usable(sample, DEFAULT_ACCEPTANCE)
        if problem is not None:
            self.not_used[problem] += 1
            return
        self.samples[next(kind for cls, kind in SAMPLE_KINDS if isinstance(sample, cls))] += 1
        if isinstance(sample, PositionFix):
            self.lats.append(sample.lat_deg)
            self.lons.append(sample.lon_deg)
        elif isinstance(sample, Heading):
            self.headings.append(sample.heading_deg)


def _count_by_type(counts: dict, not_used: Counter[str]) -> Counter[str]:
    """Valid sentences per header from the intake's counts of the port; the lines it rejected or
    did not need are added to not_used, by reason."""
    by_type: Counter[str] = Counter()
    for category in ("used", "unused", "wrong_port"):
        by_type.update(counts[category])
    for kind, n in counts["rejected"].items():
        sentence, _, reason = kind.partition(": ")
        if reason:
            by_type[sentence] += n
            not_used[reason] += n
        else:
            not_used[kind] += n
    not_used.update({reason: n for reason, n in counts["non_nmea"].items()})
    if counts["unused"]:
        not_used[NOT_NEEDED] += sum(counts["unused"].values())
    if counts["wrong_port"]:
        not_used[WRONG_PORT] += sum(counts["wrong_port"].values())
    return by_type


def read_chunks(path: Path) -> Iterable[bytes]:
    """The file's bytes in chunks (OSError if it cannot be read)."""
    with open(path, "rb") as stream:
        while chunk := stream.read(CHUNK_BYTES):
            yield chunk


def format_check(path: str, report: dict, port: str | None) -> str:
    """The report in words, ending with what the capture is good for."""
    s = report["sentences"]
    samples = report["samples"]
    lines = [f"{path}: {report['lines']} lines: {s['valid']} valid NMEA, {s['bad_checksum']} bad "
             f"checksum, {s['no_checksum']} without checksum; {s['non_nmea']} non-NMEA runs/lines",
             "by type: " + (", ".join(f"{name} {n}" for name, n in report["by_type"].items())
                            or "none"),
             f"the gateway would use{'' if port is None else ' on the ' + port + ' port'}: "
             f"{samples['fix']} fixes, {samples['course']} courses, {samples['sigma']} sigmas, "
             f"{samples['heading']} headings, {samples['rate_of_turn']} rates of turn",
             "not used: " + (", ".join(f"{n} {reason}" for reason, n in report["not_used"].items())
                             or "nothing")]
    bounds = report["fix_bounds"]
    if bounds is not None:
        lines.append(f"fixes within lat {bounds['lat_min_deg']:.6f}..{bounds['lat_max_deg']:.6f}, "
                     f"lon {bounds['lon_min_deg']:.6f}..{bounds['lon_max_deg']:.6f} deg")
    heading = report["heading_bounds"]
    if heading is not None:
        lines.append(f"headings within {heading['min_deg']:.1f}..{heading['max_deg']:.1f} deg")
    if samples["fix"] == 0 and samples["heading"] == 0:
        lines.append("verdict: nothing here the gateway can steer on (no usable fix or heading)")
    else:
        roles = [name for name, key in (("DGPS", "fix"), ("heading sensor", "heading"))
                 if samples[key]]
        lines.append(f"verdict: usable as {' and '.join(roles)}")
    return "\n".join(lines)
