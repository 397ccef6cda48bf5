"""Writing and reading the gateway's MCAP logs (see hil/log/contract.py for the topics).

Writer: one channel per topic, registered on first use with the contract's schema; messages are JSON.
Durability (a log that survives kill -9, docs/log-contract.md): messages reach the file in
non-decreasing log time, and at most about one second of them is only in memory at any moment:

- a message is held in a sort buffer until a message ``reorder_window_s`` newer in log time has
  arrived, then written in log-time order (ties in arrival order), so records stamped a little in
  the past (a step's records at their sample times, after the interval's raw sentences) still land
  in order. One arriving later than the window allows is written at the last written log time
  with its own time kept as ``publish_time``, and counted (``late_messages``);
- a chunk is closed (compressed, written with its message index, the file flushed to the OS) as
  soon as it spans ``chunk_s`` of log time, so a killed writer leaves every chunk but the open one;
- the file is fsync'ed after a chunk when ``fsync_period_s`` has passed on the monotonic clock
  since the last fsync (0: after every chunk), against power loss rather than a killed process.

In log time, at most ``reorder_window_s + chunk_s`` (defaults 0.3 + 0.5 s) of messages is unwritten;
a writer that idles calls :meth:`McapLog.flush` (hil/run/realtime.py does after 0.25 s). ``hil log
recover`` (hil/log/recover.py) rebuilds the index of a file cut short.
Reader: an iterator of (topic, log_time_ns, message dict) for the topics asked, with a clear
LogError for files that are not readable MCAP logs of ours.
"""
from __future__ import annotations

import json
import os
import time
from bisect import bisect_right, insort
from collections.abc import Iterable, Iterator, Sequence
from operator import itemgetter
from pathlib import Path
from typing import Any, BinaryIO

from mcap.reader import make_reader

from hil.core.records import Record
from hil.log.contract import foxglove_time, schema_for, stamped
from hil.log.json_message import (
    decode_message,
    encode_batch,
    encode_message,
    encode_until_refused,
    split_batch,
)
from hil.log.mcap_writer import ChunkedMcapWriter

CHUNK_S = 0.5
"""Longest log-time span of one MCAP chunk (s): what a killed writer can lose besides the buffer."""
REORDER_WINDOW_S = 0.3
"""How far back in log time a message may arrive and still be written in order (s): a tick's
records lie within one control period (0.1 s at 10 Hz) of its raw sentences, with margin for a
late tick."""
FSYNC_PERIOD_S = 1.0
"""Longest time between fsyncs of the file (s, monotonic clock; 0: after every chunk)."""
WRITER_LIBRARY = "bluelady-hil"
"""The MCAP header's library of files written here: their messages are in non-decreasing log
time in file order (the module docstring), so a reader need not merge them by time."""


_LOG_TIME = itemgetter(0)


class LogError(Exception):
    """A log that cannot be read as asked; the message names the file and what is wrong."""


