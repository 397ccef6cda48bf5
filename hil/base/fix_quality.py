"""What a sensor says of its own sample: GGA fix qualities, THS and RMC modes, written down once.

Every room reads this table: the decoder (drivers/nmea.py: which quality is "no fix", which modes
exist), the gates before the filter (hil/core/plausibility.py: which are usable for steering), the
alarm matrix (hil/core/alarms.py: a degraded fix or one that is not of the boat), the counts and
``hil nmea check`` (hil/run: the text shown, e.g. "quality 8 (simulator)"). The reasons for the
defaults are in docs/nmea.md ("Which fixes and headings steer").

Usable by default, for a demanding user steering a 1:24 model: GGA 2 DGPS, 4 RTK fixed, 5 RTK
float (a differential or carrier-phase solution) and THS mode A (autonomous) and HDT (no mode).
Not usable: 1 GPS and 3 PPS (autonomous fixes, metres of error), 6 dead reckoning and THS E
(the sensor's own extrapolation, not a measurement), 7 manual input, 8 simulator, THS M, S. A
mission may choose otherwise (``[failsafe] fix_qualities``, ``heading_modes``): :class:`Acceptance`.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class FixQuality:
    """One GGA fix quality: code, name; usable: steers by default; of_the_boat: the receiver's own
    position of the boat (a satellite fix or its dead reckoning), as opposed to a position typed in
    or simulated, which says nothing of where the boat is; fix: a position at all (0 is none)."""
    code: int
    name: str
    usable: bool
    of_the_boat: bool
    fix: bool = True


GGA_QUALITIES = {quality.code: quality for quality in (
    FixQuality(0, "no fix", usable=False, of_the_boat=False, fix=False),
    FixQuality(1, "GPS", usable=False, of_the_boat=True),
    FixQuality(2, "DGPS", usable=True, of_the_boat=True),
    FixQuality(3, "PPS", usable=False, of_the_boat=True),
    FixQuality(4, "RTK fixed", usable=True, of_the_boat=True),
    FixQuality(5, "RTK float", usable=True, of_the_boat=True),
    FixQuality(6, "dead reckoning", usable=False, of_the_boat=True),
    FixQuality(7, "manual input", usable=False, of_the_boat=False),
    FixQuality(8, "simulator", usable=False, of_the_boat=False),
)}
"""NMEA 0183 GGA field 6, 0 to 8 (a larger value is out of range for the decoder)."""
HIGHEST_QUALITY = max(GGA_QUALITIES)


@dataclass(frozen=True, slots=True)
class HeadingMode:
    """One THS mode indicator: letter, name; usable: steers by default; of_the_boat: the gyro's
    own heading of the boat (measured or its dead reckoning), as opposed to one typed in or
    simulated; valid: the gyro does not itself call the heading invalid (V does)."""
    letter: str
    name: str
    usable: bool
    of_the_boat: bool
    valid: bool = True


THS_MODES = {mode.letter: mode for mode in (
    HeadingMode("A", "autonomous", usable=True, of_the_boat=True),
    HeadingMode("E", "estimated", usable=False, of_the_boat=True),
    HeadingMode("M", "manual input", usable=False, of_the_boat=False),
    HeadingMode("S", "simulator", usable=False, of_the_boat=False),
    HeadingMode("V", "invalid", usable=False, of_the_boat=False, valid=False),
)}
"""THS field 2 (NMEA 0183 3.0+). HDT carries no mode: its Heading sample has mode "" (usable)."""
HDT_MODE = ""

RMC_MODES = {"A": "autonomous", "D": "differential", "E": "estimated", "F": "float RTK",
             "M": "manual input", "N": "no fix", "P": "precise", "R": "RTK fixed",
             "S": "simulator", "V": "invalid"}
"""RMC mode indicator (NMEA 2.3+). RMC is logged, not steered on: only N and V matter (no fix)."""
RMC_NO_FIX_MODES = ("N", "V")


def quality_text(code: int) -> str:
    """"quality 8 (simulator)": how a GGA quality is shown everywhere."""
    quality = GGA_QUALITIES.get(code)
    return f"quality {code} ({quality.name if quality else 'unknown'})"


def mode_text(letter: str) -> str:
    """"mode E (estimated)": how a THS mode is shown everywhere."""
    mode = THS_MODES.get(letter)
    return f"mode {letter} ({mode.name if mode else 'unknown'})"


DEFAULT_FIX_QUALITIES = "".join(str(q.code) for q in GGA_QUALITIES.values() if q.usable)
DEFAULT_HEADING_MODES = "".join(m.letter for m in THS_MODES.values() if m.usable)
_SETTABLE_QUALITIES = "".join(str(q.code) for q in GGA_QUALITIES.values() if q.fix)
_SETTABLE_MODES = "".join(m.letter for m in THS_MODES.values() if m.valid)


def acceptance_problems(fix_qualities: str, heading_modes: str) -> list[str]:
    """"field: reason" for a choice of usable qualities or modes that is not one (empty if good)."""
    found = []
    if not fix_qualities or any(c not in _SETTABLE_QUALITIES for c in fix_qualities):
        found.append(f"fix_qualities: must be GGA qualities {_SETTABLE_QUALITIES[0]}-"
                     f"{_SETTABLE_QUALITIES[-1]} such as \"{DEFAULT_FIX_QUALITIES}\", "
                     f"got {fix_qualities!r}")
    if not heading_modes or any(c not in _SETTABLE_MODES for c in heading_modes):
        found.append(f"heading_modes: must be THS modes from {', '.join(_SETTABLE_MODES)}, "
                     f"got {heading_modes!r}")
    return found


@dataclass(frozen=True, slots=True)
class Acceptance:
    """Which GGA qualities and THS modes steer: the table's defaults or the mission's choice."""
    fix_qualities: frozenset[int]
    heading_modes: frozenset[str]

    @classmethod
    def of(cls, fix_qualities: str = DEFAULT_FIX_QUALITIES,
           heading_modes: str = DEFAULT_HEADING_MODES) -> Acceptance:
        """From the settings' texts ("245", "A"); ValueError naming the field if not valid."""
        problems = acceptance_problems(fix_qualities, heading_modes)
        if problems:
            raise ValueError(problems[0])
        return cls(frozenset(int(c) for c in fix_qualities), frozenset(heading_modes))

    def fix_usable(self, quality: int) -> bool:
        return quality in self.fix_qualities

    def heading_usable(self, mode: str) -> bool:
        return mode == HDT_MODE or mode in self.heading_modes

    def usable_text(self) -> str:
        """"qualities 2, 4, 5": what steers, for the operator."""
        return "qualities " + ", ".join(str(q) for q in sorted(self.fix_qualities))


DEFAULT_ACCEPTANCE = Acceptance.of()
