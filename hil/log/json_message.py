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
from functools import partial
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
