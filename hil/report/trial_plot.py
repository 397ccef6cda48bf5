"""The figure of a trial (`hil trial`, beside its log as <log>-trial.png): the heading change and
the rudder against time, the manoeuvre's marks on them, the IMO criteria in the title.

Upper panel: the heading change c(t) of hil.report.trial_report (deg, positive towards the first
rudder), on the report's own track (/sim/truth in a simulation), with the execute, the switch
headings ±S of a zig-zag and each rudder reversal (where c reached ±S) marked, each overshoot's
peak marked with its angle (the report's figure, from its measure), and the initial turning's
10° reach with the distance sailed; a turning circle's 90° and 180° reaches. Lower panel: the
rudder commanded and measured, δ + to port (hil/base/frames.py). The title says what was sailed
and each IMO MSC.137(76) criterion with its value, limit and verdict.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hil.report.plots import RUDDER_LABEL, figure_title, no_data, plt, save
from hil.report.run_report import RunData
from hil.report.trial_report import first_crossing_s, heading_change

KIND_NAMES = {"zigzag": "zig-zag", "step": "step", "turn": "turning circle"}
MARK = {"color": "tab:red", "zorder": 5}


def trial_plot_path(log: Path) -> Path:
    """Where `hil trial` writes the figure: <log>-trial.png beside the log."""
    return Path(f"{log.with_suffix('')}-trial.png")


def criteria_text(report: dict) -> str:
    """One line per IMO criterion: its value, its limit and pass/FAIL (or "no limit" / "not
    reached" when the report has none)."""
    lines = []
    for criterion in report.get("criteria", []):
        value, limit, unit = criterion["value"], criterion["limit"], criterion["unit"]
        shown = "not reached" if value is None else f"{value:.3g} {unit}"
        verdict = ("" if limit is None or value is None else
                   f" (limit {limit:g} {unit}): {'pass' if criterion['passed'] else 'FAIL'}")
        lines.append(f"IMO {criterion['name']}: {shown}{verdict}")
    return "\n".join(lines) or "no IMO criterion applies"


def _title(run: RunData, report: dict) -> str:
    switch = report.get("zigzag", {}).get("switch_deg")
    sailed = (f"{KIND_NAMES.get(report['kind'], report['kind'])} "
              f"{report['amplitude_deg']:g}{'' if switch is None else f'/{switch:g}'} deg, first "
              f"rudder to {report['first_rudder']} at {report['speed_m_s']:.2f} m/s")
    return f"{figure_title(run, sailed)}\n{criteria_text(report)}"


def _mark_zigzag(ax, t: np.ndarray, change: np.ndarray, report: dict) -> None:
    """±S, each reversal (c reached ±S) and each overshoot's peak with its angle."""
    zigzag = report.get("zigzag")
    if not zigzag:
        return
    switch, reversals = zigzag["switch_deg"], zigzag["reversal_s"]
    for level in (switch, -switch):
        ax.axhline(level, color="grey", ls=":", lw=1.0)
    ends = list(reversals[1:]) + [float(t[-1])]
    for n, (start, end) in enumerate(zip(reversals, ends)):
        side = 1.0 if n % 2 == 0 else -1.0  # the first reversal is at +S, the next at -S ...
        ax.axvline(start, color="grey", lw=0.8, ls="--")
        ax.plot([start], [side * switch], "o", ms=4, **MARK)
        inside = (t >= start) & (t <= end)
        if n >= len(zigzag["overshoots_deg"]) or not inside.any():
            continue
        peak = np.flatnonzero(inside)[int(np.argmax(side * change[inside]))]
        ax.plot([t[peak]], [change[peak]], "v" if side > 0 else "^", ms=7, **MARK)
        ax.annotate(f"overshoot {n + 1}: {zigzag['overshoots_deg'][n]:.2f}°", (t[peak], change[peak]),
                    textcoords="offset points", xytext=(4, 6 * side), fontsize=8,
                    va="bottom" if side > 0 else "top", color="tab:red")


def _mark_reaches(ax, t: np.ndarray, change: np.ndarray, report: dict) -> None:
    """The initial turning's 10° (with the distance sailed) and a turn's 90° and 180°."""
    execute_s = report["execute_s"]
    ax.axvline(execute_s, color="black", lw=0.8)
    ax.annotate("execute", (execute_s, 0.0), textcoords="offset points", xytext=(3, -12), fontsize=8)
    initial = report.get("initial_turning")
    if initial:
        reached_s = execute_s + initial["time_s"]
        ax.plot([reached_s], [10.0], "s", ms=5, **MARK)
        ax.annotate(f"10° after {initial['time_s']:.1f} s, {initial['distance_L']:.2f} L",
                    (reached_s, 10.0), textcoords="offset points", xytext=(5, -12), fontsize=8,
                    color="tab:red")
    if report["kind"] == "turn":
        after = t >= execute_s
        for level in (90.0, 180.0):
            reached = first_crossing_s(t[after], change[after], level)
            if reached is not None:
                ax.plot([reached], [level], "s", ms=5, **MARK)
                ax.annotate(f"{level:.0f}° at {reached - execute_s:.0f} s", (reached, level),
                            textcoords="offset points", xytext=(5, -12), fontsize=8, color="tab:red")


def plot_trial(run: RunData, report: dict, path: Path) -> Path:
    """The trial's figure (:func:`trial_figure`) as a PNG at path."""
    return save(trial_figure(run, report), path, 100)


def trial_figure(run: RunData, report: dict):
    """The trial's figure (module docstring)."""
    fig, (heading_ax, rudder_ax) = plt.subplots(2, 1, figsize=(10, 7.5), sharex=True,
                                                height_ratios=(3, 2))
    track = run.signals.get(report["track"], {})
    if track.get("psi_deg", np.empty(0)).size:
        direction = 1.0 if report["first_rudder"] == "starboard" else -1.0
        t = track["t_s"]
        change = heading_change(t, track["psi_deg"], report["execute_s"], direction)
        heading_ax.plot(t, change, color="tab:blue", lw=1.2, label=f"heading change c ({report['track']})")
        _mark_zigzag(heading_ax, t, change, report)
        _mark_reaches(heading_ax, t, change, report)
        low, high = heading_ax.get_ylim()
        heading_ax.set_ylim(low - 0.15 * (high - low), high + 0.15 * (high - low))  # room for the marks
        heading_ax.legend(loc="lower left", fontsize=8)
    else:
        no_data(heading_ax)
    heading_ax.set_ylabel(f"heading change c (deg)\n+ towards the first rudder ({report['first_rudder']})")
    drawn = False
    for topic, name, label, style in (("/actuators/state", "rudder_deg", "δ actual",
                                       {"color": "tab:red", "lw": 1.6, "alpha": 0.5}),
                                      ("/control", "rudder_cmd_deg", "δ_z command",
                                       {"color": "navy", "lw": 0.8})):
        signals = run.signals.get(topic, {})
        if signals.get(name, np.empty(0)).size:
            rudder_ax.plot(signals["t_s"], signals[name], label=label, **style)
            drawn = True
    if drawn:
        rudder_ax.legend(loc="best", fontsize=8)
    else:
        no_data(rudder_ax)
    rudder_ax.set_ylabel(RUDDER_LABEL)
    rudder_ax.set_xlabel("time (s)")
    for ax in (heading_ax, rudder_ax):
        ax.grid(True, alpha=0.3)
    fig.suptitle(_title(run, report), fontsize=8.5)
    fig.tight_layout()
    return fig


def write_trial_plot(log: Path, report: dict) -> Path:
    """The trial's figure of the log at :func:`trial_plot_path`, from its trial report."""
    from hil.report.run_report import load_run

    return plot_trial(load_run(log), report, trial_plot_path(Path(log)))
