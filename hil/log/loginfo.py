"""`hil log info`: what an MCAP log holds, without decoding a message: topics, message counts,
rates, duration, gaps, software version and mission. And the progress bar of long scans and replays.

Per topic: count, first and last log time, mean rate = (count − 1) / (last − first) (Hz), the median
and largest interval between consecutive messages (s), and its gaps: intervals longer than
``GAP_FACTOR`` times the topic's median interval and at least ``MIN_GAP_S``. Event-driven topics
(/events, /route) have no regular rate and get no gaps. Times are log times (ns since the epoch), reported
in seconds from the log's first message.

A file that does not end with the MCAP magic was cut short (a crash, a full disk, a copy in
progress): it is refused with one line saying so and naming `hil log recover`, before the mcap
library is asked to seek a footer that is not there (hil.log.mcaplog's ``check_complete``, the one check of
every command that reads a log, re-exported here: the mcap reader's failures are put to it too).
A valid MCAP file that is not one of ours (no mission metadata) is still described;
``gateway_log`` is then false.
"""
from __future__ import annotations

import sys
import time
from array import array
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np
from mcap.reader import make_reader

from hil.log.events import EVENTS_TOPIC, EventRow, count_events, level_name
from hil.log.json_message import decode_message
from hil.log.mcaplog import MCAP_MAGIC, LogError, check_complete, truncated_message  # noqa: F401

GAP_FACTOR = 5.0
MIN_GAP_S = 0.5
MAX_GAPS_LISTED = 10
EVENT_TOPICS = frozenset({"/events", "/route"})  # /route: at the start and on a leg change

Progress = Callable[[int, int], None]
"""progress(done, total): called now and then during a long scan or replay."""


class ProgressBar:
    """A one-line text progress bar on a terminal stream (stderr by default), redrawn at most every
    ``min_interval_s``; silent when the stream is not a terminal unless ``force``. Call it as a
    :data:`Progress` callback; :meth:`close` ends the line."""

    def __init__(self, label: str, stream: TextIO | None = None, width: int = 30,
                 min_interval_s: float = 0.2, force: bool = False) -> None:
        self.label, self.width, self.min_interval_s = label, width, min_interval_s
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = force or self.stream.isatty()
        self._start_s = time.monotonic()
        self._last_draw_s = -float("inf")
        self._drawn = False

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if not self.enabled or (now - self._last_draw_s < self.min_interval_s and done < total):
            return
        self._last_draw_s = now
        fraction = min(max(done / total, 0.0), 1.0) if total > 0 else 0.0
        filled = round(fraction * self.width)
        elapsed = now - self._start_s
        eta = f", {elapsed * (1 - fraction) / fraction:5.1f} s left" if 0 < fraction < 1 else ""
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{100 * fraction:5.1f} %{eta}   ")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


@dataclass
class TopicInfo:
    topic: str
    schema: str
    count: int
    first_s: float
    last_s: float
    rate_hz: float | None
    median_interval_s: float | None
    max_interval_s: float | None
    gaps: list[dict[str, float]] = field(default_factory=list)
    gaps_total: int = 0


@dataclass
class LogInfo:
    log: str
    size_bytes: int
    gateway_log: bool
    messages: int
    start_ns: int | None
    end_ns: int | None
    duration_s: float
    software: dict[str, str]
    mission: dict[str, str]
    run: dict[str, str]
    topics: list[TopicInfo]
    scan_seconds: float
    events: dict = field(default_factory=dict)

    def to_json_dict(self) -> dict:
        out = asdict(self)
        out["mission"] = {k: v for k, v in self.mission.items() if k != "toml"}
        return out


def _topic_info(topic: str, schema: str, times_ns: np.ndarray, start_ns: int) -> TopicInfo:
    times_ns = np.sort(times_ns)
    first_s, last_s = (times_ns[0] - start_ns) / 1e9, (times_ns[-1] - start_ns) / 1e9
    info = TopicInfo(topic, schema, int(times_ns.size), float(first_s), float(last_s),
                     None, None, None)
    if times_ns.size < 2:
        return info
    intervals_s = np.diff(times_ns) / 1e9
    span_s = float(last_s - first_s)
    info.rate_hz = (times_ns.size - 1) / span_s if span_s > 0 else None
    info.median_interval_s = float(np.median(intervals_s))
    info.max_interval_s = float(intervals_s.max())
    if topic in EVENT_TOPICS or times_ns.size < 10:
        return info
    threshold_s = max(GAP_FACTOR * info.median_interval_s, MIN_GAP_S)
    where = np.flatnonzero(intervals_s > threshold_s)
    info.gaps_total = int(where.size)
    longest = where[np.argsort(intervals_s[where])[::-1][:MAX_GAPS_LISTED]]
    info.gaps = [{"start_s": float((times_ns[i] - start_ns) / 1e9),
                  "duration_s": float(intervals_s[i])} for i in np.sort(longest)]
    return info


