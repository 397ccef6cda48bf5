"""Trial reports: zig-zag overshoots, initial turning, turning circle, beside the IMO criteria.

Measures (IMO MSC.137(76) and its explanatory notes MSC/Circ.1053), from a trial log
(hil/core/trials.py): t = 0 is the execute (the first non-zero rudder command on /control), ψ0 the heading
then; the heading change c(t) = ±unwrap(ψ − ψ0) is counted positive in the direction of the first
rudder (positive δ turns the bow to port, hil/base/frames.py), so every angle below is positive for a
normal ship.
- zig-zag A/S: the n-th overshoot angle is the largest heading change beyond the switch S on the
  side the ship turned to, between the n-th and the next rudder reversal (first: max c − S after
  reversal 1; second: max (−c) − S after reversal 2).
- initial turning: time (and distance sailed, as the chord) from execute until c = 10°.
- turning circle: advance and transfer are the displacements along and across the base course
  when c = 90°, the tactical diameter the displacement across it when c = 180°; the steady turning
  radius is a least-squares circle (Kåsa's algebraic fit) through the track once c >= 270°, the
  transient over.
The track is /sim/truth in a simulated log (the true path), else /estimate (what the gateway knew).

IMO criteria (MSC.137(76) §5.2), L the ship's length, V its speed, L/V in seconds:
- turning ability: advance <= 4.5 L, tactical diameter <= 5 L (full rudder);
- initial turning ability: with 10° rudder, at most 2.5 L sailed by the time c = 10°;
- 10/10 zig-zag first overshoot <= 10° (L/V < 10 s), 5 + L/(2V) (10 <= L/V < 30 s), 20° (L/V >= 30 s);
  second overshoot <= 25°, 17.5 + 0.75 L/V, 40° in the same bands; 20/20 first overshoot <= 25°.
Scaling. The criteria are written for full-scale ships. Under Froude similarity (the model sails at
the full-scale Froude number V/sqrt(g L)) angles are the same at both scales, lengths scale with
λ and speeds and times with sqrt(λ); so criteria in ship lengths and degrees apply to the model as
they are, and only L/V, which picks the overshoot band, is converted: (L/V)_ship = sqrt(λ) (L/V)_model.
Blue Lady: λ = 24, L = 13.78 m (length overall; the paper gives no L_pp, so the L-criteria are a
little lenient), V the speed at execute: at 0.5 m/s L/V = 27.6 s model, 135 s full scale (band
L/V >= 30 s: 20° and 40°). The model's test speeds are low for the ship (0.5 m/s is 4.8 kn full
scale; IMO asks for >= 90 % of service speed), and Reynolds effects are not scaled.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from hil.core.trials import TRIAL_KINDS
from hil.log.mcaplog import LogError
from hil.report.run_report import RunData
from sim.blue_lady import BLUE_LADY

MODEL_SCALE = 24.0
INITIAL_TURN_DEG = 10.0
STEADY_TURN_FROM_DEG = 270.0
_TITLE = re.compile(r"^trial (?P<kind>\w+) (?P<amplitude>[0-9.]+)/(?P<switch>[0-9.]+) deg")


def trial_title(run: RunData) -> dict | None:
    """The trial's own first event ("trial zigzag 10/10 deg: ..."), parsed, or None."""
    for _, name, text in run.events:
        match = _TITLE.match(text) if name == "trial.phase" else None
        if match and match["kind"] in TRIAL_KINDS:
            return {"kind": match["kind"], "amplitude_deg": float(match["amplitude"]),
                    "switch_deg": float(match["switch"])}
    return None


def heading_change(t_s: np.ndarray, psi_deg: np.ndarray, execute_s: float, direction: float
                   ) -> np.ndarray:
    """c(t) = direction · (unwrap(ψ) − ψ(execute)) in deg; direction +1 for a first turn to starboard."""
    unwrapped = np.rad2deg(np.unwrap(np.deg2rad(psi_deg)))
    return direction * (unwrapped - np.interp(execute_s, t_s, unwrapped))


