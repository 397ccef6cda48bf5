"""Standard manoeuvres as a mission mode of the gateway: zig-zag (IMO MSC.137(76)), rudder step,
turning circle. The same trial runs in the simulator and on the boat: in a trial mission the step
takes its rudder from the manoeuvre instead of the track controller, and holds the propeller at the
approach speed's steady setting f(u) (IMO: engine setting constant through the manoeuvre).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from hil.estimator import Estimate

TRIAL_KINDS = ("zigzag", "step", "turn")


@dataclass(frozen=True)
class TrialSettings:
    """A manoeuvre: kind, rudder amplitude (deg), heading change that triggers each zig-zag rudder
    reversal (deg, 0 = the amplitude, as in 10/10 and 20/20), approach speed (m/s), first rudder to
    starboard or port, time on a straight course before the manoeuvre (s), and its length (s)."""
    kind: str = "zigzag"
    amplitude_deg: float = 10.0
    switch_heading_deg: float = 0.0
    approach_speed_m_s: float = 0.5
    first_to_starboard: bool = True
    approach_s: float = 30.0
    duration_s: float = 600.0


@dataclass(frozen=True, slots=True)
class ManoeuvreOutput:
    rudder_cmd_deg: float
    finished: bool
    event: str | None = None  # a text for /events when the manoeuvre changes phase


class Manoeuvre(Protocol):
    def update(self, t_s: float, estimate: Estimate) -> ManoeuvreOutput: ...


def make_manoeuvre(settings: TrialSettings) -> Manoeuvre:
    raise NotImplementedError("manoeuvres are being written (issue 5 part 6)")
