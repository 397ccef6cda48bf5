"""What every command group of `hil` shares: the one-line usage error, option types, log paths.

A bad file or option prints one line naming what and where and exits with status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import math
from datetime import UTC, datetime
from pathlib import Path

EXIT_USAGE = 2
EXIT_NO_FIX = 3
"""A run (or the log of one) in which the DGPS never gave a usable fix: nothing was sailed."""


class UsageError(Exception):
    """A bad command-line option; str() is the one-line message."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not usage + message
        raise UsageError(f"{self.prog}: {message}")


# -- number options --------------------------------------------------------------------------
# argparse ``type=`` functions, one family: a bad value is argparse's one line naming the option
# ("argument --speed: must be > 0, got '-1'"), which Parser.error turns into exit status 2.

def _number(text: str, *, whole: bool = False, minimum: float | None = None,
            exclusive: bool = False, unit: str = "") -> float:
    """text as a finite float (an int if whole), at least (above, if exclusive) minimum; unit names
    what the number counts in the messages ("seconds")."""
    of_unit = f" of {unit}" if unit else ""
    try:
        value = int(text) if whole else float(text)
    except ValueError:
        kind = "a whole number" if whole else "a number"
        raise argparse.ArgumentTypeError(f"must be {kind}{of_unit}, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number{of_unit}, got {text!r}")
    if minimum is not None and (value <= minimum if exclusive else value < minimum):
        bound = f"{'>' if exclusive else '>='} {minimum:g}{' ' + unit if unit else ''}"
        raise argparse.ArgumentTypeError(f"must be {bound}, got {text!r}")
    return value


def finite(text: str) -> float:
    """Any finite number."""
    return _number(text)


def positive(text: str) -> float:
    """A finite number > 0 (a speed, a factor, a length)."""
    return _number(text, minimum=0.0, exclusive=True)


def non_negative(text: str) -> float:
    """A finite number >= 0 (an offset, a delay)."""
    return _number(text, minimum=0.0)


def positive_seconds(text: str) -> float:
    """A finite duration > 0 s."""
    return _number(text, minimum=0.0, exclusive=True, unit="seconds")


def positive_int(text: str) -> int:
    """A whole number >= 1 (a count of workers)."""
    return int(_number(text, whole=True, minimum=1))


LIVE_DEFAULT = "127.0.0.1:8765"
"""--live without an address: loopback only (a host must be named to serve the network)."""


def live_address(text: str) -> tuple[str, int]:
    """--live [HOST:]PORT → (host, port); an empty host is 127.0.0.1."""
    host, _, port_text = text.rpartition(":")
    try:
        port = int(port_text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected [HOST:]PORT, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {text!r}")
    return host.strip("[]") or "127.0.0.1", port


def default_log_path(mission_name: str, logs_dir: Path) -> Path:
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    path = logs_dir / f"{mission_name}-{stamp}.mcap"
    n = 1
    while path.exists():
        n += 1
        path = logs_dir / f"{mission_name}-{stamp}-{n}.mcap"
    return path
