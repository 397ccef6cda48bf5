"""Byte stream → NMEA 0183 lines: the framing layer between a transport and the decoder.

A transport (serial port, UDP datagrams, a replayed log, the simulator) hands over chunks of bytes
cut wherever the transport likes; :class:`LineSplitter` turns them into complete sentences so that
the decoder (:mod:`drivers.nmea`) never sees the transport, and swapping transports changes nothing
downstream.

Framing rules (NMEA 0183: sentences of printable ASCII, ``$`` or ``!`` first, CR LF last):

- Split on LF and strip a trailing CR, so a bare-LF sender also works. A CR followed by a start
  character also ends a line, so a bare-CR sender works too. Blank lines are dropped.
- ``$`` and ``!`` are reserved characters that cannot occur inside a sentence, so a start character
  always begins a new sentence, wherever it arrives: bytes held before it (noise, a sentence
  truncated by a lost LF or a receiver restart) are dropped and counted as garbage, and so is a
  line with no start character at all.
- The standard caps a sentence at 82 characters including ``$`` and CR LF. Real receivers exceed
  it (NMEA 4.11 fields, 7-decimal "high precision" lat/lon), so the cap is 82 plus a margin:
  :data:`MAX_SENTENCE_BYTES` = 128 without CR LF. A longer line is dropped and counted as overlong;
  its bytes are discarded as they arrive (until the next start character or LF), so memory stays
  bounded however long a run without LF is (binary noise, a wrong baud rate).
"""
from __future__ import annotations

import re
from collections import Counter
from enum import Enum

NMEA_MAX_SENTENCE_BYTES = 82
"""NMEA 0183 limit, including the start character and CR LF."""

MAX_SENTENCE_BYTES = 128
"""Accepted line length without CR LF: the NMEA 82 plus a margin of 46 for long real-world lines."""

_FRAMING_BYTES = re.compile(rb"[\n$!]")


class _State(Enum):
    BETWEEN = 0   # after an LF: waiting for a start character
    GARBAGE = 1   # bytes outside any sentence, being dropped
    SENTENCE = 2  # a start character seen, bytes buffered
    OVERLONG = 3  # the sentence outgrew the cap, bytes dropped until the next start or LF


class LineSplitter:
    """Reassemble complete NMEA lines (without CR LF) from arbitrary chunks of a byte stream.

    The result, and the counts, do not depend on where the transport cut the chunks.
    ``counts`` (a Counter) records, for the log and the run report: ``lines`` (returned),
    ``empty`` (blank lines dropped), ``garbage`` (runs of bytes dropped because they were outside a
    sentence or a sentence cut short by a new start character), ``garbage_bytes`` (their length,
    CRs outside sentences not counted) and ``overlong`` (lines over ``max_line_bytes``, dropped).
    """

    def __init__(self, max_line_bytes: int = MAX_SENTENCE_BYTES) -> None:
        if max_line_bytes < NMEA_MAX_SENTENCE_BYTES - 2:
            raise ValueError(f"max_line_bytes {max_line_bytes} is below the NMEA sentence length")
        self.max_line_bytes = max_line_bytes
        self.counts: Counter[str] = Counter()
        self._buffer = bytearray()
        self._state = _State.BETWEEN

    @property
    def pending_bytes(self) -> int:
        """Bytes of an unfinished sentence held waiting for their LF."""
        return len(self._buffer)

    def feed(self, chunk: bytes) -> list[bytes]:
        """Take the next chunk of the stream; return the sentences it completed, in order."""
        lines: list[bytes] = []
        position = 0
        for match in _FRAMING_BYTES.finditer(chunk):
            if match.start() > position:
                self._data(chunk[position:match.start()])
            if chunk[match.start()] == 0x0A:
                self._end_of_line(lines)
            else:
                if self._state is _State.SENTENCE and self._buffer.endswith(b"\r"):
                    self._end_of_line(lines)  # a bare-CR line end
                self._start_of_sentence(chunk[match.start():match.end()])
            position = match.end()
        if position < len(chunk):
            self._data(chunk[position:])
        return lines

    def _data(self, part: bytes) -> None:
        if self._state is _State.SENTENCE:
            self._buffer += part
            # +1 leaves room for the CR that is stripped when the LF arrives
            if len(self._buffer) > self.max_line_bytes + 1:
                self.counts["overlong"] += 1
                self._buffer.clear()
                self._state = _State.OVERLONG
        elif self._state is not _State.OVERLONG:
            n_bytes = len(part) - part.count(b"\r")  # a CR LF between sentences is not garbage
            if n_bytes > 0:
                if self._state is _State.BETWEEN:
                    self.counts["garbage"] += 1
                    self._state = _State.GARBAGE
                self.counts["garbage_bytes"] += n_bytes

    def _start_of_sentence(self, start_char: bytes) -> None:
        if self._state is _State.SENTENCE:  # the previous sentence never got its LF
            self.counts["garbage"] += 1
            self.counts["garbage_bytes"] += len(self._buffer)
        self._buffer[:] = start_char
        self._state = _State.SENTENCE

    def _end_of_line(self, lines: list[bytes]) -> None:
        if self._state is _State.SENTENCE:
            line = bytes(self._buffer)
            if line.endswith(b"\r"):
                line = line[:-1]
            if len(line) > self.max_line_bytes:
                self.counts["overlong"] += 1
            else:
                self.counts["lines"] += 1
                lines.append(line)
        elif self._state is _State.BETWEEN:
            self.counts["empty"] += 1
        self._buffer.clear()
        self._state = _State.BETWEEN
