"""What the gateway hands back to be logged: a topic, the time the value was produced, a message.

Times are seconds on the run's clock (simulated time in lockstep and replay, monotonic on the
boat); the log maps them to epoch nanoseconds. See hil/log/contract.py for the topics and their schemas.
"""
from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple


def quantize_s(t_s: float) -> float:
    """A run-clock time rounded to whole nanoseconds, the log's resolution.

    Every time the gateway sees is quantized so, which makes a replay from the log (times read back
    as integer ns) feed the step bit-identical floats: n / 1e9 is the same float on both sides.
    """
    return round(t_s * 1e9) / 1e9


LOG_LEVEL = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
"""foxglove.Log levels by name."""


class Record(NamedTuple):
    topic: str
    t_s: float
    message: dict[str, Any]


make_record = partial(tuple.__new__, Record)
"""make_record((topic, t_s, message)) is Record(topic, t_s, message) built without the call of
NamedTuple's Python ``__new__``: a third fewer instructions (callgrind) for the records every tick
makes (the estimate, the control, the truth, each sentence's raw text)."""


def event(t_s: float, level: str, name: str, message: str) -> Record:
    """An /events record (foxglove.Log; the log adds the timestamp)."""
    return Record("/events", t_s, {"level": LOG_LEVEL[level], "name": name, "message": message,
                                   "file": "", "line": 0})
