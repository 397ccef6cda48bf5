"""The MCAP writer under McapLog: the file ``mcap.writer.Writer`` writes, byte for byte, with the
per-message path built for a log that takes a message every 8 µs of a lockstep run.

mcap's writer (1.6) serializes each message through about fifteen method calls (a ``Message``
dataclass, the statistics, the chunk builder's index, a ``RecordBuilder`` writing each field with
its own ``struct.pack`` and seeking back for the length): some 20 µs a message on this machine,
which made the log writer, not the closed loop, the ceiling of a lockstep run. Here a message is
one ``struct.pack`` of its 31-byte head appended to the open chunk, and a chunk's message indexes
one pack per channel, a chunk's record one pack. Every other record (header, schema, channel,
metadata, chunk index, statistics, summary offsets, footer) is written by mcap's own record
classes, so the format is the library's; tests/test_mcap_writer.py holds the two writers to the
same bytes.

What it does is what McapLog asks of mcap's writer with ``compression=ZSTD`` and a chunk size
never reached (chunks close by log time, McapLog.flush): schemas and channels go into the open
chunk, as mcap's writer puts them; a chunk holding no message is not written (its schemas and
channels wait for the next); statistics, every index and the summary offsets are written; CRCs of
the chunks and the summary, none of the data section (mcap's defaults).
"""
from __future__ import annotations

import struct
import zlib
from typing import BinaryIO

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
"""Opcode, record length, then the Message fields channel_id, sequence, log_time, publish_time."""
_MESSAGE_FIELDS_BYTES = 2 + 4 + 8 + 8
_MESSAGE_OPCODE = int(Opcode.MESSAGE)
_COMPRESSOR = zstandard.ZstdCompressor(level=3)
"""What zstandard.compress(data) builds for every call (its documented equivalent), built once."""
_ZSTD = b"zstd"
_CHUNK_HEAD = struct.Struct(f"<BQQQQII{len(_ZSTD)}sQ")
"""Opcode, record length, then the Chunk fields message_start_time, message_end_time,
uncompressed_size, uncompressed_crc, compression (length, text) and the records' length, as
mcap's Chunk.write writes them (through a RecordBuilder call per field)."""
_CHUNK_FIELDS_BYTES = _CHUNK_HEAD.size - 1 - 8
_INDEX_HEAD = struct.Struct("<BQHI")
"""Opcode, record length, then the MessageIndex fields channel_id and the entries' byte length."""


