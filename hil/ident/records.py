"""Records (hil.ident.sources) cut into the trials the steering estimators pool (issue 21).

A trial is one window of one record with its heading ψ (unwrapped; integrated from r when the
record has only a rate: the weak form needs ψ only up to a constant), its rate r when the record has
one (the gyro's rate of turn, else the estimator's when that is the heading source), and its measured
mean speed over the window (the logged /estimate u, or a CSV's u_m_s column), or a speed given by hand.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hil.ident.modulating import IdentificationError
from hil.ident.sources import SteeringLog, find_manoeuvre_windows
from hil.ident.steering import Trial


def heading_of(record: SteeringLog) -> np.ndarray:
    """ψ (deg): the record's, or ∫ r dt from 0 (trapezoid) when it has only a rate."""
    if record.psi_deg is not None:
        return record.psi_deg
    assert record.r_deg_s is not None  # sources guarantee one of the two
    steps = 0.5 * (record.r_deg_s[1:] + record.r_deg_s[:-1]) * np.diff(record.t_s)
    return np.concatenate([[0.0], np.cumsum(steps)])


def windows_of(record: SteeringLog, windows: Sequence[tuple[float, float]] | str | None
               ) -> list[tuple[float, float]]:
    """The windows to use: given, found (``"auto"``), or the whole record."""
    if windows == "auto":
        found = find_manoeuvre_windows(record)
        if not found:
            raise IdentificationError(f"{record.source}: --window auto found no manoeuvre (the rudder "
                                      "never left its neutral by more than 2 deg)")
        return found
    if not windows:
        return [(float(record.t_s[0]), float(record.t_s[-1]))]
    return [(float(a), float(b)) for a, b in windows]


def trials_from_record(record: SteeringLog, windows: Sequence[tuple[float, float]] | str | None = None,
                       speed_m_s: float | None = None) -> list[Trial]:
    """One Trial per window; speed: the record's mean over the window, else speed_m_s."""
    psi = heading_of(record)
    trials = []
    for t0, tk in windows_of(record, windows):
        if not tk > t0:
            raise IdentificationError(f"window [{t0:g}, {tk:g}] s is empty")
        if t0 < record.t_s[0] - 1e-9 or tk > record.t_s[-1] + 1e-9:
            raise IdentificationError(f"window [{t0:g}, {tk:g}] s is outside the record "
                                      f"[{record.t_s[0]:g}, {record.t_s[-1]:g}] s")
        inside = (record.t_s >= t0 - 1e-9) & (record.t_s <= tk + 1e-9)
        speed = record.mean_speed_m_s(t0, tk)
        trials.append(Trial(record.t_s[inside], record.delta_deg[inside], psi[inside],
                            None if record.r_deg_s is None else record.r_deg_s[inside],
                            speed if speed is not None else speed_m_s,
                            f"{record.source} [{t0:g}, {tk:g}] s"))
    return trials


def split_in_halves(trial: Trial) -> list[Trial]:
    """A trial cut at its middle sample into two trials (held-out validation of one record)."""
    mid = len(trial.t_s) // 2
    halves = []
    for part in (slice(0, mid + 1), slice(mid, None)):
        t = trial.t_s[part]
        halves.append(Trial(t, trial.delta_deg[part], trial.psi_deg[part],
                            None if trial.r_deg_s is None else trial.r_deg_s[part], trial.speed_m_s,
                            f"{trial.source} half [{t[0]:g}, {t[-1]:g}] s"))
    return halves
