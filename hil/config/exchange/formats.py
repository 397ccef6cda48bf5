"""Which format module reads a file: by its suffix, else by its first characters."""
from __future__ import annotations

from pathlib import Path

from hil.config.exchange import gpx, plan, waypoints
from hil.config.exchange.georoute import GeoRoute, ImportDefaults, merge_repeats
from hil.config.strict_toml import ConfigError

FORMATS = {"plan": plan, "waypoints": waypoints, "gpx": gpx}
"""Format name → module, in the order `hil mission export --format` lists them."""
SUFFIXES = {".plan": "plan", ".waypoints": "waypoints", ".txt": "waypoints", ".gpx": "gpx"}


def format_of(path: str | Path, text: str) -> str:
    """The format of a file: by its suffix, else by its first characters; ConfigError if neither."""
    known = SUFFIXES.get(Path(path).suffix.lower())
    if known is not None:
        return known
    head = text.lstrip()
    if head.startswith("{"):
        return "plan"
    if head.startswith("QGC WPL"):
        return "waypoints"
    if head.startswith("<"):
        return "gpx"
    raise ConfigError(path, "", "not a .plan (JSON), QGC WPL .waypoints or GPX file "
                                f"(suffix {Path(path).suffix or 'none'}, content not recognised)")


def read_text(path: str | Path) -> str:
    """A file's text, or a one-line ConfigError."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ConfigError(path, "", "no such file") from None
    except IsADirectoryError:
        raise ConfigError(path, "", "is a directory") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "", f"cannot be read ({exc})") from None


def read_route(path: str | Path, defaults: ImportDefaults = ImportDefaults()) -> GeoRoute:
    """The route of a planning file of any of the three formats, repeated waypoints merged
    (ConfigError for a bad file)."""
    text = read_text(path)
    return merge_repeats(FORMATS[format_of(path, text)].read(path, text, defaults))
