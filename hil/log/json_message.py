"""The JSON bytes of a log or live-view message (every topic's message encoding is "json").

Encoded with orjson, 13 times faster than the standard library's encoder on the gateway's records
(0.7 against 8.8 µs a record on this machine): the log writer encodes about 125 records per
simulated second, and on the boat it does so in a thread that holds the GIL while the loop waits.

What is written: compact JSON (no spaces), keys in the message's order; floats in their shortest
form that reads back as the same float (``json.loads`` gives back exactly the value written, as
with the standard library, though the text may differ: ``1e-7`` for its ``1e-07``); NaN and
±infinity as null (JSON has none; the standard library's ``NaN`` is not JSON and viewers reject
it); numpy scalars as their values. An integer beyond 64 bits or a type JSON has no form for
raises TypeError (orjson.JSONEncodeError), as the standard library's encoder does for the latter.
"""
from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from functools import partial
from itertools import repeat
from typing import Any

import orjson

encode_message = partial(orjson.dumps, option=orjson.OPT_SERIALIZE_NUMPY)
"""encode_message(message): message as compact JSON bytes (see the module docstring for numbers,
NaN and numpy). orjson itself, its option bound: a function around it cost half as much again."""


def decode_message(data: bytes) -> Any:
    """A message read back from its JSON bytes. Logs written before orjson (the standard library's
    encoder) may hold NaN or Infinity, which orjson refuses as the non-JSON they are: those are read
    by the standard library instead, which takes them. (This writer never writes an integer beyond
    64 bits, which orjson would read back as a float.)"""
    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:
        return json.loads(data)


# A lockstep run hands the log about 125 messages a simulated second. Encoded one call each,
# orjson's per-call cost is a third of the work; encoded as one list and split again, it is one
# call per batch, and the parts are the very bytes each message encodes to alone (orjson's output
# is compact and compositional).
_BETWEEN = b"},{"
"""Where two objects meet in the encoded list; inside a message only in a list of objects or a
string (a message whose text has it is decoded and encoded alone: split_batch)."""
_MARK = b"}\n{"
"""_BETWEEN marked for the split: orjson never writes a raw newline (strings escape it)."""


def encode_batch(messages: Sequence[Any]) -> bytes | list[bytes]:
    """The messages' JSON, as split_batch(encode_batch(messages), len(messages)) ==
    [encode_message(m) for m in messages]: one encoded list when every message is a dict (each
    begins and ends with a brace, so the list's separators are where two braces meet), else
    each encoded alone. Raises what encode_message raises for the first message it refuses."""
    if not messages or not all(map(isinstance, messages, repeat(dict))):
        return [*map(encode_message, messages)]
    try:
        return encode_message(messages)
    except TypeError:  # one of them (or the list's one more level of nesting, for orjson's limit)
        return [*map(encode_message, messages)]


def split_batch(encoded: bytes | list[bytes], count: int) -> list[bytes]:
    """Each of the count messages' JSON from what encode_batch returned. A message whose own JSON
    holds "},{" (a list of objects; a string with it, such as /route's GeoJSON text) makes more
    parts than messages: then the list is decoded (the standard library's reader, exact for every
    number orjson writes) and each message encoded alone, the bytes it encodes to in the first
    place."""
    if isinstance(encoded, list):
        return encoded
    parts = encoded[1:-1].replace(_BETWEEN, _MARK).split(b"\n")
    if len(parts) == count:
        return parts
    return [*map(encode_message, json.loads(encoded))]


def encode_until_refused(messages: Iterable[Any]) -> tuple[list[bytes], TypeError | None]:
    """Each message's JSON up to the first that cannot be encoded, and why (None: none was refused)."""
    encoded: list[bytes] = []
    for message in messages:
        try:
            encoded.append(encode_message(message))
        except TypeError as refused:
            return encoded, refused
    return encoded, None

