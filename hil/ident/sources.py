"""Steering records for identification: CSV files and the gateway's MCAP logs.

CSV: a header naming ``t`` (s), ``delta_deg`` and ``r_deg_s`` and/or ``psi_deg``, optionally ``u_m_s``
(the speed, for the speed-scaled parameters of issue 21); other columns are ignored.
MCAP (log contract of hil/log/contract.py, message encoding ``json``, log_time in ns):
- rudder: ``/actuators/state`` {rudder_deg} (the measured rudder, preferred), else ``/control``
  {rudder_cmd_deg} (the command: a rate-limited rudder lags it);
- yaw: ``/gyro/heading`` {heading_deg, rate_of_turn_deg_s (may be null)} or ``/estimate``
  {psi_deg, r_deg_s}, selectable;
- speed: ``/estimate`` {u_m_s} (the estimator's surge speed over ground), when logged.
The time base is the yaw topic's log times, in seconds from the first rudder or yaw message, within
the span the rudder covers; the rudder is interpolated linearly onto it. Heading is unwrapped
(a continuous angle, degrees), since the identification integrates it.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hil.ident.modulating import DEFAULT_GAP_FACTOR, IdentificationError, time_base_problem
from hil.log.mcaplog import LogError, iter_log

HEADING_TOPICS = {"gyro": ("/gyro/heading", "heading_deg", "rate_of_turn_deg_s"),
                  "estimate": ("/estimate", "psi_deg", "r_deg_s")}
RUDDER_TOPICS = (("/actuators/state", "rudder_deg"), ("/control", "rudder_cmd_deg"))
SPEED_TOPIC = ("/estimate", "u_m_s")
MCAP_MAGIC = b"\x89MCAP0\r\n"


class SourceError(IdentificationError):
    """A record that cannot be read or lacks what identification needs."""


@dataclass(frozen=True)
class SteeringLog:
    """t (s), rudder δ (deg), yaw rate r (deg/s) and unwrapped heading ψ (deg); r or ψ may be None."""
    t_s: np.ndarray
    delta_deg: np.ndarray
    r_deg_s: np.ndarray | None
    psi_deg: np.ndarray | None
    source: str
    rudder_source: str = ""
    u_m_s: np.ndarray | None = None

    def mean_speed_m_s(self, t0_s: float | None = None, tk_s: float | None = None) -> float | None:
        """The measured mean speed over [t0, tk] (default: the record), or None without a speed."""
        if self.u_m_s is None:
            return None
        lo = self.t_s[0] if t0_s is None else t0_s
        hi = self.t_s[-1] if tk_s is None else tk_s
        inside = (self.t_s >= lo - 1e-9) & (self.t_s <= hi + 1e-9)
        return float(np.mean(self.u_m_s[inside])) if inside.any() else None

    def output(self, name: str) -> np.ndarray:
        """The output 'r' or 'psi', or SourceError naming what the record lacks."""
        values = {"r": self.r_deg_s, "psi": self.psi_deg}.get(name)
        if name not in ("r", "psi"):
            raise ValueError(f"output {name!r}: use 'r' or 'psi'")
        if values is None:
            what = "yaw rate r_deg_s" if name == "r" else "heading psi_deg"
            raise SourceError(f"{self.source}: has no {what}")
        return values


def read_record(path: str | Path, heading: str = "gyro", allow_gaps: bool = False) -> SteeringLog:
    """A CSV or MCAP record, by content (the MCAP magic) rather than by file name."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise SourceError(f"{path}: cannot read ({exc.strerror})") from None
    if head == MCAP_MAGIC:
        return read_mcap(path, heading=heading, allow_gaps=allow_gaps)
    return read_csv(path, allow_gaps=allow_gaps)