def first_crossing_s(t_s: np.ndarray, values: np.ndarray, level: float) -> float | None:
    """The first time values reaches level (linear interpolation between samples), or None."""
    above = np.flatnonzero(values >= level)
    if above.size == 0:
        return None
    j = int(above[0])
    if j == 0:
        return float(t_s[0])
    fraction = (level - values[j - 1]) / (values[j] - values[j - 1])
    return float(t_s[j - 1] + fraction * (t_s[j] - t_s[j - 1]))


def zigzag_overshoots(t_s: np.ndarray, change_deg: np.ndarray, reversal_s: list[float],
                      switch_deg: float, end_s: float) -> list[float]:
    """Overshoot angles (deg) after each reversal, between it and the next reversal (or end_s); an
    overshoot whose peak is the last sample before end_s was cut short and is left out."""
    overshoots = []
    bounds = list(reversal_s) + [end_s]
    for n in range(len(reversal_s)):
        inside = np.flatnonzero((t_s >= bounds[n]) & (t_s <= bounds[n + 1]))
        if inside.size < 2:
            break
        side = 1.0 if n % 2 == 0 else -1.0  # odd reversals follow a turn to the first side
        deviation = side * change_deg[inside]
        peak = int(np.argmax(deviation))
        if n == len(reversal_s) - 1 and peak == inside.size - 1:
            break  # still turning away when the trial ended
        overshoots.append(float(deviation[peak] - switch_deg))
    return overshoots


def fit_circle(north_m: np.ndarray, east_m: np.ndarray) -> tuple[float, float, float]:
    """(centre north, centre east, radius) in m minimizing Σ (x² + y² + D x + E y + F)² (Kåsa)."""
    a = np.column_stack([north_m, east_m, np.ones_like(north_m)])
    b = -(north_m ** 2 + east_m ** 2)
    (d, e, f), *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = -d / 2.0, -e / 2.0
    return float(cx), float(cy), float(math.sqrt(max(cx * cx + cy * cy - f, 0.0)))


def overshoot_limits_deg(l_over_v_s: float, amplitude_deg: float) -> tuple[float | None, float | None]:
    """IMO MSC.137(76) §5.2.3 limits (first, second overshoot) for a 10/10 or 20/20 zig-zag, with
    L/V the full-scale value in s; (None, None) for other zig-zags (no criterion)."""
    if math.isclose(amplitude_deg, 20.0):
        return 25.0, None
    if not math.isclose(amplitude_deg, 10.0):
        return None, None
    if l_over_v_s < 10.0:
        return 10.0, 25.0
    if l_over_v_s < 30.0:
        return 5.0 + 0.5 * l_over_v_s, 17.5 + 0.75 * l_over_v_s
    return 20.0, 40.0


def _criterion(name: str, value: float | None, limit: float | None, unit: str) -> dict:
    return {"name": name, "value": value, "limit": limit, "unit": unit,
            "passed": None if value is None or limit is None else bool(value <= limit)}


