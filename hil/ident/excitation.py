"""Does a record excite the steering dynamics, and did the heading answer every rudder (issue 21)?

``rudder_periods`` cuts a rudder record into the spans where the rudder is held to one side, and asks
of each (as IMO's zig-zag does of each rudder switch) whether the heading answered it: whether the
yaw rate, smoothed over ``smooth_s``, turned to the side the rudder asks for before the rudder moved
again. A zig-zag whose steady yaw moment needs more rudder than the trial's amplitude leaves never
reverses: its heading keeps turning one way whatever the rudder does, and such a record cannot tell
the rudder's effect from the disturbance's (K of the wrong sign). Shared by `hil identify` (refusal)
and `hil trial` (a failed trial).

Side of the rudder: δ more than ``hold_fraction`` × the record's rudder amplitude (its 95th
percentile of |δ|, at least ``min_amplitude_deg``) from midships; smaller rudder belongs to no side.
Direction: the project's convention, rudder + turns the bow to port (r < 0), unless told otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_AMPLITUDE_DEG = 2.0
HOLD_FRACTION = 0.5
SMOOTH_S = 10.0
# A span shorter than this is a controller's rudder movement, not a manoeuvre to be answered.
MIN_PERIOD_S = 20.0


@dataclass(frozen=True)
class RudderPeriod:
    """A span [t0, t1] (s) with the rudder held to one side (side_deg: its mean δ, deg), whether the
    heading answered it (the smoothed yaw rate turned the rudder's way) and when (s, or None)."""
    t0_s: float
    t1_s: float
    side_deg: float
    answered: bool
    answered_at_s: float | None


def smoothed(t_s: np.ndarray, x: np.ndarray, width_s: float) -> np.ndarray:
    """Centred moving average over width_s (waves and gyro noise out, the manoeuvre in)."""
    dt = float(np.median(np.diff(t_s))) if len(t_s) > 1 else 1.0
    n = max(1, int(round(width_s / dt)))
    if n >= len(x):
        return np.full_like(x, float(np.mean(x)))
    kernel = np.ones(n) / n
    padded = np.concatenate([np.full(n, x[0]), x, np.full(n, x[-1])])
    return np.convolve(padded, kernel, mode="same")[n:-n]


def rate_from_heading(t_s: np.ndarray, psi_deg: np.ndarray) -> np.ndarray:
    """r (deg/s) from an unwrapped heading by central differences (for records without a rate)."""
    return np.gradient(psi_deg, t_s)


def rudder_amplitude_deg(delta_deg: np.ndarray) -> float:
    """The record's rudder amplitude: the 95th percentile of |δ| (deg)."""
    return float(np.percentile(np.abs(delta_deg), 95.0))


def rudder_periods(t_s: np.ndarray, delta_deg: np.ndarray, r_deg_s: np.ndarray,
                   rudder_turns_bow_to_port: bool = True, smooth_s: float = SMOOTH_S,
                   min_period_s: float = MIN_PERIOD_S) -> list[RudderPeriod]:
    """The held-rudder spans of at least min_period_s and whether the heading answered each."""
    t = np.asarray(t_s, dtype=float)
    delta = np.asarray(delta_deg, dtype=float)
    amplitude = max(rudder_amplitude_deg(delta), MIN_AMPLITUDE_DEG)
    side = np.where(delta > HOLD_FRACTION * amplitude, 1, np.where(delta < -HOLD_FRACTION * amplitude, -1, 0))
    rate = smoothed(t, np.asarray(r_deg_s, dtype=float), smooth_s)
    edges = np.flatnonzero(np.diff(side)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(t)]]) - 1
    turn_sign = -1.0 if rudder_turns_bow_to_port else 1.0
    periods = []
    for a, b in zip(starts, ends):
        if side[a] == 0 or t[b] - t[a] < min_period_s:
            continue
        wanted = turn_sign * side[a] * rate[a:b + 1]
        answered = np.flatnonzero(wanted > 0.0)
        when = float(t[a + answered[0]]) if answered.size else None
        periods.append(RudderPeriod(float(t[a]), float(t[b]), float(np.mean(delta[a:b + 1])),
                                    bool(answered.size), when))
    return periods


def unanswered_rudder(periods: list[RudderPeriod]) -> str | None:
    """Why a record is refused when a held rudder was never answered by the heading, or None."""
    for period in periods:
        if not period.answered:
            side = "port" if period.side_deg > 0 else "starboard"
            return (f"the heading never reversed: with the rudder {abs(period.side_deg):.1f} deg to {side} "
                    f"over [{period.t0_s:.0f}, {period.t1_s:.0f}] s it never turned to {side} (a yaw "
                    "moment larger than the rudder's: the rudder's effect cannot be told from the "
                    "disturbance; sail faster or with more rudder)")
    return None


def excitation_problem(t_s: np.ndarray, delta_deg: np.ndarray, psi_deg: np.ndarray,
                       min_rudder_std_deg: float = 1.0, min_heading_change_deg: float = 3.0) -> str | None:
    """Why a record is poorly excited, or None: the rudder's spread about its mean (deg, after a
    smoothing that removes the controller's wave-frequency chatter) or the heading's range left by
    a straight trend are too small to tell K and T from noise and disturbance."""
    rudder = smoothed(np.asarray(t_s, dtype=float), np.asarray(delta_deg, dtype=float), SMOOTH_S)
    spread = float(np.std(rudder))
    t = np.asarray(t_s, dtype=float)
    psi = np.asarray(psi_deg, dtype=float)
    trend = np.polyval(np.polyfit(t - t[0], psi, 1), t - t[0])
    swing = float(np.ptp(psi - trend))
    if spread < min_rudder_std_deg or swing < min_heading_change_deg:
        return (f"the rudder varies by {spread:.2f} deg (std, smoothed over {SMOOTH_S:g} s) and the "
                f"heading by {swing:.1f} deg about its trend: too little to identify the steering "
                f"dynamics (needs >= {min_rudder_std_deg:g} deg and >= {min_heading_change_deg:g} deg; "
                "sail a zig-zag)")
    return None
