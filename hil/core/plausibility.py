"""Plausibility before the filter: which samples may reach the estimator. No I/O, no clocks.

A decoded sample is a well-formed sentence, not yet a true one. Before the step feeds it to the
Kalman filter, :class:`Plausibility` judges it by what it says about itself and by what a 1:24 model
on Lake Silm can do, and returns its one :class:`hil.core.verdict.Verdict`: usable or not, why (a
:class:`~hil.core.verdict.Reason` and a text), and whether the filter is to be reset onto it. The
step, the filter, the alarm matrix and the counts act on that verdict alone: a sample is counted
``used`` exactly when the filter takes it, and the gates' own clocks (the last fix and heading used,
from which the jump gates' Δt runs) follow the samples the filter took. Every refusal is counted
per reason and logged as an event named ``<sensor>.refused.<reason>``; the first of each name is
logged at once, later ones at most every :data:`EVENT_INTERVAL_S` per name, with the count since
the last.

DGPS fix (GGA), in order:

- ``value``: a coordinate that is not finite, or a local position that is not (error);
- ``quality``: a GGA quality the mission does not steer on (``[failsafe] fix_qualities``; by
  default 2 DGPS, 4 RTK fixed, 5 RTK float: :mod:`hil.base.fix_quality`, reasons in docs/nmea.md).
  The first fix of each refused quality gives its own message ("DGPS reports simulator (GGA
  quality 8)"): an error for a position that is not of the boat (7 manual, 8 simulator), a warning
  for a receiver's degraded one (1 GPS, 3 PPS, 6 dead reckoning);
- ``area``: outside the operating area, the route's bounding box grown by
  ``operating_margin_m`` (default 2 km) on every side (error). Refused however many arrive: no
  boat on the lake is there, so the run never starts steering on such a fix;
- ``jump``: the innovation gate (warning). With ν = z − ẑ the fix minus the filter's predicted
  position at the fix's time, the gate is the chi-square test d² = νᵀ S⁻¹ ν ≤ ``position_gate_chi2``
  (2 degrees of freedom; default 18.42, p = 10⁻⁴) on S = s² I with
  s² = σ_fix² + σ_pred² + (½ a_max Δt²)². This is the documented equivalent for the paper's fixed
  gain, which has no covariance of its own: σ_fix is the GST σ (the larger axis) or
  ``position_sigma_m``, σ_pred = ``prediction_sigma_m`` the filter's own steady-state error, and
  the last term the prediction error an unmodelled acceleration a_max = ``max_acceleration_m_s2``
  builds up over Δt, the time since the last fix used. Defaults give a gate of 9.6 m at 2 Hz,
  about 190 m after 30 s of dead reckoning. The estimate meanwhile keeps dead-reckoning (a refused
  fix does not count as a fix for the failsafes).

  After ``reinit_after`` consecutive jump refusals the gate asks whether the refused fixes are
  self-consistent: every step between successive ones no longer than ``max_speed_m_s`` · Δt +
  ``consistency_m``. If so, the receiver has moved on (a datum change, a bad first fix) and the
  verdict is usable with ``reinitialise`` set (the step resets the filter onto the fix) and a
  ``dgps.reinitialised`` warning; if not, refusals go on.

Heading (HDT, THS): ``value`` (not finite, error), ``mode`` (a THS mode the mission does not
steer on, ``[failsafe] heading_modes``, by default A only; HDT has no mode and is a heading; the
first of each mode an error for M, S, a warning for E),
``jump``: a change from the last heading used larger than the boat can turn,
|wrap(ψ − ψ_last)| > ``heading_noise_deg`` + ``max_yaw_rate_deg_s`` · Δt (warning), with the same
re-initialisation after ``reinit_after`` consecutive self-consistent refusals (successive refused
headings within that same bound of each other); ``frozen``: the same value for
``[failsafe] frozen_heading_s`` while the last rate of turn used is at least ``frozen_rate_deg_s``
(:class:`FrozenHeading`; the alarm matrix raises ``heading.frozen`` on it).

Rate of turn (ROT): ``value`` (not finite), ``rate`` (|r| > ``max_yaw_rate_deg_s``).
Position sigma (GST): ``value`` (not finite or negative).

State for the counts (/diagnostics, the run summary): ``gate.dgps`` and ``gate.gyro`` are
:class:`GateState` objects with ``used`` (fixes, headings the filter took), ``refused`` (a Counter
by reason), ``consecutive`` (refusals since the last sample used) and ``refusing`` (the last sample
judged was refused); ``counts()`` is all of it as plain dicts.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from hil.base.fix_quality import GGA_QUALITIES, THS_MODES, Acceptance, mode_text, quality_text
from hil.base.frames import LocalFrame, wrap_deg
from hil.base.samples import Heading, PositionFix, PositionSigma, RateOfTurn, Sample
from hil.core.alarms import FailsafeSettings
from hil.core.records import Record, event
from hil.core.verdict import USABLE, Reason, Verdict

EVENT_INTERVAL_S = 10.0
"""After the first event of a name, at most one per this many seconds (of sample time) per name."""


def not_usable(sample: Sample, acceptance: Acceptance) -> str | None:
    """Why a sample is, by its own quality or mode, not usable for steering ("quality 8
    (simulator)", "mode E (estimated)"), or None. The grading of the first gates, without route or
    history: what ``hil nmea check`` applies to a capture."""
    if isinstance(sample, PositionFix) and not acceptance.fix_usable(sample.quality):
        return quality_text(sample.quality)
    if isinstance(sample, Heading) and not acceptance.heading_usable(sample.mode):
        return mode_text(sample.mode)
    return None


@dataclass(frozen=True)
class PlausibilitySettings:
    """The gates' settings (mission table ``[plausibility]``; see the module docstring)."""
    operating_margin_m: float = 2000.0
    position_gate_chi2: float = 18.42
    position_sigma_m: float = 1.0
    prediction_sigma_m: float = 2.0
    max_acceleration_m_s2: float = 0.1
    max_speed_m_s: float = 3.0
    consistency_m: float = 6.0
    reinit_after: int = 10
    heading_noise_deg: float = 3.0
    max_yaw_rate_deg_s: float = 10.0

    def problems(self) -> list[str]:
        """"field: reason" for every setting out of its range (empty when all are good)."""
        found = [f"{name}: must be > 0, got {getattr(self, name)}"
                 for name in ("operating_margin_m", "position_gate_chi2", "position_sigma_m",
                              "prediction_sigma_m", "max_acceleration_m_s2", "max_speed_m_s",
                              "consistency_m", "heading_noise_deg", "max_yaw_rate_deg_s")
                 if not (getattr(self, name) > 0.0 and math.isfinite(getattr(self, name)))]
        if self.reinit_after < 2:
            found.append(f"reinit_after: must be >= 2 (fixes that agree with each other), "
                         f"got {self.reinit_after}")
        return found


@dataclass
class GateState:
    """One sensor's gate: samples the filter took (``used``), refusals by reason (``detail``:
    quality and mode refusals by value, e.g. "quality 8 (simulator)"), the current run of
    refusals."""
    used: int = 0
    refused: Counter = field(default_factory=Counter)
    detail: Counter = field(default_factory=Counter)
    consecutive: int = 0
    reinitialised: int = 0

    @property
    def refusing(self) -> bool:
        """True while the last sample judged was refused."""
        return self.consecutive > 0

    def as_dict(self) -> dict:
        return {"used": self.used, "refused": dict(self.refused), "detail": dict(self.detail),
                "consecutive": self.consecutive,
                "refusing": self.refusing, "reinitialised": self.reinitialised}


@dataclass(frozen=True)
class OperatingArea:
    """A box in local metres (north, east) around the route."""
    north_min_m: float
    north_max_m: float
    east_min_m: float
    east_max_m: float

    @classmethod
    def around(cls, waypoints_m: tuple[tuple[float, float], ...], margin_m: float) -> OperatingArea:
        norths = [n for n, _ in waypoints_m]
        easts = [e for _, e in waypoints_m]
        return cls(min(norths) - margin_m, max(norths) + margin_m,
                   min(easts) - margin_m, max(easts) + margin_m)

    def contains(self, north_m: float, east_m: float) -> bool:
        return (self.north_min_m <= north_m <= self.north_max_m
                and self.east_min_m <= east_m <= self.east_max_m)


class EventLimiter:
    """First event of a kind at once, then at most one per EVENT_INTERVAL_S (of the times given),
    the next one saying how many were held back. The kind is the event's name unless a key is
    given (hil.run.intake limits per name and sentence type)."""

    def __init__(self) -> None:
        self._last_s: dict[str, float] = {}
        self._held: Counter[str] = Counter()

    def event(self, t_s: float, level: str, name: str, text: str, force: bool = False,
              key: str | None = None) -> Record | None:
        """The event, or None while its kind is held back; force: emit now whatever the limit."""
        kind = name if key is None else key
        last = self._last_s.get(kind)
        if not force and last is not None and t_s - last < EVENT_INTERVAL_S:
            self._held[kind] += 1
            return None
        held = self._held.pop(kind, 0)
        self._last_s[kind] = t_s
        return event(t_s, level, name, text + (f" ({held} more since the last such event)"
                                               if held else ""))


class FrozenHeading:
    """A gyro whose heading stopped changing while its rate of turn says the boat turns: the same
    value for hold_s while |rate| ≥ min_rate_deg_s (once frozen, until the value changes, whatever
    the rate). ``[failsafe] frozen_heading_s`` and ``frozen_rate_deg_s`` (hil.core.alarms)."""

    def __init__(self, hold_s: float, min_rate_deg_s: float) -> None:
        self.hold_s, self.min_rate_deg_s = hold_s, min_rate_deg_s
        self.rate_deg_s: float | None = None   # the last rate of turn used (None: none, or invalid)
        self.frozen = False
        self._last_deg: float | None = None
        self._last_t_s = -math.inf
        self._since_s: float | None = None

    def judge(self, t_s: float, heading_deg: float) -> str | None:
        """Why this heading is frozen (the text of the alarm), or None."""
        previous_s, self._last_t_s = self._last_t_s, t_s
        same = heading_deg == self._last_deg
        self._last_deg = heading_deg
        if not same or not (self.frozen or (self.rate_deg_s is not None
                                            and abs(self.rate_deg_s) >= self.min_rate_deg_s)):
            self._since_s, self.frozen = None, False  # moving, or not turning: not frozen
            return None
        if self._since_s is None:
            self._since_s = previous_s
        if t_s - self._since_s >= self.hold_s - 1e-9:
            self.frozen = True
        if not self.frozen:
            return None
        rate = "" if self.rate_deg_s is None else f" while turning at {self.rate_deg_s:+.2f} °/s"
        return f"{heading_deg:.2f}° unchanged for {t_s - self._since_s:.1f} s{rate}"


class Plausibility:
    """The gates between the decoded samples and the estimator (see the module docstring).
    failsafe: the mission's ``[failsafe]``, for the usable qualities and modes and the frozen
    heading's limits."""

    def __init__(self, settings: PlausibilitySettings, frame: LocalFrame,
                 waypoints_m: tuple[tuple[float, float], ...],
                 failsafe: FailsafeSettings = FailsafeSettings()) -> None:
        self.settings = settings
        self.frame = frame
        self.acceptance = failsafe.acceptance()
        self.area = OperatingArea.around(waypoints_m, settings.operating_margin_m)
        self.dgps = GateState()
        self.gyro = GateState()
        self.frozen = FrozenHeading(failsafe.frozen_heading_s, failsafe.frozen_rate_deg_s)
        self._limiter = EventLimiter()
        self._last_fix: tuple[float, float, float] | None = None    # t_s, north, east used
        self._refused_fixes: list[tuple[float, float, float]] = []  # consecutive jump refusals
        self._last_heading: tuple[float, float] | None = None       # t_s, heading used
        self._refused_headings: list[tuple[float, float]] = []
        self._sigma_m: float | None = None
        self._qualities_seen: set[int] = set()
        self._modes_seen: set[str] = set()

    def counts(self) -> dict:
        """Both sensors' gate state as plain dicts (for /diagnostics and the run summary)."""
        return {"dgps": self.dgps.as_dict(), "gyro": self.gyro.as_dict()}

    def rate_of_turn_lost(self) -> None:
        """The gyro reports its rate of turn invalid: no rate to judge a frozen heading by."""
        self.frozen.rate_deg_s = None

    # -- the verdicts ----------------------------------------------------------------------------
    def judge(self, sample: Sample, predicted_north_east: tuple[float, float] | None,
              records: list[Record]) -> Verdict:
        """The verdict on one sample; events appended to records. A usable fix or heading is
        counted used and moves the gate's clock: the caller gives it to the filter.

        predicted_north_east: the filter's position predicted to the sample's time (m), or None
        while the filter has none.
        """
        if isinstance(sample, PositionFix):
            return self.judge_fix(sample, predicted_north_east, records)
        if isinstance(sample, Heading):
            return self.judge_heading(sample, records)
        if isinstance(sample, RateOfTurn):
            return self.judge_rate_of_turn(sample, records)
        if isinstance(sample, PositionSigma):
            return self.judge_sigma(sample, records)
        return USABLE

    # judge() of each kind of sample, for a caller that knows the kind (the step, every tick)
    def judge_sigma(self, sample: PositionSigma, records: list[Record]) -> Verdict:
        """A GST's sigmas (m) set the fix gate's σ_fix; not finite or negative ones are refused."""
        sigmas = (sample.sigma_lat_m, sample.sigma_lon_m)
        if not all(math.isfinite(s) and s >= 0.0 for s in sigmas):
            return self._refuse(self.dgps, "dgps", Reason.VALUE, sample.t_s, "error",
                                f"position sigma not a finite non-negative number {sigmas}",
                                records)
        self._sigma_m = max(sigmas)
        return USABLE

    def judge_rate_of_turn(self, sample: RateOfTurn, records: list[Record]) -> Verdict:
        """The rate is logged beside the heading and judges a frozen one; it is not a filter input."""
        rate = sample.rate_of_turn_deg_s
        if not math.isfinite(rate):
            return self._refuse(self.gyro, "gyro", Reason.VALUE, sample.t_s, "error",
                                f"rate of turn not finite ({rate})", records)
        if abs(rate) > self.settings.max_yaw_rate_deg_s:
            return self._refuse(self.gyro, "gyro", Reason.RATE, sample.t_s, "warning",
                                f"rate of turn {rate:.2f} deg/s beyond the boat's "
                                f"{self.settings.max_yaw_rate_deg_s:g} deg/s", records)
        self.frozen.rate_deg_s = rate
        return USABLE

    def judge_fix(self, fix: PositionFix, predicted: tuple[float, float] | None,
                  records: list[Record]) -> Verdict:
        settings, t_s = self.settings, fix.t_s
        if not (math.isfinite(fix.lat_deg) and math.isfinite(fix.lon_deg)):
            return self._refuse(self.dgps, "dgps", Reason.VALUE, t_s, "error",
                                f"fix not finite ({fix.lat_deg}, {fix.lon_deg})", records)
        if not self.acceptance.fix_usable(fix.quality):
            return self._unusable_quality(fix, records)
        north_m, east_m = self.frame.to_local(fix.lat_deg, fix.lon_deg)
        if not (math.isfinite(north_m) and math.isfinite(east_m)):
            return self._refuse(self.dgps, "dgps", Reason.VALUE, t_s, "error",
                                f"fix ({fix.lat_deg}, {fix.lon_deg}) has no local position",
                                records)
        if not self.area.contains(north_m, east_m):
            self._refused_fixes.clear()
            distance_km = math.hypot(north_m, east_m) / 1000.0
            return self._refuse(self.dgps, "dgps", Reason.AREA, t_s, "error",
                                f"fix ({fix.lat_deg:.6f}, {fix.lon_deg:.6f}) is {distance_km:.1f} km "
                                f"from the origin, outside the operating area (route + "
                                f"{settings.operating_margin_m:g} m)", records)
        if predicted is not None and self._last_fix is not None:
            d2, gate_m, distance_m = self._innovation(t_s, north_m, east_m, predicted)
            if d2 > settings.position_gate_chi2:
                self._refused_fixes.append((t_s, north_m, east_m))
                if self._consistent_fixes():
                    return self._reinitialise(self.dgps, "dgps", t_s, (north_m, east_m),
                                              f"{settings.reinit_after} consecutive fixes agree "
                                              f"with each other {distance_m:.1f} m from the "
                                              "estimate", records)
                return self._refuse(self.dgps, "dgps", Reason.JUMP, t_s, "warning",
                                    f"fix {distance_m:.1f} m from the predicted position, beyond "
                                    f"the gate of {gate_m:.1f} m", records)
        self._refused_fixes.clear()
        self._last_fix = (t_s, north_m, east_m)
        return self._use(self.dgps, (north_m, east_m))

    def _unusable_quality(self, fix: PositionFix, records: list[Record]) -> Verdict:
        quality = GGA_QUALITIES.get(fix.quality)
        of_the_boat = quality is not None and quality.of_the_boat
        name = quality.name if quality is not None else "unknown"
        steers = self.acceptance.usable_text()
        return self._not_usable(
            self.dgps, "dgps", Reason.QUALITY, fix, fix.quality, self._qualities_seen, records,
            "warning" if of_the_boat else "error",
            f"DGPS reports {name} (GGA quality {fix.quality}): its fixes are not used for "
            f"steering (the mission steers on {steers})",
            f"GGA {quality_text(fix.quality)} is not used for steering ({steers})")

    def _innovation(self, t_s: float, north_m: float, east_m: float,
                    predicted: tuple[float, float]) -> tuple[float, float, float]:
        """(d², gate radius m, |ν| m) of a fix against the prediction (chi-square, 2 dof); Δt runs
        from the last fix the filter took."""
        settings = self.settings
        dt_s = max(0.0, t_s - self._last_fix[0])
        sigma_fix = self._sigma_m if self._sigma_m is not None else settings.position_sigma_m
        drift_m = 0.5 * settings.max_acceleration_m_s2 * dt_s ** 2
        variance = sigma_fix ** 2 + settings.prediction_sigma_m ** 2 + drift_m ** 2
        nu_north, nu_east = north_m - predicted[0], east_m - predicted[1]
        distance_sq = nu_north ** 2 + nu_east ** 2
        return (distance_sq / variance, math.sqrt(settings.position_gate_chi2 * variance),
                math.sqrt(distance_sq))

    def _consistent_fixes(self) -> bool:
        fixes = self._refused_fixes
        if len(fixes) < self.settings.reinit_after:
            return False
        recent = fixes[-self.settings.reinit_after:]
        return all(math.hypot(b[1] - a[1], b[2] - a[2])
                   <= self.settings.max_speed_m_s * (b[0] - a[0]) + self.settings.consistency_m
                   for a, b in zip(recent, recent[1:]))

    def judge_heading(self, heading: Heading, records: list[Record]) -> Verdict:
        settings, t_s, psi = self.settings, heading.t_s, heading.heading_deg
        if not math.isfinite(psi):
            return self._refuse(self.gyro, "gyro", Reason.VALUE, t_s, "error",
                                f"heading not finite ({psi})", records)
        if not self.acceptance.heading_usable(heading.mode):
            mode = THS_MODES.get(heading.mode)
            name = mode_text(heading.mode)
            return self._not_usable(
                self.gyro, "gyro", Reason.MODE, heading, heading.mode, self._modes_seen, records,
                "warning" if mode is not None and mode.of_the_boat else "error",
                f"gyro reports THS {name}: its headings are not used for steering",
                f"THS {name} is not used for steering")
        last = self._last_heading
        if last is not None:
            # _turn_allowed_deg written out, max too (every heading; hil/core/controllers.py, clamps)
            dt_s = t_s - last[0]
            allowed_deg = (settings.heading_noise_deg
                           + settings.max_yaw_rate_deg_s * (dt_s if dt_s > 0.0 else 0.0))
            change_deg = wrap_deg(psi - last[1])
            if abs(change_deg) > allowed_deg:
                self._refused_headings.append((t_s, psi))
                if self._consistent_headings():
                    self._refused_headings.clear()
                    self._last_heading = (t_s, psi)
                    return self._reinitialise(self.gyro, "gyro", t_s, psi,
                                              f"{settings.reinit_after} consecutive headings "
                                              f"agree with each other {change_deg:+.1f} deg from "
                                              "the last one used", records)
                return self._refuse(self.gyro, "gyro", Reason.JUMP, t_s, "warning",
                                    f"heading {psi:.1f} deg is {change_deg:+.1f} deg from the last "
                                    f"one used, more than the boat can turn ({allowed_deg:.1f} deg)",
                                    records)
        frozen = self.frozen.judge(t_s, psi)
        if frozen is not None:
            return self._refuse(self.gyro, "gyro", Reason.FROZEN, t_s, "warning", frozen, records)
        self._refused_headings.clear()
        self._last_heading = (t_s, psi)
        gyro = self.gyro  # _use(self.gyro) written out
        gyro.used += 1
        gyro.consecutive = 0
        return USABLE

    def _turn_allowed_deg(self, dt_s: float) -> float:
        return self.settings.heading_noise_deg + self.settings.max_yaw_rate_deg_s * max(0.0, dt_s)

    def _consistent_headings(self) -> bool:
        headings = self._refused_headings
        if len(headings) < self.settings.reinit_after:
            return False
        recent = headings[-self.settings.reinit_after:]
        return all(abs(wrap_deg(b[1] - a[1])) <= self._turn_allowed_deg(b[0] - a[0])
                   for a, b in zip(recent, recent[1:]))

    # -- bookkeeping -----------------------------------------------------------------------------
    def _use(self, state: GateState, local_m: tuple[float, float] | None = None,
             reinitialise: bool = False) -> Verdict:
        state.used += 1
        state.consecutive = 0
        if local_m is None and not reinitialise:
            return USABLE  # the same value (a heading's, every tick), not built again
        return Verdict(True, None, "", reinitialise, local_m)

    def _not_usable(self, state: GateState, sensor: str, reason: Reason, sample: Sample,
                    value: object, seen: set, records: list[Record], first_level: str,
                    first_text: str, later_text: str) -> Verdict:
        """Refuse a sample whose own quality or mode (value) the mission does not steer on: at
        first_level with first_text the first time the sensor reports that value, warnings after."""
        state.detail[not_usable(sample, self.acceptance)] += 1
        if value not in seen:
            seen.add(value)
            return self._refuse(state, sensor, reason, sample.t_s, first_level, first_text,
                                records, force=True)
        return self._refuse(state, sensor, reason, sample.t_s, "warning", later_text, records)

    def _refuse(self, state: GateState, sensor: str, reason: Reason, t_s: float, level: str,
                text: str, records: list[Record], force: bool = False) -> Verdict:
        state.refused[reason.value] += 1
        state.consecutive += 1
        record = self._limiter.event(t_s, level, f"{sensor}.refused.{reason.value}",
                                     f"{sensor} refused ({reason.value}): {text}; "
                                     f"{state.refused[reason.value]} so far", force)
        if record is not None:
            records.append(record)
        return Verdict(False, reason, text)

    def _reinitialise(self, state: GateState, sensor: str, t_s: float, value: object, text: str,
                      records: list[Record]) -> Verdict:
        state.reinitialised += 1
        local_m = None
        if sensor == "dgps":
            self._refused_fixes.clear()
            self._last_fix = (t_s, *value)
            local_m = value
        records.append(event(t_s, "warning", f"{sensor}.reinitialised",
                             f"{sensor}: estimate re-initialised on the new measurements ({text})"))
        return self._use(state, local_m, reinitialise=True)
