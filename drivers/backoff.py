"""The reconnect back-off every transport of the drivers uses (drivers/transport.py's line readers,
drivers/mavlink_link.py's MAVLink connection): waits that double from an initial one to a ceiling."""
from __future__ import annotations

from collections.abc import Iterator


def backoff_delays(initial_s: float, max_s: float) -> Iterator[float]:
    """Waits before successive reopen attempts (s): initial_s * 2**k, capped at max_s, forever.
    ValueError unless 0 < initial_s <= max_s (checked at once, not at the first wait)."""
    if not 0.0 < initial_s <= max_s:
        raise ValueError(f"back-off needs 0 < initial ({initial_s} s) <= max ({max_s} s)")
    return _doubling(initial_s, max_s)


def _doubling(delay_s: float, max_s: float) -> Iterator[float]:
    while True:
        yield delay_s
        delay_s = min(2.0 * delay_s, max_s)
