"""Run reports: the paper's quality indices (eq. 50–52, Table 7) and its figures, from a log.

Indices over the N control ticks while the route is sailed (from the first /guidance record to the
last):  v_E = mean|v| (m/s), r_E = mean|r| (deg/s), ψ_E = mean|ψ_k − ψ| (deg, wrapped),
e_yE = mean|e_y| (m), δ_E = mean|δ_z| (deg). They use what the gateway knew (the /estimate topic),
as on the lake; for simulated runs the same indices from /sim/truth are reported beside them. The
estimate's e_y is the one guidance steered on (/guidance); the truth's is the true position's
cross-track error from the leg active at that tick (:func:`state_cross_track_m`, frames.py's
convention), so where the estimate is wrong (a DGPS bias, an outage) the two rows differ.

Indices that count the hardware and the turns (not in the paper), over the same ticks:

- ``rudder_travel_deg_min``: Σ |Δδ_z| / (duration in minutes), the steering gear's travel (deg/min);
- ``heading_overshoot_deg``: the largest overshoot of a course change: after each leg switch with
  course change Δψ = wrap(ψ_k,new − ψ_k,old), s = sign Δψ, the heading first reaches the heading
  held on the new leg, ψ_h = ψ_k,new + β (s · wrap(ψ − ψ_h) ≥ 0); the overshoot is the peak of
  s · wrap(ψ − ψ_h) from then until it comes back to ψ_h (or the leg ends). When it has not come
  back by the leg's end and the next course change turns the same way, only what the heading came
  back from counts (at each sample the smaller of s · wrap(ψ − ψ_h) and its drop to the lowest
  value after it on the leg): a pilot on arcs (the track pilot) starts the next turn before the
  guidance switches legs, and that turn is not an overshoot of this one. 0 when no turn
  overshoots (or the route has no turn);
- ``cross_track_settled_m``: mean |e_y| over the samples of the legs after a turn, from the moment
  the turn has settled (the first sample after the overshoot's peak, or after first reaching ψ_h
  when there is none, with |wrap(ψ − ψ_h)| ≤ SETTLED_HEADING_DEG) to the leg's end;
  None when no turn settled.

β is the leg's crab angle, the heading held against the course made good: the median over the
leg's second half of wrap(ψ − χ), χ = atan2(Δy, Δx) the course over ground between ticks of the
same state (estimate or truth). In still water β ≈ 0 and ψ_h is the leg's course; against a
current or wind across the leg the boat must hold ψ_k + β to stay on the line, and measured from
ψ_k a steady crab would count as an overshoot (or keep the turn from ever settling).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from hil.base.frames import cross_track_m
from hil.core.alarms import EVENT_NAMESPACES
from hil.core.guidance import Route
from hil.log.loginfo import check_complete
from hil.log.mcaplog import LogError, read_messages, read_metadata

INDEX_TOPICS = ("/estimate", "/guidance", "/control", "/actuators/state", "/sim/truth", "/events")
TABLE7_INDICES = ("v_E", "r_E", "psi_E", "e_yE", "delta_E")
HARDWARE_INDICES = ("rudder_travel_deg_min", "heading_overshoot_deg", "cross_track_settled_m")
SETTLED_HEADING_DEG = 5.0
"""A turn has settled once the heading is back within this of the new leg's course (deg)."""


@dataclass
class RunData:
    """A log's signals as arrays, keyed by topic then field; "t_s" is seconds from the first tick.
    events: (t_s, name, message) of each /events record, event_levels their foxglove.Log levels;
    route: the Route sailed when the run that made this knows it (else read from the metadata)."""
    path: Path
    metadata: dict[str, dict[str, str]]
    signals: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    events: list[tuple[float, str, str]] = field(default_factory=list)
    event_levels: list[int] = field(default_factory=list)
    route: Route | None = None

    def topic(self, name: str) -> dict[str, np.ndarray]:
        try:
            return self.signals[name]
        except KeyError:
            raise LogError(f"{self.path}: no {name} messages; a log of a gateway run is needed") from None