class McapLog:
    """An MCAP log opened for writing; use as a context manager so the summary is always written."""

    def __init__(self, path: str | Path, metadata: dict[str, dict[str, str]] | None = None,
                 epoch_ns: int = 0, *, chunk_s: float = CHUNK_S,
                 reorder_window_s: float = REORDER_WINDOW_S,
                 fsync_period_s: float = FSYNC_PERIOD_S) -> None:
        """epoch_ns: the epoch time of t_s = 0 on the run's clock, for write_record; chunk_s,
        reorder_window_s, fsync_period_s: the durability bounds of the module docstring (s)."""
        if not (chunk_s > 0 and reorder_window_s >= 0 and fsync_period_s >= 0):
            raise ValueError(f"durability bounds must be chunk_s > 0, reorder_window_s >= 0, "
                             f"fsync_period_s >= 0; got {chunk_s}, {reorder_window_s}, "
                             f"{fsync_period_s}")
        self.path = Path(path)
        self.epoch_ns = epoch_ns
        self._stamped_topics: set[str] = set()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream: BinaryIO = open(self.path, "wb")
        # chunks close by log time (below); the file is mcap.writer.Writer's (hil/log/mcap_writer.py)
        self._writer = ChunkedMcapWriter(self._stream)
        self._writer.start(profile="", library=WRITER_LIBRARY)
        self._channels: dict[str, int] = {}
        self._schemas: dict[bytes, int] = {}  # one schema record per schema, shared by its topics
        self._sequence = 0
        self.messages_written = 0
        self.late_messages = 0
        self.chunks_written = 0
        self._chunk_ns = round(chunk_s * 1e9)
        self._window_ns = round(reorder_window_s * 1e9)
        self._fsync_period_s = fsync_period_s
        # the sort buffer: (log_time_ns, sequence, channel, JSON), sorted (a record mostly comes
        # after the newest held, and a tick's records leave it together: cheaper than a heap)
        self._held: list[tuple[int, int, int, bytes]] = []
        self._newest_ns: int | None = None
        self._written_ns: int | None = None
        self._chunk_start_ns: int | None = None
        self._last_fsync_s = time.monotonic()
        for name, data in (metadata or {}).items():
            self._writer.add_metadata(name, data)
        self._writer.flush()   # header and metadata on disk at once: the file is never empty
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
        try:
            data = encode_message(message)
        except TypeError:
            self.refuse(topic, None)
            raise
        self._hold_each((topic,), (log_time_ns,), (data,), records=False)

    def write_records(self, records: Iterable[Record | tuple[str, float, dict[str, Any]]]) -> None:
        """Append gateway records (or plain (topic, t_s, message) tuples) in order; a message
        that cannot be encoded raises TypeError, the records before it written."""
        records = records if isinstance(records, (list, tuple)) else list(records)
        if not records:
            return
        topics, times_s, messages = zip(*records)
        try:
            datas = split_batch(encode_batch(messages), len(messages))
        except TypeError:
            datas, _ = encode_until_refused(messages)
            self.write_encoded(topics[:len(datas)], times_s[:len(datas)], datas)
            self.refuse(topics[len(datas)], times_s[len(datas)])
            raise
        self.write_encoded(topics, times_s, datas)

    def write_encoded(self, topics: Sequence[str], times_s: Sequence[float],
                      datas: Sequence[bytes]) -> None:
        """Append records whose messages are JSON already (hil.log.json_message.encode_batch,
        split_batch): what write_records does with them once they are encoded. The lockstep
        log writer's child is handed its records so, encoded by the caller."""
        self._hold_each(topics, times_s, datas, records=True)

    def refuse(self, topic: str, t_s: float | None) -> None:
        """What writing a message that cannot be encoded does before the error is raised: it
        takes its sequence number, its time is converted (t_s, of a record: raising as that
        does), its topic's channel registered. The file is then the one the message-by-message
        writer left, whichever process encoded the message."""
        self._sequence += 1
        if t_s is not None:
            round(t_s * 1e9)
        if topic not in self._channels:
            self._channel(topic)

    def _hold_each(self, topics: Iterable[str], times: Iterable[Any], datas: Iterable[bytes],
                   records: bool) -> None:
        """The sort buffer's rule, one message at a time: put (topic, log_time_ns, JSON) into the
        buffer, each one releasing what it leaves behind the reorder window; records: times are
        t_s instead, the log time epoch_ns + t_s and a stamped topic's message given its foxglove
        timestamp from it. One loop for every message of a call, with the buffer's state in
        locals: this runs for every record of a run."""
        held, channels, stamped_topics = self._held, self._channels, self._stamped_topics
        newest_ns, window_ns, sequence = self._newest_ns, self._window_ns, self._sequence
        epoch_ns = self.epoch_ns
        try:
            for topic, time_value, data in zip(topics, times, datas):
                sequence += 1
                log_time_ns = epoch_ns + round(time_value * 1e9) if records else time_value
                channel = channels.get(topic)
                if channel is None:
                    channel = self._channel(topic)
                if records and topic in stamped_topics:
                    data = with_timestamp(data, log_time_ns)
                if not held or log_time_ns >= held[-1][0]:
                    held.append((log_time_ns, sequence, channel, data))
                else:  # one more record behind the newest: rare, a step's records come in order
                    insort(held, (log_time_ns, sequence, channel, data))
                if newest_ns is None or log_time_ns > newest_ns:
                    newest_ns = log_time_ns
                if held[0][0] <= newest_ns - window_ns:
                    self._release(newest_ns - window_ns)
        finally:  # a message that cannot be written has still taken its sequence number
            self._sequence, self._newest_ns = sequence, newest_ns

    def _release(self, up_to_ns: int | None) -> None:
        """Write the held messages up to up_to_ns (all when None) in log-time order."""
        held, add_message = self._held, self._writer.add_message
        written_ns, chunk_start_ns, chunk_ns = self._written_ns, self._chunk_start_ns, self._chunk_ns
        count = len(held) if up_to_ns is None else bisect_right(held, up_to_ns, key=_LOG_TIME)
        released, held[:count] = held[:count], ()
        for log_time_ns, sequence, channel, data in released:
            publish_ns = log_time_ns
            if written_ns is not None and log_time_ns < written_ns:
                log_time_ns = written_ns      # later than the window allows: keep the order
                self.late_messages += 1
            if chunk_start_ns is None:
                chunk_start_ns = log_time_ns
            elif log_time_ns - chunk_start_ns >= chunk_ns:
                self._end_chunk()
                chunk_start_ns = log_time_ns
            add_message(channel, log_time_ns, data, publish_ns, sequence)
            written_ns = log_time_ns
        self._written_ns, self._chunk_start_ns = written_ns, chunk_start_ns
        self.messages_written += count

    def _end_chunk(self) -> None:
        """Close the open chunk onto the file, flush it to the OS, fsync when the period is up."""
        self._writer.flush()
        self.chunks_written += 1
        self._chunk_start_ns = None
        now_s = time.monotonic()
        if now_s - self._last_fsync_s >= self._fsync_period_s:
            os.fsync(self._stream.fileno())
            self._last_fsync_s = now_s

    def flush(self) -> None:
        """Write every held message and close the open chunk (a writer with nothing more to do)."""
        self._release(None)
        if self._chunk_start_ns is not None:
            self._end_chunk()

    def write_record(self, record: Record) -> None:
        """Append a gateway record, mapping its run-clock time to epoch nanoseconds."""
        self.write_records((record,))

    def close(self) -> None:
        """Finish the file (summary, index, footer). Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self._release(None)
            self._writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
        finally:
            self._stream.close()

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def with_timestamp(data: bytes, log_time_ns: int) -> bytes:
    """The JSON of {"timestamp": foxglove_time(log_time_ns), **message} from the message's JSON
    data: the time object put in front of the fields (what orjson writes for that dict, without
    decoding the message); a message that holds a "timestamp" of its own or is no JSON object
    is decoded and encoded again (a non-mapping raises TypeError, as the dict display does)."""
    if data[:1] == b"{" and b'"timestamp"' not in data:
        head = b'{"timestamp":' + encode_message(foxglove_time(log_time_ns))
        return head + b"}" if data == b"{}" else head + b"," + data[1:]
    return encode_message({"timestamp": foxglove_time(log_time_ns), **json.loads(data)})


MCAP_MAGIC = b"\x89MCAP0\r\n"


def check_complete(path: str | Path) -> Path:
    """The path, if it names a whole MCAP file; else a LogError saying what it is instead."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
            stream.seek(max(size - len(MCAP_MAGIC), 0))
            tail = stream.read(len(MCAP_MAGIC))
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise LogError(f"{path}: is a directory, not an MCAP log") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if head != MCAP_MAGIC:
        raise LogError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
    if size < 2 * len(MCAP_MAGIC) or tail != MCAP_MAGIC:
        raise LogError(truncated_message(path, size))
    return path


