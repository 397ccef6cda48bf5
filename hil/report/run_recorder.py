"""A run's report from the records it logs, kept as it goes: the RunData that reading the log back
(:func:`hil.report.run_report.load_run`) would give, without reading it back.

A :class:`RunRecorder` stands between a run and its log writer (:meth:`RunRecorder.writer` wraps
any of hil.run.lockstep's LogWriters): every record goes on to the log as before, and of the
report's topics (run_report.INDEX_TOPICS) it keeps the numeric fields, as rows of values in small
lists folded into float arrays every BLOCK_ROWS rows, and the events. The tick and the step are
not touched; the cost on the loop is one dictionary look-up per record and one tuple per kept one.

The same numbers as the log's, bit for bit (tests/test_run_recorder.py reads a run's log back and
compares): a record's log time is the writer's (epoch_ns + round(t_s · 1e9), integer ns); the
fields are those of the topic's first message that JSON gives back as numbers or null; a value the
log writes as null (None, NaN, ±infinity) is NaN; the rows of a topic are in log-time order, ties in
the order written, as the writer puts them in the file. (A record later than the writer's reorder
window is written at the last written log time; lockstep never makes one.)
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from hil.core.records import Record
from hil.report.run_report import INDEX_TOPICS, RunData

BLOCK_ROWS = 4096
"""Rows of a topic held as Python tuples before they are folded into one float array (a 15-minute
run's report then costs its floats, 8 bytes each, not a Python object per value)."""
_NUMERIC = (int, float, bool, np.number, np.bool_)
"""What the log's JSON gives back as a number (or bool), numpy scalars included."""


class _TopicRows:
    """One topic's log times and numeric fields, in the order written."""

    def __init__(self, message: dict[str, Any]) -> None:
        self.names = tuple(k for k, v in message.items() if v is None or isinstance(v, _NUMERIC))
        self.t_s: list[float] = []
        self.rows: list[tuple] = []
        self.blocks: list[np.ndarray] = []

    def add(self, t_s: float, message: dict[str, Any]) -> None:
        self.t_s.append(t_s)
        self.rows.append(tuple(map(message.get, self.names)))
        if len(self.rows) >= BLOCK_ROWS:
            self._fold()

    def _fold(self) -> None:
        if self.rows:  # None → NaN; bools, ints and numpy scalars → float64
            self.blocks.append(np.array(self.rows, dtype=float).reshape(len(self.rows), len(self.names)))
            self.rows = []

    def log_times_ns(self, epoch_ns: int) -> list[int]:
        return [epoch_ns + round(t_s * 1e9) for t_s in self.t_s]

    def columns(self, order: list[int], times_ns: list[int], t0_ns: int) -> dict[str, np.ndarray]:
        """The topic's columns in log-time order (``order``), "t_s" seconds from t0_ns."""
        self._fold()
        values = (np.concatenate(self.blocks) if self.blocks
                  else np.empty((0, len(self.names))))[order]
        values[~np.isfinite(values)] = np.nan  # the log's JSON has no NaN or infinity: null
        columns = {"t_s": np.array([(times_ns[i] - t0_ns) * 1e-9 for i in order])}
        columns.update((name, values[:, k].copy()) for k, name in enumerate(self.names))
        return columns


class RunRecorder:
    """Keeps what a run report needs of the records a run writes (see the module)."""

    def __init__(self) -> None:
        self.path: Path | None = None
        self.metadata: dict[str, dict[str, str]] = {}
        self.epoch_ns = 0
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
        """Keep the report's part of records (any others pass)."""
        topics = self._topics
        for record in records:
            topic = record.topic
            if topic not in topics:
                continue
            message = record.message
            if topic == "/events":
                self._events.append((record.t_s, message.get("level", 0), message.get("name", ""),
                                     message.get("message", "")))
                continue
            rows = topics[topic]
            if rows is None:
                rows = topics[topic] = _TopicRows(message)
            rows.add(record.t_s, message)

    def run_data(self, route: Any = None) -> RunData:
        """What load_run would read from the log written (a LogError when it has no /control);
        route: the Route sailed, for the figures (None: read from the metadata's mission)."""
        from hil.log.mcaplog import LogError

        if self.path is None or self._topics["/control"] is None:
            raise LogError(f"{self.path}: no /control messages; not a log of a gateway run")
        run = RunData(path=self.path, metadata=self.metadata, route=route)
        control = self._topics["/control"]
        t0_ns = min(control.log_times_ns(self.epoch_ns))
        for topic, rows in self._topics.items():
            if rows is None:
                continue
            times_ns = rows.log_times_ns(self.epoch_ns)
            order = sorted(range(len(times_ns)), key=times_ns.__getitem__)  # stable: ties as written
            run.signals[topic] = rows.columns(order, times_ns, t0_ns)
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
