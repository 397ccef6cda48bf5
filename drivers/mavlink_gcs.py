"""What a ground station shows of us: alarms as MAVLink STATUSTEXT, track state as NAMED_VALUE_FLOAT.

Both are broadcast messages (no target), which ArduPilot routes from the companion computer's link to
every other link, so QGroundControl, Mission Planner or MAVProxy connected to the autopilot shows them
(STATUSTEXT in the messages list, NAMED_VALUE_FLOAT in MAVLink Inspector / graphs / ``status``).

Severity (MAV_SEVERITY, RFC 5424 levels) from the event level of ``on_event`` / /events:

=========  ======================  =====
level      MAV_SEVERITY            value
=========  ======================  =====
debug      MAV_SEVERITY_DEBUG      7
info       MAV_SEVERITY_INFO       6
warning    MAV_SEVERITY_WARNING    4
error      MAV_SEVERITY_ERROR      3
fatal      MAV_SEVERITY_CRITICAL   2
=========  ======================  =====

Long texts (MAVLink 2 STATUSTEXT extensions ``id`` and ``chunk_seq``): a text of at most 50 bytes
(UTF-8, the field's encoding) is one message with id 0 ("the only chunk"). A longer one is cut into
50-byte chunks, all with the same nonzero id and chunk_seq 0, 1, 2, ...; a chunk shorter than 50
bytes is null-padded, and "any null character in the text field is taken to mean this was the last
chunk", so every chunk but the last fills all 50 bytes (a character of several bytes may straddle
two chunks: receivers join the bytes, then decode), and a text that ends on a chunk boundary gets
one empty chunk after it. At most :data:`MAX_CHUNKS` chunks are sent; a longer text is cut and ends
in "...".

NAMED_VALUE_FLOAT: ``name`` is char[10] (ASCII, at most 10 bytes, null-padded), ``value`` float32,
``time_boot_ms`` the sender's milliseconds since start.
"""
from __future__ import annotations

import threading
from collections import deque
from collections.abc import Mapping
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

TEXT_BYTES = 50
"""STATUSTEXT text field: char[50]."""
NAME_BYTES = 10
"""NAMED_VALUE_FLOAT name field: char[10]."""
MAX_CHUNKS = 8
"""Longest text sent: 8 chunks (400 bytes); STATUSTEXT is meant for short, important messages."""
ELLIPSIS = "..."
OUTBOX_ITEMS = 64
"""Texts and value sets that may wait for the I/O thread; beyond, the oldest is dropped (counted)."""

SEVERITY_OF_LEVEL = {
    "debug": mavlink2.MAV_SEVERITY_DEBUG,
    "info": mavlink2.MAV_SEVERITY_INFO,
    "warning": mavlink2.MAV_SEVERITY_WARNING,
    "error": mavlink2.MAV_SEVERITY_ERROR,
    "fatal": mavlink2.MAV_SEVERITY_CRITICAL,
}


def severity_of_level(level: str) -> int:
    """MAV_SEVERITY of an event level name (table in the module docstring); unknown: NOTICE."""
    return SEVERITY_OF_LEVEL.get(level, mavlink2.MAV_SEVERITY_NOTICE)


def text_chunks(text: str) -> list[bytes]:
    """The UTF-8 chunks of a text: one when it fits 50 bytes; else 50-byte slices and a shorter last
    one (an empty one when the text ends on a slice boundary). Every chunk but the last must fill
    the field, as a shorter one (null-padded) tells the receiver the text ended: so a character of
    several bytes may be split across two chunks, and the receiver joins bytes before decoding.
    """
    encoded = text.encode("utf-8", errors="replace")  # a lone surrogate becomes "?"
    if len(encoded) >= MAX_CHUNKS * TEXT_BYTES:
        encoded = _cut(text).encode("utf-8", errors="replace")
    if len(encoded) <= TEXT_BYTES:
        return [encoded]
    return [encoded[i:i + TEXT_BYTES] for i in range(0, len(encoded) + 1, TEXT_BYTES)]


