"""A run's report from the records it logs, kept as it goes: the RunData that reading the log back
(:func:`hil.report.run_report.load_run`) would give, without reading it back.

A :class:`RunRecorder` stands between a run and its log writer (:meth:`RunRecorder.writer` wraps
any of hil.run.lockstep's LogWriters): every record goes on to the log as before, and of the
report's topics (run_report.INDEX_TOPICS) it keeps the time and the numeric fields, flat in a list
folded into a float array every BLOCK_ROWS rows, and the events. The tick and the step are not
touched: the recorder sits where the loop hands a tick's records to its log (one call a tick), and
costs it one dictionary look-up per record and an itemgetter per kept one (about 2 µs a tick of
some 180 µs on this machine, idle).

Where the loop hands records to the log in another way than write_record / write_records (a new
writer interface), the wrapper has no such method and the run fails at once, rather than a report
missing records: tests/test_run_recorder.py compares the two on real runs.

The same numbers as the log's, bit for bit (tests/test_run_recorder.py reads a run's log back and
compares): a record's log time is the writer's (epoch_ns + round(t_s · 1e9), integer ns); the
fields are those of the topic's first message that JSON gives back as numbers or null; a value the
log writes as null (None, NaN, ±infinity) is NaN; the rows of a topic are in log-time order, ties in
the order written, as the writer puts them in the file. (A record later than the writer's reorder
window is written at the last written log time; lockstep never makes one.)
"""
from __future__ import annotations

import operator
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from hil.core.records import Record
from hil.report.run_report import INDEX_TOPICS, RunData

BLOCK_ROWS = 4096
"""Rows of a topic held as Python floats before they are folded into one float array (a 15-minute
run's report then costs its floats, 8 bytes each, not a Python object per value)."""
_NOT_KEPT = object()
"""What RunRecorder._topics.get gives for a topic the report does not read."""
_NUMERIC = (int, float, bool, np.number, np.bool_)
"""What the log's JSON gives back as a number (or bool), numpy scalars included."""


def _getter(names: tuple[str, ...]) -> Callable[[dict[str, Any]], tuple]:
    """The values of names in a message, as a tuple (KeyError when one is missing): itemgetter,
    five times faster than a get per field, and always a tuple."""
    if len(names) > 1:
        return operator.itemgetter(*names)
    return lambda message: tuple(message[name] for name in names)


