"""Standard manoeuvres as a mission mode of the gateway: zig-zag (IMO MSC.137(76)), rudder step,
turning circle. The same trial runs in the simulator and on the boat: in a trial mission the step
takes its rudder from the manoeuvre instead of the track controller, and holds the propeller at the
approach speed's steady setting f(u) (IMO: engine setting constant through the manoeuvre).

Phases (t from the first tick the gateway has a position and a heading):
- approach, ``approach_s``: rudder midships, straight course (IMO: "steady approach with zero yaw
  rate"); the heading at its end is the base course ψ0.
- execute: the rudder goes to the amplitude A on the first side. Rudder sign (hil/base/frames.py):
  positive δ turns the bow to port, so "to starboard" is δ = −A, and the heading change
  Δψ = wrap(ψ − ψ0) is positive to starboard.
- zigzag A/S (S = ``switch_heading_deg``, S = A when 0, as in 10/10 and 20/20): each time Δψ reaches
  S on the side the rudder turns towards, the rudder is reversed to A on the other side. The trial
  ends after ``reversals`` reversals once the heading turns back (the last overshoot is complete),
  or ``duration_s`` after execute.
- step: the rudder holds A for ``duration_s``.
- turn (turning circle): the rudder holds A until the heading has turned ``turn_heading_change_deg``
  (unwrapped; IMO: at least 540° so the steady circle is seen), or ``duration_s`` after execute.
The end sets the mission finished (rudder midships, propeller stopped: hil/core/step.py).

Event texts (the /events topic, name ``trial.phase``): the first one names the trial as
``TRIAL_TITLE_FORMAT`` does, so a log's report knows what was sailed (hil/report/trial_report.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Protocol

from hil.base.frames import wrap_deg
from hil.base.ranges import Range
from hil.core.estimator import Estimate

TRIAL_KINDS = ("zigzag", "step", "turn")
# First event of a trial: "trial zigzag 10/10 deg" (parsed back by hil.report.trial_report.trial_title)
TRIAL_TITLE_FORMAT = "trial {kind} {amplitude:g}/{switch:g} deg"


@dataclass(frozen=True)
class TrialSettings:
    """A manoeuvre: kind, rudder amplitude (deg), heading change that triggers each zig-zag rudder
    reversal (deg, 0 = the amplitude, as in 10/10 and 20/20), approach speed (m/s), first rudder to
    starboard or port, time on a straight course before the manoeuvre (s), and its length after
    execute (s). ``reversals``: zig-zag rudder reversals before the trial ends (0 = run for
    duration_s; IMO's 10/10 needs 2 for both overshoots). ``turn_heading_change_deg``: heading
    change (deg) that ends a turning circle."""
    kind: str = "zigzag"
    amplitude_deg: Annotated[float, Range(0.0, 35.0, "a rudder angle the steering gear reaches",
                                          exclusive_minimum=True)] = 10.0
    switch_heading_deg: Annotated[float, Range(0.0, 180.0, "heading change that reverses the rudder")] = 0.0
    approach_speed_m_s: Annotated[float, Range(0.0, 2.0, "the model sails at most about 1.2 m/s",
                                               exclusive_minimum=True)] = 0.5
    first_to_starboard: bool = True
    approach_s: Annotated[float, Range(0.0, 3600.0, "steady approach before the manoeuvre")] = 30.0
    duration_s: Annotated[float, Range(0.0, 86400.0, "a trial within a day", exclusive_minimum=True)] = 600.0
    reversals: Annotated[int, Range(0, 1000, "rudder reversals of a zig-zag (0: until the duration)")] = 0
    turn_heading_change_deg: Annotated[float, Range(0.0, 3600.0, "a turning circle of up to ten turns",
                                                    exclusive_minimum=True)] = 540.0

    def problems(self) -> list[str]:
        """What is out of range, one text per field ("field: reason"); empty when the settings are
        sound. (Not raised from __post_init__, so a mission file's loader can name the file.)"""
        out = [] if self.kind in TRIAL_KINDS else [
            f"kind: must be one of {', '.join(TRIAL_KINDS)}, got {self.kind!r}"]
        checks = {"amplitude_deg": (0.0 < self.amplitude_deg <= 35.0, "must be in (0, 35]"),
                  "switch_heading_deg": (0.0 <= self.switch_heading_deg < 180.0, "must be in [0, 180)"),
                  "approach_speed_m_s": (self.approach_speed_m_s > 0.0, "must be > 0"),
                  "approach_s": (self.approach_s >= 0.0, "must be >= 0"),
                  "duration_s": (self.duration_s > 0.0, "must be > 0"),
                  "reversals": (self.reversals >= 0, "must be >= 0"),
                  "turn_heading_change_deg": (self.turn_heading_change_deg > 0.0, "must be > 0")}
        for name, (ok, reason) in checks.items():
            value = getattr(self, name)
            if not (ok and math.isfinite(float(value))):
                out.append(f"{name}: {reason}, got {value!r}")
        return out

    @property
    def switch_deg(self) -> float:
        """The heading change that reverses a zig-zag's rudder (deg)."""
        return self.switch_heading_deg or self.amplitude_deg

    @property
    def first_rudder_deg(self) -> float:
        """The executed rudder angle, signed (positive turns the bow to port)."""
        return -self.amplitude_deg if self.first_to_starboard else self.amplitude_deg

    @property
    def title(self) -> str:
        return TRIAL_TITLE_FORMAT.format(kind=self.kind, amplitude=self.amplitude_deg,
                                         switch=self.switch_deg if self.kind == "zigzag" else 0)


@dataclass(frozen=True, slots=True)
class ManoeuvreOutput:
    rudder_cmd_deg: float
    finished: bool
    event: str | None = None  # a text for /events when the manoeuvre changes phase


class Manoeuvre(Protocol):
    def update(self, t_s: float, estimate: Estimate) -> ManoeuvreOutput: ...


class _Trial:
    """Approach, execute and the kind's own rudder law (module docstring)."""

    def __init__(self, settings: TrialSettings) -> None:
        self.settings = settings
        self.start_s: float | None = None
        self.execute_s: float | None = None
        self.base_course_deg = 0.0
        self.rudder_deg = 0.0
        self.turned_deg = 0.0  # unwrapped heading change since execute (deg, + to starboard)
        self._last_psi_deg = 0.0

    def update(self, t_s: float, estimate: Estimate) -> ManoeuvreOutput:
        s = self.settings
        if self.start_s is None:
            self.start_s = t_s
            return ManoeuvreOutput(0.0, False, f"{s.title}: approach {s.approach_s:g} s at "
                                               f"{s.approach_speed_m_s:g} m/s, rudder midships")
        if self.execute_s is None:
            if t_s - self.start_s < s.approach_s:
                return ManoeuvreOutput(0.0, False)
            self.execute_s = t_s
            self.base_course_deg = self._last_psi_deg = estimate.psi_deg
            self.rudder_deg = s.first_rudder_deg
            return ManoeuvreOutput(self.rudder_deg, False,
                                   f"execute: rudder {_side_text(self.rudder_deg)}, base course "
                                   f"{estimate.psi_deg:.1f} deg")
        self.turned_deg += wrap_deg(estimate.psi_deg - self._last_psi_deg)
        self._last_psi_deg = estimate.psi_deg
        if t_s - self.execute_s >= s.duration_s:
            return ManoeuvreOutput(0.0, True, f"end: {s.duration_s:g} s after execute")
        return self._law(t_s, estimate)

    def _law(self, t_s: float, estimate: Estimate) -> ManoeuvreOutput:
        return ManoeuvreOutput(self.rudder_deg, False)


class ZigZag(_Trial):
    """Rudder to ±A, reversed each time the heading change reaches ±S (IMO MSC.137(76), 10/10, 20/20)."""

    def __init__(self, settings: TrialSettings) -> None:
        super().__init__(settings)
        self.reversal_count = 0
        self._peak_deg = 0.0

    def _law(self, t_s: float, estimate: Estimate) -> ManoeuvreOutput:
        s = self.settings
        change_deg = wrap_deg(estimate.psi_deg - self.base_course_deg)
        # rudder to starboard (δ < 0) turns the heading change positive
        towards = -math.copysign(1.0, self.rudder_deg)
        if s.reversals and self.reversal_count >= s.reversals:
            # the last overshoot ends when the heading stops moving away (its peak passed)
            away = -towards * change_deg  # the reversed rudder pulls against the motion
            if away > self._peak_deg:
                self._peak_deg = away
            elif away < self._peak_deg - 0.5:
                return ManoeuvreOutput(0.0, True, f"end: {self.reversal_count} reversals, "
                                                  "last overshoot complete")
            return ManoeuvreOutput(self.rudder_deg, False)
        if towards * change_deg >= s.switch_deg:
            self.rudder_deg = -self.rudder_deg
            self.reversal_count += 1
            self._peak_deg = -math.inf
            return ManoeuvreOutput(self.rudder_deg, False,
                                   f"reversal {self.reversal_count}: heading change "
                                   f"{change_deg:+.1f} deg, rudder {_side_text(self.rudder_deg)}")
        return ManoeuvreOutput(self.rudder_deg, False)


class TurningCircle(_Trial):
    """Rudder held at A until the heading has turned turn_heading_change_deg."""

    def _law(self, t_s: float, estimate: Estimate) -> ManoeuvreOutput:
        if abs(self.turned_deg) >= self.settings.turn_heading_change_deg:
            return ManoeuvreOutput(0.0, True, f"end: heading turned {self.turned_deg:+.0f} deg")
        return ManoeuvreOutput(self.rudder_deg, False)


def make_manoeuvre(settings: TrialSettings) -> Manoeuvre:
    """The manoeuvre of a trial mission, fresh (its clock starts at its first update)."""
    if settings.kind == "zigzag":
        return ZigZag(settings)
    if settings.kind == "turn":
        return TurningCircle(settings)
    return _Trial(settings)  # step: the rudder holds the executed angle


def _side_text(rudder_deg: float) -> str:
    side = "port" if rudder_deg > 0 else "starboard"
    return f"{abs(rudder_deg):g} deg to {side} ({rudder_deg:+g})"


# A trial's route: one leg along the initial heading, far longer than any trial sails, so guidance
# (which still runs: its cross-track is logged) never finishes the mission during a manoeuvre (m).
TRIAL_LEG_M = 10_000.0
TRIAL_ACCEPTANCE_RADIUS_M = 30.0
# Time allowed after the manoeuvre's own end before a run is cut off (s).
TRIAL_MARGIN_S = 60.0


def trial_mission(mission, settings: TrialSettings):
    """``mission`` (a hil.config.mission.Mission) turned into a trial: the manoeuvre, a route of one long leg
    from the simulated start along its heading at the approach speed, the simulated boat started at
    that speed, and a duration that covers approach and manoeuvre. On the boat only the [trial]
    table matters: the approach starts wherever the boat is."""
    import dataclasses

    from hil.core.guidance import Route

    initial = dataclasses.replace(mission.sim.initial, u_m_s=settings.approach_speed_m_s)
    heading_rad = math.radians(initial.psi_deg)
    end = (initial.north_m + TRIAL_LEG_M * math.cos(heading_rad),
           initial.east_m + TRIAL_LEG_M * math.sin(heading_rad))
    route = Route(waypoints_m=((initial.north_m, initial.east_m), end),
                  acceptance_radii_m=(TRIAL_ACCEPTANCE_RADIUS_M,) * 2,
                  leg_speeds_m_s=(settings.approach_speed_m_s,))
    return dataclasses.replace(
        mission, trial=settings, route=route,
        max_duration_s=max(mission.max_duration_s,
                           settings.approach_s + settings.duration_s + TRIAL_MARGIN_S),
        sim=dataclasses.replace(mission.sim, initial=initial))


# -- did the zig-zag reverse? (IMO MSC.137(76): each rudder switch must turn the heading) ----------
RUDDER_ACTIVE_DEG = 1.0     # |δ| above this is the rudder put over (noise and a small bias below)
TURN_BACK_DEG = 0.5         # the heading turned at a switch: it came back this far from its peak
STALL_FACTOR = 2.0          # an unfinished last half-cycle this many times the longest whole one
STILL_TURNING_DEG_S = 0.05  # heading change still growing this fast at the end: cut short, not stalled


@dataclass(frozen=True)
class ReversalCheck:
    """Whether a zig-zag's heading reversed at each rudder switch (``check_zigzag_reversals``).

    switches: one dict per rudder switch {n, t_s, heading_change_deg (at the switch, + towards
    the side the rudder had turned it), peak_deg (the furthest it went after the switch, same
    sign), turned (bool)}; failed_switch: the number n of the first switch that failed (0: before
    the first switch — the heading never reached it), None when passed or not judged; reason: one
    line."""
    passed: bool | None  # None: not judged (the record ended before the first switch was due)
    switches: tuple[dict, ...]
    failed_switch: int | None
    reason: str

    def to_json_dict(self) -> dict:
        return {"passed": self.passed, "failed_switch": self.failed_switch, "reason": self.reason,
                "switches": [dict(s) for s in self.switches]}


def check_zigzag_reversals(t_s, rudder_deg, psi_deg, switch_deg: float | None = None,
                           end_by_time: bool = True) -> ReversalCheck:
    """The IMO zig-zag's own test of a record (t s, rudder δ deg, heading ψ deg): the heading
    change c (counted + towards the first rudder's turn, from ψ at execute) must reach the
    switching angle S on each side and, at each rudder switch, turn: after switch n it stops
    moving away, peaks and comes back at least TURN_BACK_DEG before the next switch.

    Shared by `hil trial` (hil.report.trial_report) and the identification's verdict (a
    never-reversed zig-zag is refused): it needs only the three arrays. switch_deg None: S is
    not checked (only the turns and the stall). Failed when the rudder never switched (the
    heading never reached S), when the heading did not turn at a switch, or when the last
    half-cycle, unfinished at the end of the record, lasted STALL_FACTOR times the longest whole
    one without reaching the switch (end_by_time False: the record ended on the trial's own
    "last overshoot complete", which is not a stall). A last switch the record ends too soon
    after to show its turn (within STALL_FACTOR times the longest whole half-cycle) is not judged.
    """
    import numpy as np

    t, delta = np.asarray(t_s, dtype=float), np.asarray(rudder_deg, dtype=float)
    psi = np.rad2deg(np.unwrap(np.deg2rad(np.asarray(psi_deg, dtype=float))))
    active = np.flatnonzero(np.abs(delta) > RUDDER_ACTIVE_DEG)
    if active.size == 0:
        return ReversalCheck(False, (), 0, "the rudder was never put over")
    execute = int(active[0])
    change = -np.sign(delta[execute]) * (psi - psi[execute])  # starboard rudder (δ < 0) turns ψ up
    signs = np.sign(delta[active])
    switch_idx = [int(active[j]) for j in np.flatnonzero(np.diff(signs) != 0) + 1]
    bounds = [execute] + switch_idx + [t.size - 1]
    if not switch_idx:
        if end_by_time and _still_turning(t, change, execute):
            return ReversalCheck(None, (), None, _cut_before_first_switch(t, change, execute, switch_deg))
        return ReversalCheck(False, (), 0, _never_reached(t, change, execute, switch_deg))
    # the longest whole half-cycle (execute to switch 1, switch to switch): how long the heading
    # may take before a record's end is a stall rather than a cut
    longest_s = float(np.max(np.diff(t[bounds[:-1]])))
    switches = []
    for n, j in enumerate(switch_idx, start=1):
        side = 1.0 if n % 2 == 1 else -1.0  # the side the rudder before switch n turned to
        after = side * change[j:bounds[n + 1] + 1]
        peak = int(np.argmax(after))
        turned = bool(after[peak] - after[-1] >= TURN_BACK_DEG) and peak < after.size - 1
        switches.append({"n": n, "t_s": float(t[j]), "heading_change_deg": float(side * change[j]),
                         "peak_deg": float(after[peak]), "turned": turned})
        last = n == len(switch_idx)
        cut_short = last and (not end_by_time or t[-1] - t[j] <= STALL_FACTOR * longest_s)
        if not turned and not cut_short:
            return ReversalCheck(False, tuple(switches), n, _not_turned(switches[-1], t[-1]))
    return _last_half_cycle(t, change, bounds, tuple(switches), switch_deg, end_by_time, longest_s)


def _still_turning(t, change, execute: int) -> bool:
    """Whether the heading change was still growing towards the switch at the record's end (over
    its last quarter, at least 10 s): a trial cut short by its duration, not a stalled one."""
    import numpy as np

    window_s = max(10.0, 0.25 * (t[-1] - t[execute]))
    k = max(execute, int(np.searchsorted(t, t[-1] - window_s)))
    if t[-1] - t[k] <= 0.0:
        return False
    return (change[-1] - change[k]) / (t[-1] - t[k]) > STILL_TURNING_DEG_S


def _cut_before_first_switch(t, change, execute: int, switch_deg: float | None) -> str:
    target = f"the switching angle {switch_deg:g} deg" if switch_deg else "a switch"
    return (f"not judged: the record ended {t[-1] - t[execute]:.0f} s after execute with the heading "
            f"change at {float(change[-1]):.1f} deg, still turning towards {target} (a longer "
            "--duration)")


def _never_reached(t, change, execute: int, switch_deg: float | None) -> str:
    import numpy as np

    reached = float(np.max(change[execute:]))
    target = f"the switching angle {switch_deg:g} deg" if switch_deg else "a switch"
    return (f"never reversed: the heading change reached only {reached:.1f} deg of {target} in "
            f"{t[-1] - t[execute]:.0f} s after execute (the rudder cannot overcome the steady yaw "
            "moment: a higher speed or a larger amplitude)")


def _not_turned(switch: dict, end_s: float) -> str:
    return (f"switch {switch['n']} at t = {switch['t_s']:.1f} s did not turn the heading: it went on "
            f"to {switch['peak_deg']:.1f} deg and had not come back {TURN_BACK_DEG:g} deg by "
            f"t = {end_s:.1f} s")


def _last_half_cycle(t, change, bounds: list[int], switches: tuple[dict, ...],
                     switch_deg: float | None, end_by_time: bool, longest_s: float) -> ReversalCheck:
    """Passed, unless the unfinished half-cycle after the last switch stalled (STALL_FACTOR)."""
    import numpy as np

    last = t[bounds[-1]] - t[bounds[-2]]
    n = len(switches)
    side = -1.0 if n % 2 == 1 else 1.0  # where the heading goes after the last switch
    reached = float(np.max(side * change[bounds[-2]:]))
    if end_by_time and last > STALL_FACTOR * longest_s and (
            switch_deg is None or reached < switch_deg - max(1.0, 0.1 * switch_deg)):
        return ReversalCheck(False, switches, n + 1,
                             f"switch {n + 1} never came: {last:.0f} s after switch {n} the heading "
                             f"change reached only {reached:.1f} deg on the other side")
    return ReversalCheck(True, switches, None,
                         f"the heading reversed at each of the {n} rudder switches")