def trial_report(run: RunData, kind: str | None = None, length_m: float = BLUE_LADY.length_m,
                 scale: float = MODEL_SCALE) -> dict:
    """The report of a trial log (module docstring) as a JSON-ready dict. kind: 'zigzag', 'step' or
    'turn' (default: the log's trial title, else zigzag if the rudder was reversed, else turn)."""
    control = run.topic("/control")
    track_topic = "/sim/truth" if "/sim/truth" in run.signals else "/estimate"
    track = run.topic(track_topic)
    rudder = _rudder_timeline(run, control)
    direction = -math.copysign(1.0, rudder.first_deg)  # starboard rudder (δ < 0) turns ψ up
    title = trial_title(run) or {}
    t, psi = track["t_s"], track["psi_deg"]
    change = heading_change(t, psi, rudder.execute_s, direction)
    during = (t >= rudder.execute_s) & (t <= rudder.last_s)
    kind = kind or title.get("kind") or ("zigzag" if rudder.reversal_s else "turn")
    if kind not in TRIAL_KINDS:
        raise ValueError(f"kind {kind!r}: use one of {', '.join(TRIAL_KINDS)}")
    amplitude = abs(rudder.first_deg)
    speed = float(np.interp(rudder.execute_s, t, track["u_m_s"]))
    l_over_v = length_m / speed if speed > 0 else math.inf
    root_scale = math.sqrt(scale)
    report = {
        "log": str(run.path), "kind": kind, "track": track_topic,
        "amplitude_deg": amplitude, "first_rudder": "starboard" if direction > 0 else "port",
        "execute_s": rudder.execute_s, "base_course_deg": float(np.interp(rudder.execute_s, t, psi)),
        "speed_m_s": speed, "length_m": length_m, "scale": scale,
        "L_over_V_s": l_over_v, "L_over_V_full_scale_s": l_over_v * root_scale,
        "max_heading_change_deg": float(np.max(change[during])) if during.any() else 0.0,
    }
    criteria = [_initial_turning(report, t, track, change, during, rudder.execute_s, length_m, root_scale)]
    if kind == "zigzag":
        switch = title.get("switch_deg") or (float(np.interp(rudder.reversal_s[0], t, change))
                                             if rudder.reversal_s else amplitude)
        criteria += _zigzag(report, t, change, rudder, switch, l_over_v * root_scale)
    else:
        turn = _turning_circle(t, track, change, rudder.execute_s, rudder.last_s,
                               report["base_course_deg"], direction, length_m)
        report["turn"] = turn
        full_rudder = amplitude >= 35.0 - 1e-9
        note = "" if full_rudder else f" (criterion is for full rudder; sailed {amplitude:g} deg)"
        criteria.append(_criterion("turning: advance" + note, turn.get("advance_L"), 4.5, "L"))
        criteria.append(_criterion("turning: tactical diameter" + note,
                                   turn.get("tactical_diameter_L"), 5.0, "L"))
    report["criteria"] = criteria
    if kind == "zigzag":
        report["reversal_check"] = _reversal_check(run, control, t, psi, title.get("switch_deg"))
        report["passed"] = report["reversal_check"]["passed"]
    return report


def _reversal_check(run: RunData, control: dict, t: np.ndarray, psi: np.ndarray,
                    switch_deg: float | None) -> dict:
    """hil.core.trials.check_zigzag_reversals on the track's heading against the commanded rudder
    (its sign changes are the switches); a trial that ended on its own "last overshoot complete"
    is not judged for a stall."""
    from hil.core.trials import check_zigzag_reversals

    rudder = np.interp(t, control["t_s"], control["rudder_cmd_deg"])
    own_end = any(name == "trial.phase" and "last overshoot complete" in text
                  for _, name, text in run.events)
    return check_zigzag_reversals(t, rudder, psi, switch_deg, end_by_time=not own_end).to_json_dict()


@dataclass(frozen=True)
class _RudderTimeline:
    """When the trial's rudder commands (/control) began, reversed and last moved (s of log time),
    and the first command (deg)."""
    execute_s: float
    first_deg: float
    last_s: float
    reversal_s: list[float]


def _rudder_timeline(run: RunData, control: dict) -> _RudderTimeline:
    t_cmd, cmd = control["t_s"], control["rudder_cmd_deg"]
    nonzero = np.flatnonzero(np.abs(cmd) > 1e-9)
    if nonzero.size == 0:
        raise LogError(f"{run.path}: the rudder was never put over (no non-zero /control "
                       "rudder_cmd_deg): not a trial log")
    signs = np.sign(cmd[nonzero])
    reversal_s = [float(t_cmd[nonzero[j]]) for j in np.flatnonzero(np.diff(signs) != 0) + 1]
    return _RudderTimeline(execute_s=float(t_cmd[nonzero[0]]), first_deg=float(cmd[nonzero[0]]),
                           last_s=float(t_cmd[nonzero[-1]]), reversal_s=reversal_s)


