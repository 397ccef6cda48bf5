"""hil.log.mcap_writer writes the file mcap's own writer writes, byte for byte.

The reference is ``mcap.writer.Writer`` as McapLog used it (zstd chunks, a chunk size never reached,
chunks closed by flush()). Both writers are given the same calls — metadata, schemas and channels
registered on the way, messages on many channels with times out of order inside a chunk, flushes
between them, a flush with no message, a schema registered and never followed by a message — and
must produce the same bytes; the file must also read back through mcap's reader with its summary.
"""
from __future__ import annotations

import io

from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from hil.log.mcap_writer import ChunkedMcapWriter

REFERENCE_CHUNK_SIZE = 64 * 1024 * 1024


def reference_writer(stream: io.BytesIO) -> Writer:
    return Writer(stream, compression=CompressionType.ZSTD, chunk_size=REFERENCE_CHUNK_SIZE)


Operation = tuple


def write(writer, operations: list[Operation]) -> None:
    """Apply the operations to either writer (the same public calls)."""
    writer.start(profile="", library="bluelady-hil")
    channels: list[int] = []
    schemas: list[int] = []
    for operation in operations:
        kind = operation[0]
        if kind == "metadata":
            writer.add_metadata(operation[1], operation[2])
        elif kind == "schema":
            schemas.append(writer.register_schema(name=operation[1], encoding="jsonschema",
                                                  data=operation[2]))
        elif kind == "channel":
            schema_id = schemas[operation[2] % len(schemas)] if schemas else 0
            channels.append(writer.register_channel(topic=operation[1], message_encoding="json",
                                                    schema_id=schema_id))
        elif kind == "message" and channels:
            _, channel, log_time, data, sequence = operation
            writer.add_message(channels[channel % len(channels)], log_time=log_time, data=data,
                               publish_time=log_time + 7, sequence=sequence)
        elif kind == "flush":
            writer.flush()
    writer.finish()


def both(operations: list[Operation]) -> tuple[bytes, bytes]:
    theirs, ours = io.BytesIO(), io.BytesIO()
    write(reference_writer(theirs), operations)
    write(ChunkedMcapWriter(ours), operations)
    return theirs.getvalue(), ours.getvalue()


def gateway_like_operations() -> list[Operation]:
    """A log as McapLog writes one: run metadata, then topics appearing as they are first
    written, each tick's messages slightly out of order, a chunk closed every 5 ticks."""
    operations: list[Operation] = [("metadata", "run", {"mode": "sim", "seed": "3"}),
                                   ("metadata", "mission", {"toml": "[route]\nwaypoints = []"})]
    topics = ["/dgps/nmea", "/gyro/nmea", "/estimate", "/guidance", "/events"]
    for index, topic in enumerate(topics):
        operations += [("schema", f"schema {index}", b'{"type": "object"}' * (index + 1)),
                       ("channel", topic, index)]
    for tick in range(60):
        t_ns = 1_700_000_000_000_000_000 + tick * 100_000_000
        for channel in range(len(topics)):
            if channel == 4 and tick % 7:
                continue
            operations.append(("message", channel, t_ns - channel * 1000,
                               b'{"tick": %d, "x_m": %f}' % (tick, tick * 0.1), tick * 10 + channel))
        if tick % 5 == 4:
            operations.append(("flush",))
    return operations


def test_a_gateway_log_is_byte_identical_to_mcaps_writer() -> None:
    theirs, ours = both(gateway_like_operations())
    assert ours == theirs
    reader = make_reader(io.BytesIO(ours))
    summary = reader.get_summary()
    assert summary.statistics.message_count == sum(
        1 for op in gateway_like_operations() if op[0] == "message")
    assert len(summary.chunk_indexes) == 12
    assert [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)][:3] == [
        1_700_000_000_000_000_000, 1_700_000_000_000_000_000 - 1000,
        1_700_000_000_000_000_000 - 2000]


def test_an_empty_log_and_a_flush_without_messages_are_as_mcaps() -> None:
    for operations in ([], [("flush",)], [("schema", "s", b"{}"), ("flush",)],
                       [("schema", "s", b"{}"), ("channel", "/a", 0), ("flush",),
                        ("message", 0, 5, b"{}", 1)]):
        theirs, ours = both(operations)
        assert ours == theirs, operations


OPERATION = st.one_of(
    st.tuples(st.just("metadata"), st.text(max_size=8),
              st.dictionaries(st.text(max_size=5), st.text(max_size=5), max_size=3)),
    st.tuples(st.just("schema"), st.text(max_size=8), st.binary(max_size=40)),
    st.tuples(st.just("channel"), st.text(max_size=12), st.integers(0, 5)),
    st.tuples(st.just("message"), st.integers(0, 20), st.integers(0, 2**63 - 8),
              st.binary(max_size=60), st.integers(0, 2**32 - 1)),
    st.tuples(st.just("flush")),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(OPERATION, max_size=60))
def test_any_sequence_of_calls_gives_mcaps_bytes(operations: list[Operation]) -> None:
    theirs, ours = both(operations)
    assert ours == theirs