def truncated_message(path: Path, size_bytes: int) -> str:
    """The one message for a log cut short, whichever command read it (`hil log info`, `log
    events`, `report`, `identify`): what it is and the command that makes it readable again."""
    return (f"{path}: truncated MCAP log ({size_bytes} bytes, no footer at the end: the recording "
            f"was cut short or is still being written); `hil log recover {path}` rebuilds a "
            "readable copy of every complete record")


def _unreadable(path: Path, exc: BaseException) -> LogError:
    """The one message for a file the mcap library cannot read (truncated, foreign, not MCAP)."""
    if isinstance(exc, FileNotFoundError):
        return LogError(f"{path}: no such file")
    if isinstance(exc, IsADirectoryError):
        return LogError(f"{path}: is a directory, not an MCAP log")
    try:
        check_complete(path)  # a file cut short: the one message, naming `hil log recover`
    except LogError as cut:
        return cut
    return LogError(f"{path}: not a readable MCAP log ({type(exc).__name__}: {exc})")


def iter_log(path: str | Path, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, int, int, dict[str, Any]]]:
    """(topic, log_time_ns, sequence, message) in log-time order for the given topics (all when None).

    A file of this writer (header library WRITER_LIBRARY, also kept by ``hil log recover``) is read
    in file order, which is its log-time order (ties in file order, as the mcap reader breaks
    them); merging its chunks by time was a third of reading a log back. Any other file is merged
    by the mcap reader. Any failure of the file itself (missing, truncated, foreign, not JSON, one
    of ours out of order) is a LogError."""
    path = Path(path)
    wanted = list(topics) if topics is not None else None
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            in_file_order = reader.get_header().library == WRITER_LIBRARY
            previous_ns = -1
            for _schema, channel, message in reader.iter_messages(
                    topics=wanted, log_time_order=not in_file_order):
                if channel.message_encoding != "json":
                    raise LogError(f"{path}: topic {channel.topic} is not JSON-encoded "
                                   f"({channel.message_encoding!r}); not a log of this gateway")
                if in_file_order and message.log_time < previous_ns:
                    raise LogError(f"{path}: a {channel.topic} message at log time "
                                   f"{message.log_time} ns follows one at {previous_ns} ns; this "
                                   f"writer's logs are in log-time order, so the file is damaged")
                previous_ns = message.log_time
                yield channel.topic, message.log_time, message.sequence, decode_message(message.data)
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
