"""What every command group of `hil` shares: the one-line usage error, option types, log paths.

A bad file or option prints one line naming what and where and exits with status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
from datetime import UTC, datetime
from pathlib import Path

from hil.base.ranges import Range

EXIT_USAGE = 2
EXIT_NO_FIX = 3
"""A run (or the log of one) in which the DGPS never gave a usable fix: nothing was sailed."""


class UsageError(Exception):
    """A bad command-line option; str() is the one-line message."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not usage + message
        raise UsageError(f"{self.prog}: {message}")


def version_text() -> str:
    """`hil --version`: the package's version, and `git describe` of the source tree it runs from
    when that is a git checkout with git installed (an editable install, a development tree)."""
    import subprocess

    from hil import __version__

    source = Path(__file__).resolve().parents[2]
    try:
        described = subprocess.run(["git", "-C", str(source), "describe", "--tags", "--always",
                                    "--dirty"], capture_output=True, text=True, timeout=5.0)
    except (OSError, subprocess.SubprocessError):
        described = None
    tail = (f" (git {described.stdout.strip()})"
            if described is not None and described.returncode == 0 and described.stdout.strip() else "")
    return f"hil {__version__}{tail}"


class VersionAction(argparse.Action):
    """--version: print :func:`version_text` and exit 0 (asked for only when the option is given)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="print the version and exit"):
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit(0)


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


def within(range_: Range, whole: bool = False):
    """An option type: a finite number (an int if whole) inside range_ (hil.base.ranges.Range);
    a value outside is argparse's one line with the range's reason."""
    def parse(text: str) -> float:
        value = _number(text, whole=whole)
        problem = range_.problem(value)
        if problem:  # the text as given, as the other number options quote it
            raise argparse.ArgumentTypeError(problem.replace(f"got {value}", f"got {text!r}", 1))
        return value
    parse.__name__ = f"number {range_.text()}"
    return parse


def field_value(module: str, cls: str, name: str, whole: bool = False):
    """An option type checked against the Range of a settings field (module.cls.name), looked up
    only when the option is given, so that `hil --help` imports nothing heavy: the option takes
    what the file's field takes, from the one declaration."""
    def parse(text: str) -> float:
        import importlib

        from hil.config.strict_toml import field_range

        range_ = field_range(getattr(importlib.import_module(module), cls), name)
        try:
            return within(range_, whole)(text)
        except argparse.ArgumentTypeError as exc:  # named by the field too, as in a file
            raise argparse.ArgumentTypeError(f"{name} {exc}") from None
    parse.__name__ = name
    return parse


def input_file(text: str) -> str:
    """text, if it names a file that exists; else UsageError, the readers' own one line ("PATH: no
    such file", exit status 2). A command calls it where it would first read the file but before it
    imports what reads it (docs/architecture.md: the one-line errors import nothing heavy)."""
    if not os.path.exists(text):
        raise UsageError(f"{text}: no such file")
    return text


def mission_file(text: str | None) -> str | None:
    """input_file for a mission (None: the bundled default), but for a bare name (no suffix, no
    directory), which may name a bundled mission (hil.config.mission.load_mission) and is left to
    the reader."""
    if text is None:
        return text
    path = Path(text)
    if path.suffix == "" and path.parent == Path("."):
        return text
    return input_file(text)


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


# -- output paths ----------------------------------------------------------------------------
# Every file or directory a command writes is checked before the command does any work (a run, an
# identification, a batch): a path that cannot be written is one line and exit status 2, not a
# traceback after minutes of work. A missing parent directory is refused, never created (a typo in
# --log must not leave a new directory tree behind), but for logs/ itself, the default logs directory.

DEFAULT_LOGS_DIR = Path("logs")
"""The default --logs-dir, relative to where `hil` runs: the one missing parent that is made."""


def _cannot(path: Path, what: str, reason: str) -> UsageError:
    return UsageError(f"{what} {path}: cannot be written ({reason})")


def _probe_directory(directory: Path, path: Path, what: str) -> None:
    """That a file can be created in directory (an existing one): by creating one and removing it,
    the only test that holds for read-only mounts, /proc and permissions alike."""
    try:
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".hil-write-check-"):
            pass
    except OSError as exc:
        raise _cannot(path, what, f"{directory} takes no new file: {exc.strerror or exc}") from None


def check_output_file(path: str | Path, what: str = "output") -> Path:
    """The path, if a file can be written there: not a directory, its parent an existing directory
    in which a file can be created, the file itself (if it exists) writable. Else UsageError, one
    line naming ``what`` (the option, e.g. "--plot") and why."""
    path = Path(path)
    if path.is_dir():
        raise _cannot(path, what, "it is a directory; give a file name")
    parent = path.parent
    if parent == DEFAULT_LOGS_DIR and not parent.exists():
        check_output_dir(parent, what)  # the gateway's own logs/, made as the default paths make it
    if not parent.exists():
        raise _cannot(path, what, f"no directory {parent}; create it first")
    if not parent.is_dir():
        raise _cannot(path, what, f"{parent} is not a directory")
    if path.exists() and not os.access(path, os.W_OK):
        raise _cannot(path, what, "permission denied")
    _probe_directory(parent, path, what)
    return path


def check_output_dir(path: str | Path, what: str = "output directory", parents: bool = False) -> Path:
    """The path, if files can be written in it: an existing directory, or one whose parent exists
    (it is then created, as every command that writes into it would; with ``parents`` — a default
    path of the command's own, e.g. logs/<sweep>-<time> — its missing parents too); else
    UsageError, one line."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise _cannot(path, what, "it is a file, not a directory")
    if not path.exists():
        if not parents and not path.parent.is_dir():
            raise _cannot(path, what, f"no directory {path.parent}; create it first")
        try:
            path.mkdir(parents=parents)
        except FileExistsError:
            pass  # made meanwhile by another process: it is checked below like any other
        except OSError as exc:
            raise _cannot(path, what, f"it cannot be made in {path.parent}: "
                                      f"{exc.strerror or exc}") from None
    _probe_directory(path, path, what)
    return path
