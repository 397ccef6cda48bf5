"""Writing and reading the gateway's MCAP logs (see hil/log/contract.py for the topics).

Writer: one channel per topic, registered on first use with the contract's schema; messages are JSON.
Reader: an iterator of (topic, log_time_ns, message dict) for the topics asked, with a clear
LogError for files that are not readable MCAP logs of ours.
"""
from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, BinaryIO

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from hil.log.contract import foxglove_time, schema_for, stamped
from hil.core.records import Record

_encode = json.JSONEncoder(separators=(",", ":"), check_circular=False).encode


class LogError(Exception):
    """A log that cannot be read as asked; the message names the file and what is wrong."""


class McapLog:
    """An MCAP log opened for writing; use as a context manager so the summary is always written."""

    def __init__(self, path: str | Path, metadata: dict[str, dict[str, str]] | None = None,
                 epoch_ns: int = 0) -> None:
        """epoch_ns: the epoch time of t_s = 0 on the run's clock, for write_record."""
        self.path = Path(path)
        self.epoch_ns = epoch_ns
        self._stamped_topics: set[str] = set()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream: BinaryIO = open(self.path, "wb")
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="bluelady-hil")
        self._channels: dict[str, int] = {}
        self._schemas: dict[bytes, int] = {}  # one schema record per schema, shared by its topics
        self._sequence = 0
        self.messages_written = 0
        for name, data in (metadata or {}).items():
            self._writer.add_metadata(name, data)
        self._closed = False

    def _channel(self, topic: str) -> int:
        channel = self._channels.get(topic)
        if channel is None:
            schema = schema_for(topic)
            data = json.dumps(schema).encode()
            schema_id = self._schemas.get(data)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=schema.get("title", topic), encoding="jsonschema", data=data)
                self._schemas[data] = schema_id
            channel = self._writer.register_channel(topic=topic, message_encoding="json",
                                                    schema_id=schema_id)
            self._channels[topic] = channel
            if stamped(schema):
                self._stamped_topics.add(topic)
        return channel

    def write(self, topic: str, log_time_ns: int, message: dict[str, Any]) -> None:
        """Append one message; log_time_ns is when the value was produced (ns since the epoch)."""
        self._sequence += 1
        self._writer.add_message(self._channel(topic), log_time=log_time_ns,
                                 data=_encode(message).encode(),
                                 publish_time=log_time_ns, sequence=self._sequence)
        self.messages_written += 1

    def write_record(self, record: Record) -> None:
        """Append a gateway record, mapping its run-clock time to epoch nanoseconds."""
        log_time_ns = self.epoch_ns + round(record.t_s * 1e9)
        message = record.message
        self._channel(record.topic)
        if record.topic in self._stamped_topics:
            message = {"timestamp": foxglove_time(log_time_ns), **message}
        self.write(record.topic, log_time_ns, message)

    def write_records(self, records: Iterable[Record]) -> None:
        for record in records:
            self.write_record(record)

    def close(self) -> None:
        """Finish the file (summary, index, footer). Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._stream.close()

    def __enter__(self) -> "McapLog":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _unreadable(path: Path, exc: BaseException) -> LogError:
    """The one message for a file the mcap library cannot read (truncated, foreign, not MCAP)."""
    if isinstance(exc, FileNotFoundError):
        return LogError(f"{path}: no such file")
    if isinstance(exc, IsADirectoryError):
        return LogError(f"{path}: is a directory, not an MCAP log")
    return LogError(f"{path}: not a readable MCAP log ({type(exc).__name__}: {exc})")


def iter_log(path: str | Path, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, int, int, dict[str, Any]]]:
    """(topic, log_time_ns, sequence, message) in log-time order for the given topics (all when None).

    Any failure of the file itself (missing, truncated, foreign, not JSON) is a LogError."""
    path = Path(path)
    wanted = list(topics) if topics is not None else None
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            for _schema, channel, message in reader.iter_messages(topics=wanted, log_time_order=True):
                if channel.message_encoding != "json":
                    raise LogError(f"{path}: topic {channel.topic} is not JSON-encoded "
                                   f"({channel.message_encoding!r}); not a log of this gateway")
                yield channel.topic, message.log_time, message.sequence, json.loads(message.data)
    except LogError:
        raise
    except Exception as exc:  # the mcap library raises struct.error, McapError, EOFError ... on bad files
        raise _unreadable(path, exc) from None


def read_messages(path: str | Path, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, log_time_ns, message) in log-time order for the given topics (all when None)."""
    for topic, log_time_ns, _sequence, message in iter_log(path, topics):
        yield topic, log_time_ns, message


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """All metadata records of a log, by name."""
    path = Path(path)
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            return {record.name: dict(record.metadata) for record in reader.iter_metadata()}
    except Exception as exc:  # see iter_log
        raise _unreadable(path, exc) from None