def _cut(text: str) -> str:
    """The longest prefix of text that with "..." fits MAX_CHUNKS chunks, the last one short."""
    budget = MAX_CHUNKS * TEXT_BYTES - 1
    out = ""
    for character in text:
        if len((out + character + ELLIPSIS).encode("utf-8", errors="replace")) > budget:
            break
        out += character
    return out + ELLIPSIS


def statustext_messages(mav: mavlink2.MAVLink, severity: int, text: str, text_id: int) -> list[Any]:
    """STATUSTEXT message(s) of a text: id 0 if it fits one, else text_id (1..65535) on every chunk."""
    chunks = text_chunks(text)
    if len(chunks) == 1:
        return [mav.statustext_encode(severity, chunks[0], 0, 0)]
    if not 1 <= text_id <= 0xFFFF:
        raise ValueError(f"a chunked STATUSTEXT needs an id in 1..65535, got {text_id}")
    return [mav.statustext_encode(severity, chunk, text_id, seq) for seq, chunk in enumerate(chunks)]


def named_value_message(mav: mavlink2.MAVLink, time_boot_ms: int, name: str, value: float) -> Any:
    """NAMED_VALUE_FLOAT of one value; ValueError for a name that is not 1-10 ASCII characters."""
    encoded = name.encode("ascii")
    if not 1 <= len(encoded) <= NAME_BYTES:
        raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} must be 1-{NAME_BYTES} ASCII characters")
    return mav.named_value_float_encode(time_boot_ms & 0xFFFFFFFF, encoded, float(value))


class GroundStationOutbox:
    """Texts and values waiting to be sent, put by any thread, taken by the link's I/O thread.

    Bounded (:data:`OUTBOX_ITEMS`): when the link cannot keep up the oldest item is dropped and
    counted in ``dropped``. Chunked texts take ids 1, 2, ... 65535, 1, ...
    """

    def __init__(self, max_items: int = OUTBOX_ITEMS) -> None:
        self._items: deque[tuple[str, Any, Any]] = deque()
        self._max_items = max_items
        self._lock = threading.Lock()
        self._next_id = 1
        self.dropped = 0

    def put_text(self, level: str, text: str) -> None:
        self._put(("text", severity_of_level(level), str(text)))

    def put_values(self, values: Mapping[str, float]) -> None:
        for name in values:
            if not 1 <= len(name.encode("ascii", errors="replace")) <= NAME_BYTES or not name.isascii():
                raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} must be 1-{NAME_BYTES} ASCII characters")
        self._put(("values", dict(values), None))

    def _put(self, item: tuple[str, Any, Any]) -> None:
        with self._lock:
            if len(self._items) >= self._max_items:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)

    def messages(self, mav: mavlink2.MAVLink, time_boot_ms: int) -> list[Any]:
        """Everything waiting, encoded (and taken off the outbox)."""
        with self._lock:
            items, self._items = list(self._items), deque()
        out: list[Any] = []
        for kind, first, second in items:
            if kind == "text":
                chunked = len(text_chunks(second)) > 1
                out += statustext_messages(mav, first, second, self._next_id)
                if chunked:
                    self._next_id = self._next_id % 0xFFFF + 1
            else:
                out += [named_value_message(mav, time_boot_ms, name, value) for name, value in first.items()]
        return out


def reassemble(fields: list[tuple[int, int, bytes]]) -> list[str]:
    """Texts of received STATUSTEXT (id, chunk_seq, text) fields in arrival order, joined as a
    receiver joins them: id 0 at once; else by chunk_seq, complete at the first chunk shorter than
    50 bytes with every earlier chunk present (for tests and tools)."""
    texts: list[str] = []
    pending: dict[int, dict[int, bytes]] = {}
    for text_id, seq, text in fields:
        text = bytes(text).rstrip(b"\0")
        if text_id == 0:
            texts.append(text.decode("utf-8", errors="replace"))
            continue
        pieces = pending.setdefault(text_id, {})
        pieces[seq] = text
        last = next((k for k in sorted(pieces) if len(pieces[k]) < TEXT_BYTES), None)
        if last is not None and all(k in pieces for k in range(last + 1)):
            joined = b"".join(pieces[k] for k in range(last + 1))
            texts.append(joined.decode("utf-8", errors="replace"))
            del pending[text_id]
    return texts