def _initial_turning(report: dict, t: np.ndarray, track: dict, change: np.ndarray, during: np.ndarray,
                     execute_s: float, length_m: float, root_scale: float) -> dict:
    """Every kind's criterion: the distance sailed to 10 deg of heading change (in ship lengths),
    judged for a 10 deg rudder; the times and distance go in report["initial_turning"]."""
    t10 = first_crossing_s(t[during], change[during], INITIAL_TURN_DEG) if during.any() else None
    distance = None
    if t10 is not None:
        path = _displacement(t, track["x_m"], track["y_m"], execute_s, t10)
        distance = path / length_m
        report["initial_turning"] = {"time_s": t10 - execute_s,
                                     "time_full_scale_s": (t10 - execute_s) * root_scale,
                                     "distance_m": path, "distance_L": distance}
    amplitude = report["amplitude_deg"]
    return _criterion("initial turning: distance to 10 deg heading change (10 deg rudder)",
                      distance, 2.5 if math.isclose(amplitude, 10.0) else None, "L")


def _zigzag(report: dict, t: np.ndarray, change: np.ndarray, rudder: _RudderTimeline, switch: float,
            l_over_v_full_scale_s: float) -> list[dict]:
    """The zig-zag's overshoots (report["zigzag"]) and the criteria on the first two."""
    amplitude = report["amplitude_deg"]
    overshoots = zigzag_overshoots(t, change, rudder.reversal_s, switch, rudder.last_s)
    report["zigzag"] = {"switch_deg": switch, "reversal_s": rudder.reversal_s,
                        "overshoots_deg": overshoots,
                        "first_overshoot_deg": overshoots[0] if overshoots else None,
                        "second_overshoot_deg": overshoots[1] if len(overshoots) > 1 else None}
    first_limit, second_limit = overshoot_limits_deg(l_over_v_full_scale_s, amplitude)
    label = f"{amplitude:g}/{switch:g} zig-zag"
    return [_criterion(f"{label}: first overshoot", report["zigzag"]["first_overshoot_deg"],
                       first_limit, "deg"),
            _criterion(f"{label}: second overshoot", report["zigzag"]["second_overshoot_deg"],
                       second_limit, "deg")]


def _displacement(t: np.ndarray, north: np.ndarray, east: np.ndarray, t0: float, t1: float) -> float:
    """Straight-line distance (m) between the positions at t0 and t1. Used as the distance sailed
    while the heading turns 10 deg: the chord of an arc turning 10 deg is 0.13 % shorter than the
    arc, while summing a noisy estimated track's steps would add the noise (20 m in 40 m at 10 Hz)."""
    dn = np.interp(t1, t, north) - np.interp(t0, t, north)
    de = np.interp(t1, t, east) - np.interp(t0, t, east)
    return float(math.hypot(dn, de))


