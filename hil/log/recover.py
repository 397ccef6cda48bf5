"""Rebuilding a readable, indexed MCAP log from one cut short (a killed or crashed writer).

A log whose writer died has no summary, index or footer, and may end inside a record; the mcap
reader refuses it. Recovery reads it front to back, record by record, as a non-seeking reader
does, and keeps every complete record: the header, the metadata, and every chunk that is whole
(its compressed data decompresses and its CRC matches) with the schemas, channels and messages
inside it. It stops at the first record that is cut off or corrupt, and writes what it kept as a
new MCAP file with a summary and chunk and message indexes, in file order (which our writer keeps
in non-decreasing log time, hil/log/mcaplog.py). The damaged file is never written to; the new one
is written beside it under a temporary name and renamed into place when finished.

With the writer's bounds (chunks of at most 0.5 s of log time, a 0.3 s sort buffer), what a kill
loses is the open chunk and the buffer: less than a second of the log.
"""
from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from hil.log.mcaplog import LogError


@dataclass
class Recovery:
    """What a recovery kept: counts, the log-time span (ns since the epoch) and the bytes read."""
    source: Path
    output: Path
    file_bytes: int
    kept_bytes: int = 0
    complete: bool = False   # the data section was read to its end (the DataEnd record)
    stopped_because: str = ""
    chunks: int = 0
    messages: int = 0
    metadata: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    first_ns: int | None = None
    last_ns: int | None = None

    @property
    def span_s(self) -> float:
        return 0.0 if self.first_ns is None else (self.last_ns - self.first_ns) / 1e9

    def to_json_dict(self) -> dict[str, Any]:
        return {"source": str(self.source), "output": str(self.output),
                "file_bytes": self.file_bytes, "kept_bytes": self.kept_bytes,
                "dropped_bytes": self.file_bytes - self.kept_bytes, "complete": self.complete,
                "stopped_because": self.stopped_because, "chunks": self.chunks,
                "messages": self.messages, "metadata": self.metadata, "topics": self.topics,
                "first_log_time_ns": self.first_ns, "last_log_time_ns": self.last_ns,
                "span_s": self.span_s}


def default_output(path: Path) -> Path:
    """``<LOG>-recovered.mcap`` beside the log."""
    return path.with_name(f"{path.stem}-recovered.mcap")


def recover_log(path: str | Path, output: str | Path | None = None) -> Recovery:
    """Read the log at path as far as it is whole and write it anew, indexed, to output
    (default :func:`default_output`). LogError when path is not an MCAP file at all or when
    output would replace it."""
    path = Path(path)
    output = Path(output) if output is not None else default_output(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    if path.is_dir():
        raise LogError(f"{path}: is a directory, not an MCAP log")
    if output.exists() and output.resolve() == path.resolve():
        raise LogError(f"{output}: the recovered log must not replace the damaged one "
                       "(give another --output)")
    recovery = Recovery(source=path, output=output, file_bytes=size)
    partial = output.with_name(f".{output.name}.partial")
    try:
        with open(path, "rb") as stream, open(partial, "wb") as out:
            _copy_whole_records(stream, out, recovery)
            out.flush()
            os.fsync(out.fileno())
        os.replace(partial, output)
    except OSError as exc:
        partial.unlink(missing_ok=True)
        raise LogError(f"{output}: cannot write the recovered log ({exc.strerror or exc})") from None
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    return recovery


def _copy_whole_records(stream, out, recovery: Recovery) -> None:
    reader = StreamReader(stream, emit_chunks=True, record_size_limit=recovery.file_bytes)
    writer = Writer(out, compression=CompressionType.ZSTD)
    copier = _RecordCopier(writer, recovery)
    started = False
    for record, inner in _whole_records(reader.records, stream, recovery):
        if isinstance(record, Header) and not started:
            writer.start(profile=record.profile, library=record.library)
            started = True
            recovery.kept_bytes = stream.tell()
            continue
        if not started:
            raise LogError(f"{recovery.source}: no MCAP header; not an MCAP log")
        for item in inner:
            copier.copy(item)
        if isinstance(record, Chunk):
            recovery.chunks += 1
        if isinstance(record, (DataEnd, Footer)):
            recovery.complete = True
        recovery.kept_bytes = stream.tell()
        if isinstance(record, DataEnd):
            break  # the summary after it is rebuilt, not copied
    if not started:
        raise LogError(f"{recovery.source}: not an MCAP log (no header: "
                       f"{recovery.stopped_because or 'empty file'})")
    if recovery.complete:
        recovery.stopped_because = "the data section was whole (only the summary was rebuilt)"
    writer.finish()
    recovery.topics = dict(sorted(copier.topics.items()))


def _whole_records(records: Iterator[Any], stream, recovery: Recovery) -> Iterator[tuple[Any, list]]:
    """Each record of the file with the records it holds (a chunk's, its CRC checked; any other
    record holds itself), up to the first that is cut off or corrupt: why it stopped goes in
    recovery.stopped_because."""
    while True:
        try:
            record = next(records)
            inner = (breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk)
                     else [record])
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - the mcap library raises many kinds on a cut
            recovery.stopped_because = _why(exc, stream.tell(), recovery.file_bytes)
            return
        yield record, inner