def load_run(path: str | Path) -> RunData:
    path = check_complete(path)
    metadata = read_metadata(path)
    rows: dict[str, list[tuple[int, dict]]] = {}
    run = RunData(path=path, metadata=metadata)
    raw_events = []
    for topic, log_time_ns, message in read_messages(path, INDEX_TOPICS):
        if topic == "/events":
            raw_events.append((log_time_ns, message.get("name", ""), message.get("message", ""),
                               message.get("level", 0)))
        else:
            rows.setdefault(topic, []).append((log_time_ns, message))
    if "/control" not in rows:
        raise LogError(f"{path}: no /control messages; not a log of a gateway run")
    t0_ns = rows["/control"][0][0]
    for topic, items in rows.items():
        names = [k for k, v in items[0][1].items() if isinstance(v, (int, float, bool)) or v is None]
        columns = {"t_s": np.array([(t - t0_ns) * 1e-9 for t, _ in items])}
        for name in names:
            columns[name] = np.array([np.nan if m.get(name) is None else m[name] for _, m in items],
                                     dtype=float)
        run.signals[topic] = columns
    run.events = [((t - t0_ns) * 1e-9, name, text) for t, name, text, _ in raw_events]
    run.event_levels = [level for *_, level in raw_events]
    return run


def plot_paths(log: Path) -> tuple[Path, Path]:
    """Where a run's figures go (hil.report.plots): <log>-route.png and <log>-signals.png (here,
    so that a command knows them without importing matplotlib)."""
    stem = Path(log).with_suffix("")
    return Path(f"{stem}-route.png"), Path(f"{stem}-signals.png")


def alarm_events(run: RunData) -> list[dict]:
    """The run's alarm and failsafe events (raise, clear, change of action), in time order."""
    return [{"t_s": round(t_s, 3), "name": name, "message": text} for t_s, name, text in run.events
            if name.startswith(EVENT_NAMESPACES)]


def route_of_run(run: RunData) -> Route | None:
    """The route the run sailed, read from the mission text logged with it (waypoints in local
    metres, lat/lon converted as the mission reader does); None when the log holds no readable
    mission (a foreign log, a mission file of an older format)."""
    if run.route is not None:
        return run.route
    mission = run.metadata.get("mission", {})
    return _route_of_text(mission.get("toml", ""), mission.get("source_path") or "log")


@lru_cache(maxsize=8)
def _route_of_text(text: str, source_path: str) -> Route | None:
    """route_of_run's reading, once per mission text (a report, its plots and a batch's cases ask
    again and again; a Route is immutable)."""
    import tomllib

    from hil.config.mission import mission_from_toml
    from hil.config.strict_toml import ConfigError

    if not text:
        return None
    try:
        return mission_from_toml(tomllib.loads(text), text, source_path).route
    except (tomllib.TOMLDecodeError, ConfigError, ValueError):
        return None


def state_cross_track_m(route: Route, leg: np.ndarray, north_m: np.ndarray,
                        east_m: np.ndarray) -> np.ndarray:
    """Per tick, the cross-track error (m, + to starboard: hil.base.frames.cross_track_m) of the
    position (north_m, east_m) from the route's leg guidance had active at that tick (its index as
    logged in /guidance; the leg's own course, not /guidance's ψ_k, which a held heading replaces)."""
    courses = [route.leg_course_deg(k) for k in range(route.legs_total)]
    return np.array([cross_track_m(n, e, *route.waypoints_m[int(k)], courses[int(k)])
                     for n, e, k in zip(north_m, east_m, leg)])


def _wrap_deg(angle: np.ndarray) -> np.ndarray:
    return (angle + 180.0) % 360.0 - 180.0


