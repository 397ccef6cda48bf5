"""What every command group of `hil` shares: the one-line usage error, option types, log paths.

A bad file or option prints one line naming what and where and exits with status 2, never a traceback.
"""
from __future__ import annotations

import argparse
from datetime import datetime, timezone
from pathlib import Path

EXIT_USAGE = 2
EXIT_NO_FIX = 3
"""A run (or the log of one) in which the DGPS never gave a usable fix: nothing was sailed."""


class UsageError(Exception):
    """A bad command-line option; str() is the one-line message."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not usage + message
        raise UsageError(f"{self.prog}: {message}")


def positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be > 0 seconds, got {text!r}")
    return value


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


def positive_factor(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def default_log_path(mission_name: str, logs_dir: Path) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    path = logs_dir / f"{mission_name}-{stamp}.mcap"
    n = 1
    while path.exists():
        n += 1
        path = logs_dir / f"{mission_name}-{stamp}-{n}.mcap"
    return path
