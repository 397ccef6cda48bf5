"""The message-order check of ``mcap doctor --strict-message-order``, with the mcap library.

A log is in strict message order when the log times of its messages never decrease in file
order: across chunks and inside each one. Streaming readers (and rosbag2-style players) then
see time go forward without sorting. hil/log/mcaplog.py writes logs so; the tests check it here
(the Go ``mcap`` CLI is not installable on this machine).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.records import Message
from mcap.stream_reader import StreamReader


@dataclass(frozen=True)
class OrderReport:
    """messages: how many were read; backwards: how many had a log time below the one before,
    with the first of them (file position as message number, ns back) and the largest step back."""
    messages: int
    backwards: int
    first_backwards: tuple[int, int] | None
    largest_back_ns: int

    @property
    def ok(self) -> bool:
        return self.backwards == 0


def message_order(path: str | Path) -> OrderReport:
    """Read every message in file order (a non-seeking reader) and count steps back in log time."""
    previous = None
    count = backwards = largest = 0
    first = None
    with open(path, "rb") as stream:
        for record in StreamReader(stream).records:
            if not isinstance(record, Message):
                continue
            if previous is not None and record.log_time < previous:
                backwards += 1
                largest = max(largest, previous - record.log_time)
                if first is None:
                    first = (count, previous - record.log_time)
            previous = record.log_time if previous is None else max(previous, record.log_time)
            count += 1
    return OrderReport(count, backwards, first, largest)