def quality_indices(run: RunData, state_topic: str = "/estimate") -> dict[str, float]:
    """Table 7's indices over the ticks that have guidance (the route being sailed)."""
    guidance = run.topic("/guidance")
    state = run.topic(state_topic)
    control = run.topic("/control")
    t = guidance["t_s"]
    if t.size == 0:
        raise LogError(f"{run.path}: the route was never sailed (no /guidance records)")
    # state and control at the guidance ticks (same log times in a gateway log)
    idx_state = np.clip(np.searchsorted(state["t_s"], t - 1e-6), 0, state["t_s"].size - 1)
    idx_control = np.clip(np.searchsorted(control["t_s"], t - 1e-6), 0, control["t_s"].size - 1)
    heading_error = _wrap_deg(guidance["psi_k_deg"] - state["psi_deg"][idx_state])
    rudder = control["rudder_cmd_deg"][idx_control]
    crab = crab_deg(state["psi_deg"], state["x_m"], state["y_m"])[idx_state]
    cross_track = _cross_track(run, state_topic, state, idx_state)
    overshoot, settled = turn_indices(guidance["leg"], guidance["psi_k_deg"], state["psi_deg"][idx_state],
                                      cross_track, crab)
    duration_min = (t[-1] - t[0]) / 60.0
    return {
        "v_E": float(np.mean(np.abs(state["v_m_s"][idx_state]))),
        "r_E": float(np.mean(np.abs(state["r_deg_s"][idx_state]))),
        "psi_E": float(np.mean(np.abs(heading_error))),
        "e_yE": float(np.mean(np.abs(cross_track))),
        "delta_E": float(np.mean(np.abs(rudder))),
        "rudder_travel_deg_min": float(np.sum(np.abs(np.diff(rudder))) / duration_min)
        if duration_min > 0.0 else 0.0,
        "heading_overshoot_deg": overshoot,
        "cross_track_settled_m": settled,
    }


def _cross_track(run: RunData, state_topic: str, state: dict[str, np.ndarray],
                 idx_state: np.ndarray) -> np.ndarray:
    """The cross-track error (m) of the state topic's positions at the guidance ticks: the
    estimate's is /guidance's own; any other state's (the truth's) its own from the active leg."""
    guidance = run.signals["/guidance"]
    route = route_of_run(run) if state_topic != "/estimate" else None
    if route is None or np.any(guidance["leg"] >= route.legs_total):
        return guidance["cross_track_m"]  # no route to measure against: guidance's is all there is
    return state_cross_track_m(route, guidance["leg"], state["x_m"][idx_state], state["y_m"][idx_state])


def missing(run: RunData) -> str | None:
    """What a log lacks for a report of the route sailed, in words (None: nothing is missing).

    A gateway run that never had a usable DGPS fix never sailed: its ``gateway.no_fix`` event
    (hil.run.intake) says why, e.g. "no usable DGPS fix in 60 s: 112 GGA refused by plausibility:
    112 quality 8 (simulator)".
    """
    if "/guidance" in run.signals:
        return None
    reasons = [text for _, name, text in run.events if name == "gateway.no_fix"]
    if reasons:
        return reasons[-1]
    return ("the route was never sailed: no /guidance records (the gateway never had both a "
            "position fix and a heading)")


def crab_deg(psi_deg: np.ndarray, north_m: np.ndarray, east_m: np.ndarray) -> np.ndarray:
    """wrap(ψ − χ) per tick (deg), χ the course over ground from the position to the next tick's
    (the last tick repeats the one before; 0 where the boat did not move)."""
    course_deg = np.degrees(np.arctan2(np.diff(east_m), np.diff(north_m)))
    moved = np.hypot(np.diff(east_m), np.diff(north_m)) > 0.0
    crab = np.where(moved, _wrap_deg(psi_deg[:-1] - course_deg), 0.0)
    return np.append(crab, crab[-1:]) if crab.size else np.zeros_like(psi_deg)


