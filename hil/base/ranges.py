"""The allowed range of a number read from a file, declared next to the field it limits.

A field of a settings dataclass says what values make sense for it with ``Annotated``::

    sigma_m: Annotated[float, Range(0.0, 50.0, "DGPS noise: 0 (none) to a plain GPS's 50 m")] = 0.5

hil.config.strict_toml reads the mark and refuses a value outside, in one line naming the file,
the field, the range and its reason (exit status 2). The limits are what is physically sensible for
the Blue Lady, a 1:24 model (13.78 m, 23 t) on a lake, and this hardware; they keep every value the
step and the plant compute with far from overflow (the step never sees a number near 1e300).
This module is only the mark: it stands in hil.base so that sim/, drivers/ and hil/core/ can use it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Range:
    """minimum ≤ value ≤ maximum (None: no limit on that side; exclusive: the end itself refused);
    why: the reason, shown with a refusal."""
    minimum: float | None = None
    maximum: float | None = None
    why: str = ""
    exclusive_minimum: bool = False
    exclusive_maximum: bool = False

    def problem(self, value: float) -> str | None:
        """Why value is refused (one phrase), or None when it is inside."""
        if not math.isfinite(value):
            return f"must be a finite number, got {value!r}"
        low_bad = self.minimum is not None and (
            value < self.minimum or (self.exclusive_minimum and value == self.minimum))
        high_bad = self.maximum is not None and (
            value > self.maximum or (self.exclusive_maximum and value == self.maximum))
        if low_bad:
            bound = f"{'>' if self.exclusive_minimum else '>='} {self.minimum}"
        elif high_bad:
            bound = f"{'<' if self.exclusive_maximum else '<='} {self.maximum}"
        else:
            return None
        return f"must be {bound}, got {value}" + (f" ({self.why})" if self.why else "")

    def text(self) -> str:
        """The range as ``a <= x <= b``, ``x > a`` ..."""
        if self.minimum is None and self.maximum is None:
            return "finite"
        if self.minimum is None:
            return f"{'<' if self.exclusive_maximum else '<='} {self.maximum:g}"
        if self.maximum is None:
            return f"{'>' if self.exclusive_minimum else '>='} {self.minimum:g}"
        opening = "(" if self.exclusive_minimum else "["
        closing = ")" if self.exclusive_maximum else "]"
        return f"in {opening}{self.minimum:g}, {self.maximum:g}{closing}"