def read_csv(path: str | Path, allow_gaps: bool = False) -> SteeringLog:
    """A CSV with a header naming t, delta_deg and r_deg_s and/or psi_deg."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise SourceError(f"{path}: not a readable CSV text file ({exc})") from None
    if not rows:
        raise SourceError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in ("t", "delta_deg") if c not in header]
    if missing or not {"r_deg_s", "psi_deg"} & set(header):
        raise SourceError(f"{path}: header {header} must name t, delta_deg and r_deg_s and/or psi_deg"
                          + (f" (missing {', '.join(missing)})" if missing else ""))
    columns: dict[str, list[float]] = {c: [] for c in ("t", "delta_deg", "r_deg_s", "psi_deg", "u_m_s")
                                       if c in header}
    for line_no, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise SourceError(f"{path}:{line_no}: {len(row)} fields, header has {len(header)}")
        for name in columns:
            cell = row[header.index(name)].strip()
            try:
                value = float(cell)
            except ValueError:
                raise SourceError(f"{path}:{line_no}: {name} = {cell!r} is not a number") from None
            if not math.isfinite(value):
                raise SourceError(f"{path}:{line_no}: {name} is {cell!r} (NaN/inf)")
            columns[name].append(value)
    t = np.asarray(columns["t"])
    _check_time(t, str(path), allow_gaps)
    psi = np.asarray(columns["psi_deg"]) if "psi_deg" in columns else None
    return SteeringLog(t, np.asarray(columns["delta_deg"]),
                       np.asarray(columns["r_deg_s"]) if "r_deg_s" in columns else None,
                       None if psi is None else _unwrap_deg(psi), str(path), "delta_deg",
                       np.asarray(columns["u_m_s"]) if "u_m_s" in columns else None)


def read_mcap(path: str | Path, heading: str = "gyro", allow_gaps: bool = False) -> SteeringLog:
    """A gateway log: rudder from /actuators/state (else /control), yaw from /gyro/heading or /estimate."""
    if heading not in HEADING_TOPICS:
        raise ValueError(f"heading {heading!r}: use one of {', '.join(HEADING_TOPICS)}")
    path = Path(path)
    yaw_topic, psi_field, r_field = HEADING_TOPICS[heading]
    topics = {yaw_topic, SPEED_TOPIC[0]} | {topic for topic, _ in RUDDER_TOPICS}
    series = _read_topics(path, topics)
    # the time base starts at the first rudder or yaw message, as before the speed was read
    first_ns = min((times[0] for topic, (times, _) in series.items()
                    if times and topic in {yaw_topic} | {t for t, _ in RUDDER_TOPICS}), default=None)
    if not series.get(yaw_topic, ([], []))[0]:
        raise SourceError(f"{path}: no {yaw_topic} messages (needed for the "
                          f"{'gyrocompass' if heading == 'gyro' else 'estimated'} heading)")
    recorded = [(topic, name) for topic, name in RUDDER_TOPICS if len(series.get(topic, ([], []))[0]) >= 2]
    if not recorded:
        raise SourceError(f"{path}: no rudder record: neither /actuators/state nor /control has messages")
    rudder_topic, rudder_field = recorded[0]  # the first in RUDDER_TOPICS' order of preference
    yaw_ns, yaw_msgs = series[yaw_topic]
    rudder_ns, rudder_msgs = series[rudder_topic]
    t_yaw = (np.asarray(yaw_ns, dtype=np.int64) - first_ns) * 1e-9
    t_rud = (np.asarray(rudder_ns, dtype=np.int64) - first_ns) * 1e-9
    rudder = _field(rudder_msgs, rudder_field, rudder_topic, path, required=True)
    psi = _field(yaw_msgs, psi_field, yaw_topic, path, required=True)
    rate = _field(yaw_msgs, r_field, yaw_topic, path, required=False)
    bad = ~np.isfinite(rudder)
    if bad.any():
        raise SourceError(f"{path}: {rudder_topic}.{rudder_field} has NaN at t = {t_rud[np.argmax(bad)]:g} s")
    bad = ~np.isfinite(psi)
    if bad.any():
        raise SourceError(f"{path}: {yaw_topic}.{psi_field} has NaN at t = {t_yaw[np.argmax(bad)]:g} s")
    _check_time(t_rud, f"{path} {rudder_topic}", allow_gaps)
    inside = (t_yaw >= t_rud[0]) & (t_yaw <= t_rud[-1])
    if inside.sum() < 8:
        raise SourceError(f"{path}: {yaw_topic} and {rudder_topic} overlap in fewer than 8 samples")
    rate = rate[inside]
    if not np.all(np.isnan(rate)) and np.isnan(rate[0]):
        # the gyro's rate of turn arrives after its first headings: start the record with it
        first = int(np.argmax(~np.isnan(rate)))
        inside[np.flatnonzero(inside)[:first]] = False
        rate = rate[first:]
    t = t_yaw[inside]
    _check_time(t, f"{path} {yaw_topic}", allow_gaps)
    r = None if np.all(np.isnan(rate)) else rate
    return SteeringLog(t, np.interp(t, t_rud, rudder), r, _unwrap_deg(psi[inside]),
                       str(path), f"{rudder_topic}.{rudder_field}", _speed(series, first_ns, t, path))


def _speed(series: dict[str, tuple[list[int], list[dict[str, Any]]]], first_ns: int, t: np.ndarray,
           path: Path) -> np.ndarray | None:
    """The logged speed (m/s) interpolated onto the time base, or None when it is not logged."""
    times, msgs = series.get(SPEED_TOPIC[0], ([], []))
    if len(times) < 2:
        return None
    speed = _field(msgs, SPEED_TOPIC[1], SPEED_TOPIC[0], path, required=False)
    good = np.isfinite(speed)
    if good.sum() < 2:
        return None
    t_speed = (np.asarray(times, dtype=np.int64)[good] - first_ns) * 1e-9
    return np.interp(t, t_speed, speed[good])


def _read_topics(path: Path, topics: set[str]) -> dict[str, tuple[list[int], list[dict[str, Any]]]]:
    """Messages of the topics by topic: (log times ns, bodies), read with the gateway's log reader."""
    out: dict[str, tuple[list[int], list[dict[str, Any]]]] = {}
    try:
        for topic, log_time_ns, _sequence, payload in iter_log(path, sorted(topics)):
            times, msgs = out.setdefault(topic, ([], []))
            times.append(int(log_time_ns))
            msgs.append(payload)
    except LogError as exc:
        raise SourceError(str(exc)) from None
    return out