def _turning_circle(t, track, change, execute_s, last_s, base_course_deg, direction, length_m) -> dict:
    """Advance, transfer, tactical diameter, steady radius (module docstring), each if reached."""
    course = math.radians(base_course_deg)
    n0, e0 = np.interp(execute_s, t, track["x_m"]), np.interp(execute_s, t, track["y_m"])
    along = (track["x_m"] - n0) * math.cos(course) + (track["y_m"] - e0) * math.sin(course)
    # across the base course, positive towards the turn
    across = direction * (-(track["x_m"] - n0) * math.sin(course) + (track["y_m"] - e0) * math.cos(course))
    during = (t >= execute_s) & (t <= last_s)
    td, cd = t[during], change[during]
    out: dict = {}
    t90, t180 = first_crossing_s(td, cd, 90.0), first_crossing_s(td, cd, 180.0)
    if t90 is not None:
        out.update(time_to_90_s=t90 - execute_s, advance_m=float(np.interp(t90, t, along)),
                   transfer_m=float(np.interp(t90, t, across)))
        out["advance_L"], out["transfer_L"] = out["advance_m"] / length_m, out["transfer_m"] / length_m
    if t180 is not None:
        out.update(time_to_180_s=t180 - execute_s,
                   tactical_diameter_m=float(np.interp(t180, t, across)))
        out["tactical_diameter_L"] = out["tactical_diameter_m"] / length_m
    steady = during & (change >= STEADY_TURN_FROM_DEG)
    if steady.sum() >= 10 and np.ptp(change[steady]) >= 90.0:
        _, _, radius = fit_circle(track["x_m"][steady], track["y_m"][steady])
        out.update(steady_radius_m=radius, steady_diameter_L=2.0 * radius / length_m,
                   steady_speed_m_s=float(np.mean(np.hypot(track["u_m_s"][steady],
                                                           track["v_m_s"][steady]))),
                   steady_yaw_rate_deg_s=float(np.mean(np.abs(track["r_deg_s"][steady]))),
                   steady_arc_deg=float(np.ptp(change[steady])))
    return out


def format_trial_report(report: dict) -> str:
    """Human-readable report: the measures, then each IMO criterion with its limit and verdict."""
    lines = [f"log: {report['log']}",
             f"trial {report['kind']}: rudder {report['amplitude_deg']:g} deg to "
             f"{report['first_rudder']} at t = {report['execute_s']:.1f} s, base course "
             f"{report['base_course_deg']:.1f} deg, speed {report['speed_m_s']:.3f} m/s (track: "
             f"{report['track']})",
             f"L/V = {report['L_over_V_s']:.1f} s model, {report['L_over_V_full_scale_s']:.0f} s "
             f"full scale (Froude, 1:{report['scale']:g}, L = {report['length_m']:g} m)",
             f"max heading change {report['max_heading_change_deg']:.1f} deg"]
    if "initial_turning" in report:
        i = report["initial_turning"]
        lines.append(f"initial turning (10 deg): {i['time_s']:.1f} s ({i['time_full_scale_s']:.0f} s "
                     f"full scale), {i['distance_m']:.1f} m = {i['distance_L']:.2f} L")
    if "zigzag" in report:
        z = report["zigzag"]
        shots = ", ".join(f"{o:.2f}" for o in z["overshoots_deg"]) or "none"
        lines.append(f"zig-zag {report['amplitude_deg']:g}/{z['switch_deg']:g}: "
                     f"{len(z['reversal_s'])} reversals, overshoots {shots} deg")
    if "turn" in report:
        tc = report["turn"]
        for key, label in (("advance_m", "advance"), ("transfer_m", "transfer"),
                           ("tactical_diameter_m", "tactical diameter")):
            if key in tc:
                lines.append(f"{label}: {tc[key]:.1f} m = {tc[key] / report['length_m']:.2f} L")
        if "steady_radius_m" in tc:
            lines.append(f"steady turn: radius {tc['steady_radius_m']:.1f} m (diameter "
                         f"{tc['steady_diameter_L']:.2f} L), {tc['steady_speed_m_s']:.3f} m/s, "
                         f"{tc['steady_yaw_rate_deg_s']:.3f} deg/s")
    if "reversal_check" in report:
        check = report["reversal_check"]
        verdict = {True: "passed", False: "TRIAL FAILED", None: "not judged"}[check["passed"]]
        lines.append(f"reversal check: {verdict}: "
                     f"{check['reason']}")
    lines.append("IMO MSC.137(76):")
    for c in report["criteria"]:
        if c["value"] is None or c["limit"] is None:
            verdict = "not measured" if c["value"] is None else "no criterion"
            lines.append(f"  {c['name']}: {verdict}")
        else:
            lines.append(f"  {c['name']}: {c['value']:.2f} {c['unit']} (limit {c['limit']:g} "
                         f"{c['unit']}): {'pass' if c['passed'] else 'FAIL'}")
    return "\n".join(lines)
