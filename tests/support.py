"""Helpers the end-to-end tests share: bounded waits (never fixed sleeps) and free loopback ports."""
from __future__ import annotations

import socket
import time
from collections.abc import Callable


def wait_until(predicate: Callable[[], object], what: str, timeout_s: float = 20.0) -> None:
    """Poll until predicate() is true; fail naming what was awaited after timeout_s (a bound for a
    loaded 2-core machine, not a timing assertion)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.01)


def free_port(kind: int) -> int:
    """A port on 127.0.0.1 that was free a moment ago (kind: socket.SOCK_DGRAM or SOCK_STREAM)."""
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]