class _TopicRows:
    """One topic's records as rows (t_s, the numeric fields...), flat in a list and folded into a
    float array every BLOCK_ROWS rows, in the order written."""

    def __init__(self, message: dict[str, Any]) -> None:
        self.names = tuple(k for k, v in message.items() if v is None or isinstance(v, _NUMERIC))
        self.values = _getter(self.names)
        self.width = len(self.names) + 1
        self.fold_at = BLOCK_ROWS * self.width
        self.flat: list[Any] = []
        self.blocks: list[np.ndarray] = []

    def fold(self) -> None:
        """The rows held in the list into one more float array (None → NaN; bools, ints and numpy
        scalars → float64)."""
        if self.flat:
            self.blocks.append(np.array(self.flat, dtype=float).reshape(-1, self.width))
            self.flat = []

    def columns(self, epoch_ns: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(the log times, ns, in log-time order; the columns in that order, "t_s" still to come).
        A log time is the writer's: epoch_ns + round(t_s · 1e9) (rint: the same half-even rounding
        of the same product)."""
        self.fold()
        table = np.concatenate(self.blocks) if self.blocks else np.empty((0, self.width))
        times_ns = epoch_ns + np.rint(table[:, 0] * 1e9).astype(np.int64)
        order = np.argsort(times_ns, kind="stable")  # ties in the order written, as in the file
        values = table[order, 1:]
        values[~np.isfinite(values)] = np.nan  # the log's JSON has no NaN or infinity: null
        return times_ns[order], {name: values[:, k].copy() for k, name in enumerate(self.names)}


class RunRecorder:
    """Keeps what a run report needs of the records a run writes (see the module)."""

    def __init__(self) -> None:
        self.path: Path | None = None
        self.metadata: dict[str, dict[str, str]] = {}
        self.epoch_ns = 0
        # a topic's rows, None until its first record; /events stays None (its records go to _events)
        self._topics: dict[str, _TopicRows | None] = dict.fromkeys(INDEX_TOPICS)
        self._events: list[tuple[float, int, str, str]] = []   # (t_s, level, name, message)

    def writer(self, log_writer: Callable[..., Any]) -> Callable[..., Any]:
        """A LogWriter (hil.run.lockstep.LogWriter) that opens log_writer's log and records into
        this recorder everything written to it."""
        def open_log(path: str | Path, metadata: dict[str, dict[str, str]], epoch_ns: int
                     ) -> _RecordingLog:
            self.path, self.epoch_ns = Path(path), epoch_ns
            self.metadata = {name: dict(record) for name, record in (metadata or {}).items()}
            return _RecordingLog(log_writer(path, metadata, epoch_ns), self)
        return open_log

    def keep(self, records: Iterable[Record]) -> None:
        """Keep the report's part of records (any others pass). Called once a tick: the per-record
        work is inlined here (one dictionary look-up for a record not kept)."""
        topics = self._topics
        for record in records:
            rows = topics.get(record.topic, _NOT_KEPT)
            if rows is _NOT_KEPT:
                continue
            if rows is None:
                rows = self._first(record)
                if rows is None:
                    continue
            flat = rows.flat
            flat.append(record.t_s)
            try:
                flat.extend(rows.values(record.message))
            except KeyError:  # a field missing from this message: null in the log, NaN here
                flat.extend(map(record.message.get, rows.names))
            if len(flat) >= rows.fold_at:
                rows.fold()

    def _first(self, record: Record) -> _TopicRows | None:
        """The rows of a record's topic, made at its first record (None: /events, kept apart)."""
        if record.topic == "/events":
            message = record.message
            self._events.append((record.t_s, message.get("level", 0), message.get("name", ""),
                                 message.get("message", "")))
            return None
        rows = self._topics[record.topic] = _TopicRows(record.message)
        return rows

    def run_data(self, route: Any = None) -> RunData:
        """What load_run would read from the log written (a LogError when it has no /control);
        route: the Route sailed, for the figures (None: read from the metadata's mission)."""
        from hil.log.mcaplog import LogError

        if self.path is None or self._topics["/control"] is None:
            raise LogError(f"{self.path}: no /control messages; not a log of a gateway run")
        run = RunData(path=self.path, metadata=self.metadata, route=route)
        tables = {topic: rows.columns(self.epoch_ns) for topic, rows in self._topics.items()
                  if rows is not None}  # None: never written, or /events
        t0_ns = int(tables["/control"][0][0])
        for topic, (times_ns, columns) in tables.items():
            run.signals[topic] = {"t_s": (times_ns - t0_ns) * 1e-9, **columns}
        events = sorted(((self.epoch_ns + round(t_s * 1e9), level, name, text)
                         for t_s, level, name, text in self._events), key=lambda e: e[0])
        run.events = [((t_ns - t0_ns) * 1e-9, name, text) for t_ns, _, name, text in events]
        run.event_levels = [level for _, level, _, _ in events]
        return run


class _RecordingLog:
    """A log writer's writing interface that also hands each record to a RunRecorder."""

    def __init__(self, log: Any, recorder: RunRecorder) -> None:
        self._context, self._recorder = log, recorder
        self._log = log

    def __enter__(self) -> _RecordingLog:
        self._log = self._context.__enter__()
        return self

    def __exit__(self, *exc_info: Any) -> Any:
        return self._context.__exit__(*exc_info)

    def write_record(self, record: Record) -> None:
        self._log.write_record(record)
        self._recorder.keep((record,))

    def write_records(self, records: list[Record]) -> None:
        self._log.write_records(records)
        self._recorder.keep(records)