def _field(messages: list[dict[str, Any]], name: str, topic: str, path: Path,
           required: bool) -> np.ndarray:
    values = np.empty(len(messages))
    for i, msg in enumerate(messages):
        if not isinstance(msg, dict) or name not in msg:
            if required:
                raise SourceError(f"{path}: {topic} message {i} has no field {name!r}")
            values[i] = np.nan
            continue
        value = msg[name]
        if value is None and not required:
            values[i] = np.nan
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            values[i] = float(value)
        else:
            raise SourceError(f"{path}: {topic}.{name} in message {i} is {value!r}, not a number")
    return values


def _check_time(t: np.ndarray, where: str, allow_gaps: bool) -> None:
    if t.size < 8:
        raise SourceError(f"{where}: {t.size} samples; at least 8 are needed")
    problem = time_base_problem(t, None if allow_gaps else DEFAULT_GAP_FACTOR)
    if problem:
        raise SourceError(f"{where}: {problem}; choose windows that avoid it")


def _unwrap_deg(psi_deg: np.ndarray) -> np.ndarray:
    return np.rad2deg(np.unwrap(np.deg2rad(psi_deg)))


def find_manoeuvre_windows(record: SteeringLog, threshold_deg: float = 2.0, smooth_s: float = 2.0,
                           merge_gap_s: float = 60.0, lead_s: float = 20.0, settle_s: float = 60.0,
                           min_duration_s: float = 60.0) -> list[tuple[float, float]]:
    """Segments with rudder activity, for ``--window auto``.

    Active: the rudder, smoothed over ``smooth_s`` (noise), departs from the neutral rudder by more
    than ``threshold_deg``. Neutral: the median of the samples within ``threshold_deg`` of midships
    (a small rudder bias), or midships when there are too few of them — not the record's median,
    which in a zig-zag is ±A. Active runs closer than ``merge_gap_s``
    merge; each is widened by ``lead_s`` before and ``settle_s`` after (the response outlasts the
    rudder) within the record; windows shorter than ``min_duration_s`` are dropped. Returns
    [(t0, tk), …] in s, possibly empty.
    """
    t, delta = record.t_s, record.delta_deg
    dt = float(np.median(np.diff(t)))
    width = max(1, int(round(smooth_s / dt)))
    smooth = np.convolve(delta, np.ones(width) / width, mode="same")
    near_midships = np.abs(delta) <= threshold_deg
    neutral = float(np.median(delta[near_midships])) if near_midships.mean() > 0.05 else 0.0
    active = np.abs(smooth - neutral) > threshold_deg
    if not active.any():
        return []
    edges = np.diff(np.concatenate([[0], active.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    runs: list[list[float]] = []
    for s, e in zip(t[starts], t[ends]):
        if runs and s - runs[-1][1] < merge_gap_s:
            runs[-1][1] = e
        else:
            runs.append([s, e])
    windows = []
    for s, e in runs:
        t0, tk = max(t[0], s - lead_s), min(t[-1], e + settle_s)
        if tk - t0 >= min_duration_s:
            windows.append((float(t0), float(tk)))
    return windows
