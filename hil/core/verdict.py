"""The one verdict on a sensor sample: usable or not, and why.

:class:`hil.core.plausibility.Plausibility` judges each fix, heading, rate of turn and position
sigma once; the step, the filter, the alarm matrix and the counts all act on that one value, so a
sample is taken by the filter exactly when the gate counts it used, and an alarm is raised for
exactly the samples the filter went without.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from hil.base.quick_init import quick_init


class Reason(StrEnum):
    """Why a sample is not usable; the value is the key of ``GateState.refused`` and of the
    ``<sensor>.refused.<reason>`` events."""
    VALUE = "value"        # not finite, or no local position
    QUALITY = "quality"    # a GGA quality the mission does not steer on (hil.base.fix_quality)
    MODE = "mode"          # a THS mode the mission does not steer on
    AREA = "area"          # a fix outside the operating area
    JUMP = "jump"          # beyond the innovation gate, or a heading change the boat cannot make
    RATE = "rate"          # a rate of turn beyond the boat's
    FROZEN = "frozen"      # a heading unchanged while the rate of turn says the boat turns


@quick_init
@dataclass(frozen=True, slots=True)
class Verdict:
    """usable: the filter takes the sample; reason and text say why not (None, "" when usable);
    reinitialise: usable after the filter is reset onto it; local_m: a fix's (north, east) in
    metres of the mission frame, computed once by the gate (None for other samples, or a fix with
    no finite local position)."""
    usable: bool
    reason: Reason | None = None
    text: str = ""
    reinitialise: bool = False
    local_m: tuple[float, float] | None = None


USABLE = Verdict(True)
"""The verdict on a usable sample that carries nothing else."""
