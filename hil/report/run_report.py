"""Run reports: the paper's quality indices (eq. 50–52, Table 7) and its figures, from a log.

Indices over the N control ticks while the route is sailed (from the first /guidance record to the
last):  v_E = mean|v| (m/s), r_E = mean|r| (deg/s), ψ_E = mean|ψ_k − ψ| (deg, wrapped),
e_yE = mean|e_y| (m), δ_E = mean|δ_z| (deg). They use what the gateway knew (the /estimate topic),
as on the lake; for simulated runs the same indices from /sim/truth are reported beside them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hil.log.mcaplog import LogError, read_messages, read_metadata

INDEX_TOPICS = ("/estimate", "/guidance", "/control", "/actuators/state", "/sim/truth", "/events")


@dataclass
class RunData:
    """A log's signals as arrays, keyed by topic then field; "t_s" is seconds from the first tick."""
    path: Path
    metadata: dict[str, dict[str, str]]
    signals: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    events: list[tuple[float, str, str]] = field(default_factory=list)

    def topic(self, name: str) -> dict[str, np.ndarray]:
        try:
            return self.signals[name]
        except KeyError:
            raise LogError(f"{self.path}: no {name} messages; a log of a gateway run is needed") from None


def load_run(path: str | Path) -> RunData:
    path = Path(path)
    metadata = read_metadata(path)
    rows: dict[str, list[tuple[int, dict]]] = {}
    run = RunData(path=path, metadata=metadata)
    raw_events = []
    for topic, log_time_ns, message in read_messages(path, INDEX_TOPICS):
        if topic == "/events":
            raw_events.append((log_time_ns, message.get("name", ""), message.get("message", "")))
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
    run.events = [((t - t0_ns) * 1e-9, name, text) for t, name, text in raw_events]
    return run


def alarm_events(run: RunData) -> list[dict]:
    """The run's alarm and failsafe events (raise, clear, change of action), in time order."""
    return [{"t_s": round(t_s, 3), "name": name, "message": text} for t_s, name, text in run.events
            if name.startswith(("alarm.", "failsafe."))]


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
    return {
        "v_E": float(np.mean(np.abs(state["v_m_s"][idx_state]))),
        "r_E": float(np.mean(np.abs(state["r_deg_s"][idx_state]))),
        "psi_E": float(np.mean(np.abs(heading_error))),
        "e_yE": float(np.mean(np.abs(guidance["cross_track_m"]))),
        "delta_E": float(np.mean(np.abs(control["rudder_cmd_deg"][idx_control]))),
    }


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
    return "\n".join(lines)