def log_info(path: str | Path, progress: Progress | None = None) -> LogInfo:
    """Scan a log (message headers only, no decoding) and describe it; LogError if unreadable."""
    path = check_complete(path)
    wall_start = time.perf_counter()
    times: dict[int, array] = {}
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            total = summary.statistics.message_count if summary and summary.statistics else 0
            metadata = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
            channels: dict[int, tuple[str, str]] = {}
            done = 0
            events: list[EventRow] = []
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if channel.id not in channels:
                    channels[channel.id] = (channel.topic, schema.name if schema else "")
                    times[channel.id] = array("q")
                times[channel.id].append(message.log_time)
                if channel.topic == EVENTS_TOPIC:  # the only topic decoded: its levels and names
                    body = decode_message(message.data)
                    events.append(EventRow(0.0, level_name(body.get("level")),
                                           str(body.get("name", "")), ""))
                done += 1
                if progress is not None and done % 20000 == 0:
                    progress(done, total)
    except Exception as exc:  # the mcap library raises many kinds on damaged files
        raise LogError(f"{path}: not a readable MCAP log ({type(exc).__name__}: {exc})") from None
    if progress is not None:
        progress(done, max(total, done))
    arrays = {cid: np.frombuffer(t, dtype=np.int64) for cid, t in times.items()}
    start_ns = min((int(a.min()) for a in arrays.values()), default=None)
    end_ns = max((int(a.max()) for a in arrays.values()), default=None)
    topics = sorted((_topic_info(channels[cid][0], channels[cid][1], a, start_ns)
                     for cid, a in arrays.items()), key=lambda info: info.topic)
    return LogInfo(
        log=str(path), size_bytes=path.stat().st_size, gateway_log="mission" in metadata,
        messages=done, start_ns=start_ns, end_ns=end_ns,
        duration_s=(end_ns - start_ns) / 1e9 if start_ns is not None else 0.0,
        software=metadata.get("software", {}), mission=metadata.get("mission", {}),
        run=metadata.get("run", {}), topics=topics, scan_seconds=time.perf_counter() - wall_start,
        events=count_events(events))


def events_line(info: LogInfo) -> str:
    """The events of the log counted: by level, and the alarms raised (each name and how often)."""
    counts = info.events
    if not counts.get("total"):
        return "events: none"
    levels = ", ".join(f"{n} {level}" for level, n in counts["by_level"].items())
    alarms = ", ".join(f"{name}{f' x{n}' if n > 1 else ''}" for name, n in counts["alarms"].items())
    return (f"events: {counts['total']} ({levels}); alarms raised: {counts['alarms_raised']}"
            + (f" ({alarms})" if alarms else "") + f"; the list: hil log events {info.log}")


def format_log_info(info: LogInfo) -> str:
    """The human-readable `hil log info` text."""
    mission, software = info.mission, info.software
    lines = [f"log: {info.log} ({info.size_bytes / 1e6:.1f} MB, {info.messages} messages, "
             f"{info.duration_s:.1f} s)"]
    if info.gateway_log:
        lines.append(f"mission {mission.get('name', '?')} ({mission.get('source_path') or 'no path'}), "
                     f"controller {mission.get('controller', '?')}, estimator "
                     f"{mission.get('estimator', '?')}, {mission.get('legs_total', '?')} legs, "
                     f"{mission.get('rate_hz', '?')} Hz; run mode {info.run.get('mode', '?')}")
    else:
        lines.append("not a log of this gateway (no mission metadata)")
    if software:
        lines.append(f"software {software.get('name', '?')} {software.get('version', '?')}, "
                     f"Python {software.get('python', '?')}")
    lines += ["", f"{'topic':20}{'count':>8}{'rate Hz':>9}{'first s':>9}{'last s':>9}"
                  f"{'max gap s':>11}{'gaps':>6}"]
    for t in info.topics:
        rate = f"{t.rate_hz:9.2f}" if t.rate_hz is not None else f"{'-':>9}"
        longest = f"{t.max_interval_s:11.3f}" if t.max_interval_s is not None else f"{'-':>11}"
        lines.append(f"{t.topic:20}{t.count:8d}{rate}{t.first_s:9.1f}{t.last_s:9.1f}{longest}"
                     f"{t.gaps_total:6d}")
    lines += ["", events_line(info)]
    for t in info.topics:
        for gap in t.gaps:
            lines.append(f"gap: {t.topic} silent for {gap['duration_s']:.2f} s from "
                         f"{gap['start_s']:.2f} s")
    return "\n".join(lines)
