"""`hil log events`: what happened in a run, from its /events topic, as a table a person reads.

One row per /events record: time (s from the log's first message), level (debug … fatal), name,
message, and for the start of an alarm how long it held. Pairs are made by the one alarm name
(hil/base/alarm_names.py):

- the alarm matrix's raise ``alarm.<name>`` with the next ``alarm.<name>.cleared`` (hil/core/alarms.py);
- an observation made outside the step (a record named ``<name>`` with ``observed`` true) with the
  next record of that name with ``observed`` false (docs/log-contract.md, "Observations").

An alarm still raised at the log's end held "to the end" (``held_s`` is then measured to the log's
last message and ``cleared`` is false). Filters: a minimum level, and a shell-style pattern on the
name (``alarm.*``, ``*cross_track*``).
"""
from __future__ import annotations

import fnmatch
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

from mcap.reader import make_reader

from hil.core.alarms import OBSERVED_FIELD
from hil.log.mcaplog import check_complete, read_messages

EVENTS_TOPIC = "/events"
LEVEL_NAMES = {1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}
LEVELS = {name: level for level, name in LEVEL_NAMES.items()}
ALARM_PREFIX = "alarm."
CLEARED_SUFFIX = ".cleared"


@dataclass
class EventRow:
    """One /events record; ``held_s`` and ``cleared`` only on the start of an alarm or observation."""
    t_s: float
    level: str
    name: str
    message: str
    held_s: float | None = None
    cleared: bool | None = None


def alarm_key(name: str, message: dict) -> tuple[str, bool] | None:
    """(alarm name, True on a start / False on an end) of an /events record, or None for any
    other event: ``alarm.X`` / ``alarm.X.cleared`` of the matrix, ``X`` with ``observed`` of an
    observation (kept apart from the matrix's by the "observed:" prefix of the key)."""
    observed = message.get(OBSERVED_FIELD)
    if isinstance(observed, bool):
        return f"observed:{name}", observed
    if not name.startswith(ALARM_PREFIX):
        return None
    if name.endswith(CLEARED_SUFFIX):
        return name[len(ALARM_PREFIX):-len(CLEARED_SUFFIX)], False
    return name[len(ALARM_PREFIX):], True


def level_name(level: object) -> str:
    """foxglove.Log's level number as its name ("?" for a value outside 1..5)."""
    return LEVEL_NAMES.get(level, "?") if isinstance(level, int) else "?"


def _log_span_ns(path: Path) -> tuple[int | None, int | None]:
    """The log's first and last message times (ns) from its summary (None when it has none)."""
    try:
        with open(path, "rb") as stream:
            summary = make_reader(stream).get_summary()
    except Exception:  # a damaged summary: the rows are then timed from the first event
        return None, None
    statistics = summary.statistics if summary is not None else None
    if statistics is None or statistics.message_count == 0:
        return None, None
    return statistics.message_start_time, statistics.message_end_time


def read_events(path: str | Path) -> list[EventRow]:
    """Every /events record of a log, in time order, with how long each alarm held; LogError when
    the log is missing, cut short (the one message naming `hil log recover`) or not MCAP."""
    path = check_complete(path)
    start_ns, end_ns = _log_span_ns(path)
    raw = [(t_ns, message) for _topic, t_ns, message in read_messages(path, (EVENTS_TOPIC,))]
    if start_ns is None:
        start_ns = raw[0][0] if raw else 0
    if end_ns is None:
        end_ns = raw[-1][0] if raw else start_ns
    rows: list[EventRow] = []
    open_rows: dict[str, EventRow] = {}
    for t_ns, message in raw:
        name = str(message.get("name", ""))
        row = EventRow(round((t_ns - start_ns) / 1e9, 3), level_name(message.get("level")), name,
                       str(message.get("message", "")))
        key = alarm_key(name, message)
        if key is not None:
            alarm, starts = key
            if starts and alarm not in open_rows:
                open_rows[alarm] = row
            elif not starts and alarm in open_rows:
                began = open_rows.pop(alarm)
                began.held_s, began.cleared = round(row.t_s - began.t_s, 3), True
        rows.append(row)
    for row in open_rows.values():  # still raised when the log ends
        row.held_s, row.cleared = round((end_ns - start_ns) / 1e9 - row.t_s, 3), False
    return rows


def select(rows: list[EventRow], level: str | None = None, pattern: str | None = None
           ) -> list[EventRow]:
    """The rows at ``level`` or above whose name matches the shell-style ``pattern``."""
    floor = LEVELS[level] if level else 0
    return [row for row in rows if LEVELS.get(row.level, 0) >= floor
            and (pattern is None or fnmatch.fnmatchcase(row.name, pattern))]


def count_events(rows: list[EventRow]) -> dict:
    """What `hil log info` says of the events: the count at each level and the alarms raised (by
    the matrix, ``alarm.<name>``: how many times each)."""
    raised = Counter(row.name[len(ALARM_PREFIX):] for row in rows
                     if row.name.startswith(ALARM_PREFIX) and not row.name.endswith(CLEARED_SUFFIX))
    by_level = Counter(row.level for row in rows)
    return {"total": len(rows),
            "by_level": {name: by_level[name] for name in LEVELS if by_level[name]},
            "alarms_raised": sum(raised.values()), "alarms": dict(raised)}


def held_text(row: EventRow) -> str:
    if row.held_s is None:
        return ""
    return f"{row.held_s:.1f} s" + ("" if row.cleared else " (to the end)")


def format_events(rows: list[EventRow], path: str | Path) -> str:
    """The table of `hil log events`: time, level, name, held, message (the last column runs on)."""
    if not rows:
        return f"{path}: no events match"
    name_width = max(max(len(row.name) for row in rows), 4)
    lines = [f"{'t s':>9}  {'level':7}  {'name':{name_width}}  {'held':>16}  message"]
    for row in rows:
        lines.append(f"{row.t_s:9.2f}  {row.level:7}  {row.name:{name_width}}  {held_text(row):>16}  "
                     f"{row.message}")
    return "\n".join(lines)


def events_json(rows: list[EventRow]) -> list[dict]:
    return [asdict(row) for row in rows]