class _RecordCopier:
    """Writes the schemas, channels, messages and metadata of the damaged log into the new one.
    The writer numbers schemas and channels itself, so the old ids are mapped to the new; a
    record repeated (a schema or channel in every chunk) is registered once."""

    def __init__(self, writer: Writer, recovery: Recovery) -> None:
        self.writer = writer
        self.recovery = recovery
        self.schema_ids: dict[int, int] = {}
        self.channel_ids: dict[int, int] = {}
        self.channel_topics: dict[int, str] = {}
        self.topics: Counter[str] = Counter()

    def copy(self, item: Any) -> None:
        if isinstance(item, Schema):
            if item.id not in self.schema_ids:
                self.schema_ids[item.id] = self.writer.register_schema(item.name, item.encoding, item.data)
        elif isinstance(item, Channel):
            if item.id not in self.channel_ids:
                self.channel_ids[item.id] = self.writer.register_channel(
                    item.topic, item.message_encoding, self.schema_ids.get(item.schema_id, 0),
                    dict(item.metadata))
                self.channel_topics[item.id] = item.topic
        elif isinstance(item, Message):
            self._message(item)
        elif isinstance(item, Metadata):
            self.writer.add_metadata(item.name, dict(item.metadata))
            self.recovery.metadata += 1

    def _message(self, item: Message) -> None:
        if item.channel_id not in self.channel_ids:
            return  # a message of a channel never defined: nothing can read it
        self.writer.add_message(self.channel_ids[item.channel_id], item.log_time, item.data,
                                item.publish_time, item.sequence)
        self.topics[self.channel_topics[item.channel_id]] += 1
        recovery = self.recovery
        recovery.messages += 1
        if recovery.first_ns is None:
            recovery.first_ns = item.log_time
        recovery.last_ns = item.log_time if recovery.last_ns is None else max(recovery.last_ns, item.log_time)


def _why(exc: BaseException, position: int, size: int) -> str:
    if position >= size:
        return f"the file ends inside a record ({type(exc).__name__})"
    return f"a corrupt record near byte {position} ({type(exc).__name__}: {exc})"


def format_recovery(recovery: Recovery) -> str:
    """Two lines: what was kept and from how much of the file, and where it went."""
    dropped = recovery.file_bytes - recovery.kept_bytes
    head = (f"recovered {recovery.messages} messages on {len(recovery.topics)} topics in "
            f"{recovery.chunks} chunks, {recovery.span_s:.1f} s of log time, {recovery.metadata} "
            f"metadata records, from {recovery.kept_bytes} of {recovery.file_bytes} bytes")
    if recovery.complete:
        tail = f"; every message kept, {dropped} bytes of summary rebuilt"
    elif dropped == 0:
        tail = "; nothing dropped: the file ends between two records (no summary, no footer)"
    else:
        tail = f"; dropped the last {dropped} bytes: {recovery.stopped_because}"
    return f"{head}{tail}\nwrote {recovery.output}"