def turn_indices(leg: np.ndarray, psi_k_deg: np.ndarray, psi_deg: np.ndarray,
                 cross_track_m: np.ndarray, crab: np.ndarray | None = None
                 ) -> tuple[float, float | None]:
    """(heading_overshoot_deg, cross_track_settled_m) of the module docstring, from per-tick arrays
    of the leg index, its course ψ_k (deg), the heading ψ (deg), the cross-track error (m) and the
    crab wrap(ψ − χ) (deg, :func:`crab_deg`; None: no crab, ψ_h = ψ_k)."""
    leg = np.asarray(leg)
    starts = np.flatnonzero(np.diff(leg) != 0) + 1
    ends = np.append(starts[1:], leg.size)
    overshoot = 0.0
    settled_errors: list[np.ndarray] = []
    changes = _wrap_deg(psi_k_deg[starts] - psi_k_deg[starts - 1])
    for turn, (start, end) in enumerate(zip(starts, ends)):
        change = changes[turn]
        if change == 0.0:
            continue
        next_same_way = turn + 1 < changes.size and np.sign(changes[turn + 1]) == np.sign(change)
        held_deg = psi_k_deg[start] + (0.0 if crab is None else
                                       float(np.median(crab[(start + end) // 2:end])))
        past = np.sign(change) * _wrap_deg(psi_deg[start:end] - held_deg)  # > 0: past the held heading
        reached = np.flatnonzero(past >= 0.0)
        if reached.size == 0:
            continue  # the turn never completed on this leg
        first = reached[0]
        back = np.flatnonzero(past[first:] < 0.0)
        stop = first + (back[0] if back.size else past.size - first)
        window = past[first:stop]
        if back.size == 0 and next_same_way:
            # never back before the next leg, which turns the same way: a pilot that enters the
            # next turn before guidance switches legs (on arcs) is turning, not overshooting, so
            # only what the heading came back from counts
            came_back = window - np.minimum.accumulate(window[::-1])[::-1]
            counted = np.minimum(window, came_back)
        else:
            counted = window
        peak = first + int(np.argmax(counted))
        overshoot = max(overshoot, float(counted[peak - first]))
        inside = np.flatnonzero(np.abs(past[peak:]) <= SETTLED_HEADING_DEG)
        if inside.size:
            settled_errors.append(np.abs(cross_track_m[start + peak + inside[0]:end]))
    settled = float(np.mean(np.concatenate(settled_errors))) if settled_errors else None
    return overshoot, settled


def summarize(run: RunData) -> dict:
    """The summary object of `hil sim --json` / `hil report --json` (without wall_seconds).
    A run that never sailed has ``indices`` None and ``missing`` saying why."""
    mission = run.metadata.get("mission", {})
    control = run.topic("/control")
    lacking = missing(run)
    summary = {
        "log": str(run.path),
        "mission": mission.get("name", ""),
        "controller": mission.get("controller", ""),
        "legs_completed": sum(1 for _, name, _ in run.events if name == "guidance.leg"),
        "legs_total": int(mission.get("legs_total", "0")),
        "finished": any(name == "mission.finished" for _, name, _ in run.events),
        "indices": quality_indices(run) if lacking is None else None,
        "sim_seconds": float(control["t_s"][-1]),
        "software_version": run.metadata.get("software", {}).get("version", ""),
    }
    if lacking is not None:
        summary["missing"] = lacking
        return summary
    if "/sim/truth" in run.signals:
        summary["indices_truth"] = quality_indices(run, "/sim/truth")
    return summary


def format_report(summary: dict) -> str:
    """Human-readable report: Table 7 layout."""
    lines = [f"log: {summary['log']}",
             f"mission {summary['mission']}, controller {summary['controller']}: "
             f"{summary['legs_completed']}/{summary['legs_total']} legs, "
             f"{summary['sim_seconds']:.1f} s" + ("" if summary["finished"] else " (not finished)"),
             "", f"{'':10}{'v_E m/s':>10}{'r_E deg/s':>11}{'psi_E deg':>11}{'e_yE m':>9}"
             f"{'delta_E deg':>13}"]
    if summary.get("missing"):
        lines[-1] = f"no quality indices: {summary['missing']}"
    for label, key in (("estimate", "indices"), ("truth", "indices_truth")):
        if summary.get(key) is not None:
            i = summary[key]
            lines.append(f"{label:10}{i['v_E']:10.4f}{i['r_E']:11.4f}{i['psi_E']:11.4f}"
                         f"{i['e_yE']:9.4f}{i['delta_E']:13.4f}")
    lines += ["", f"{'':10}{'rudder travel deg/min':>23}{'heading overshoot deg':>23}"
                  f"{'settled e_y m':>15}"]
    for label, key in (("estimate", "indices"), ("truth", "indices_truth")):
        if summary.get(key) is not None:
            i = summary[key]
            settled = i["cross_track_settled_m"]
            lines.append(f"{label:10}{i['rudder_travel_deg_min']:23.1f}{i['heading_overshoot_deg']:23.2f}"
                         + (f"{settled:15.3f}" if settled is not None else f"{'-':>15}"))
    return "\n".join(lines)