class ChunkedMcapWriter:
    """An MCAP file on stream (open for binary writing, with tell()): ``start`` first, ``finish``
    last; the stream is not closed. Times in ns since the epoch."""

    def __init__(self, stream: BinaryIO) -> None:
        self._stream = stream
        self._records = RecordBuilder()
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._message_count = 0
        self._message_start_ns = 0
        self._message_end_ns = 0
        self._channel_message_counts: dict[int, int] = {}
        self._chunk = bytearray()
        self._reset_chunk()

    def _reset_chunk(self) -> None:
        # channel id: [log_time, offset, ...]; the chunk's times and counts are read from it when
        # the chunk ends, so a message costs one lookup, one pack and two appends
        self._chunk_index: dict[int, list[int]] = {}

    def start(self, profile: str, library: str) -> None:
        self._stream.write(MCAP0_MAGIC)
        Header(profile, library).write(self._records)
        self._write_records()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._chunk += _serialized(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id, metadata={})
        self._channels.append(channel)
        self._chunk += _serialized(channel)
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A Metadata record in the data section (outside any chunk), indexed in the summary."""
        self._write_records()
        offset = self._stream.tell()
        Metadata(name=name, metadata=data).write(self._records)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._records.count,
                                                    name=name))
        self._write_records()

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int) -> None:
        chunk = self._chunk
        entries = self._chunk_index.get(channel_id)
        if entries is None:
            entries = self._chunk_index[channel_id] = []
        entries += (log_time, len(chunk))
        chunk += _MESSAGE_HEAD.pack(_MESSAGE_OPCODE, _MESSAGE_FIELDS_BYTES + len(data), channel_id,
                                    sequence, log_time, publish_time)
        chunk += data

    def _count_chunk(self) -> tuple[int, int]:
        """The open chunk's first and last log time (ns), its messages added to the statistics as
        mcap's writer counts them message by message (start: the earliest; end: the latest, from 0;
        channels in the order of their first message)."""
        start_ns, end_ns = None, 0
        counts = self._channel_message_counts
        for channel_id, entries in self._chunk_index.items():
            times = entries[::2]
            start_ns = min(times) if start_ns is None else min(start_ns, *times)
            end_ns = max(end_ns, *times)
            counts[channel_id] = counts.get(channel_id, 0) + len(times)
        if self._message_count == 0 or start_ns < self._message_start_ns:
            self._message_start_ns = start_ns
        self._message_end_ns = max(end_ns, self._message_end_ns)
        self._message_count += sum(len(entries) // 2 for entries in self._chunk_index.values())
        return start_ns, end_ns

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) onto the stream and flush the stream."""
        self._end_chunk()
        self._write_records()
        self._stream.flush()

    def _end_chunk(self) -> None:
        if not self._chunk_index:
            return
        start_ns, end_ns = self._count_chunk()
        uncompressed = self._chunk
        compressed = _COMPRESSOR.compress(uncompressed)
        self._write_records()
        chunk_offset = self._stream.tell()
        self._stream.write(_CHUNK_HEAD.pack(
            Opcode.CHUNK, _CHUNK_FIELDS_BYTES + len(compressed), start_ns, end_ns,
            len(uncompressed), zlib.crc32(uncompressed), len(_ZSTD), _ZSTD, len(compressed)))
        self._stream.write(compressed)
        chunk_length = _CHUNK_HEAD.size + len(compressed)
        index_offset = chunk_offset + chunk_length
        offsets, indexes = {}, bytearray()
        for channel_id, entries in self._chunk_index.items():
            offsets[channel_id] = index_offset + len(indexes)
            indexes += _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + 8 * len(entries), channel_id,
                                        8 * len(entries))
            indexes += struct.pack(f"<{len(entries)}Q", *entries)
        self._stream.write(indexes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start_ns, message_end_time=end_ns,
            chunk_start_offset=chunk_offset, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=len(indexes),
            compression="zstd", compressed_size=len(compressed),
            uncompressed_size=len(uncompressed)))
        self._chunk = bytearray()
        self._reset_chunk()

    def finish(self) -> None:
        """The last chunk, the data end, the summary (schemas, channels, statistics, chunk,
        attachment and metadata indexes, their offsets) and the footer."""
        self._end_chunk()
        DataEnd(0).write(self._records)
        self._write_records()
        summary_start = self._stream.tell()
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []
        statistics = Statistics(
            message_count=self._message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._message_start_ns, message_end_time=self._message_end_ns,
            channel_message_counts=self._channel_message_counts)
        for opcode, group in ((Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                              (Opcode.STATISTICS, [statistics]),
                              (Opcode.CHUNK_INDEX, self._chunk_indexes),
                              (Opcode.ATTACHMENT_INDEX, []),
                              (Opcode.METADATA_INDEX, self._metadata_indexes)):
            group_start = summary.count
            for record in group:
                record.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + group_start,
                                         group_length=summary.count - group_start))
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        summary_data = summary.end()
        footer_fields = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                    summary_offset_start)
        self._stream.write(summary_data)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=zlib.crc32(footer_fields, zlib.crc32(summary_data))).write(self._records)
        self._write_records()
        self._stream.write(MCAP0_MAGIC)

    def _write_records(self) -> None:
        self._stream.write(self._records.end())


def _serialized(record: Schema | Channel) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()
