"""The paper's figures from a run: the route with waypoints and circles of acceptance (Fig. 4)
and the signals against time (Fig. 5). PNG files beside the log.

Each figure says what it shows in its title: the mission, the controller, where the data came from
(the run's mode and the log) and the date of the run (the log's epoch, for a simulation the
simulated start). Beside what the gateway estimated, the truth of a simulated run is drawn above
it in a colour and style of its own (the estimate wide and pale beneath, the truth thin and dark
on top), so that where they agree both stay visible. Signs are on the axes (rudder + to port,
cross-track + to starboard: hil/base/frames.py). A panel with nothing to show says "no data".

The route map fits what was sailed: when the route reaches far beyond the track (a trial's 10 km
leg that only keeps guidance going), the axes frame the track and the route is clipped, with a
note saying so; otherwise they frame the route and the track together.
"""
from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hil.report.run_report import RunData, plot_paths, route_of_run, state_cross_track_m  # noqa: E402

TRUTH = "/sim/truth"
ESTIMATE_STYLE = {"color": "tab:blue", "lw": 2.6, "alpha": 0.45, "zorder": 2}
TRUTH_STYLE = {"color": "black", "lw": 0.9, "ls": "--", "zorder": 3}
SIGNAL_STYLE = {"color": "tab:blue", "lw": 1.2, "alpha": 0.55, "zorder": 2}
"""The estimate against time: thinner than on the map, its noise would fill the panel."""
SET_STYLE = {"color": "tab:orange", "lw": 1.1, "zorder": 4}
ROUTE_FIT_FACTOR = 3.0
"""The route is framed whole unless it spans more than this many times the sailed track."""
MIN_MAP_SPAN_M = 40.0
"""The smallest square the map frames (m): a boat that barely moved is not magnified to pixels."""
RUDDER_LABEL = "δ (deg, + to port)"
CROSS_TRACK_LABEL = "cross-track e_y (m)\n+ to starboard"


def run_subtitle(run: RunData) -> str:
    """controller, estimator, source (run mode and log name) and the run's date (UTC)."""
    mission, meta = run.metadata.get("mission", {}), run.metadata.get("run", {})
    try:
        date = datetime.fromtimestamp(int(meta["epoch_ns"]) / 1e9, UTC).strftime("%Y-%m-%d %H:%M UTC")
    except (KeyError, ValueError, OverflowError, OSError):
        date = "date unknown"
    return (f"controller {mission.get('controller', '?')}, estimator {mission.get('estimator', '?')}; "
            f"source: {meta.get('mode', '?')} run, {run.path.name}; {date}")


def figure_title(run: RunData, what: str) -> str:
    """Two lines: "<mission>: <what>" and :func:`run_subtitle`."""
    return f"{run.metadata.get('mission', {}).get('name', '?')}: {what}\n{run_subtitle(run)}"


def no_data(ax, text: str = "no data") -> None:
    """Say on an empty panel that it is empty (and not a flat signal)."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="grey",
            fontsize=11)


def _route(run: RunData) -> tuple[list[tuple[float, float]], list[float]]:
    """The route's waypoints (north, east m) and acceptance radii (m), none when the log has none."""
    route = route_of_run(run)
    if route is None:
        return [], []
    return list(route.waypoints_m), list(route.acceptance_radii_m)


def _tracks(run: RunData) -> list[tuple[str, dict, dict]]:
    """(label, signals, style) of the tracks there are, in drawing order: estimate, then truth."""
    tracks = []
    if run.signals.get("/estimate", {}).get("x_m", np.empty(0)).size:
        tracks.append(("estimated track", run.signals["/estimate"], ESTIMATE_STYLE))
    if run.signals.get(TRUTH, {}).get("x_m", np.empty(0)).size:
        tracks.append(("true track", run.signals[TRUTH], TRUTH_STYLE))
    return tracks


def map_limits(points_ne: np.ndarray, route_ne: np.ndarray, aspect: float = 1.0
               ) -> tuple[tuple[float, float], tuple[float, float], bool]:
    """(east limits, north limits, route clipped) of a map of the track points (N×2, north and east
    m) and the route's waypoints: the route and track together unless the route spans more than
    ROUTE_FIT_FACTOR times the track, padded by 8 %, at least MIN_MAP_SPAN_M, widened on the
    shorter side to the axes' width/height ``aspect`` so that metres are square."""
    def span(points: np.ndarray) -> float:
        return float(np.max(np.ptp(points, axis=0))) if points.size else 0.0

    framed = points_ne if points_ne.size else route_ne
    clipped = bool(route_ne.size and points_ne.size
                   and span(np.vstack([points_ne, route_ne])) > ROUTE_FIT_FACTOR * max(span(points_ne),
                                                                                      MIN_MAP_SPAN_M))
    if not clipped and route_ne.size:
        framed = np.vstack([framed, route_ne]) if framed.size else route_ne
    low, high = framed.min(axis=0), framed.max(axis=0)
    centre = (low + high) / 2.0
    north_span, east_span = np.maximum((high - low) * 1.08, MIN_MAP_SPAN_M)
    east_span, north_span = max(east_span, north_span * aspect), max(north_span, east_span / aspect)
    return ((centre[1] - east_span / 2, centre[1] + east_span / 2),
            (centre[0] - north_span / 2, centre[0] + north_span / 2), clipped)


def save(fig, path: Path, dpi: int) -> Path:
    """Write a figure as PNG and free it."""
    try:
        fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def route_canvas():
    """The empty figure and axes of Fig. 4 (made ahead of the data by hil/report/plot_process.py)."""
    return plt.subplots(figsize=(7.5, 7.5))


def signals_canvas():
    """The empty figure and six axes of Fig. 5 (made ahead of the data, as route_canvas)."""
    return plt.subplots(6, 1, figsize=(9, 12.5), sharex=True)


def plot_route(run: RunData, path: Path, canvas=None) -> Path:
    """Fig. 4 (:func:`route_figure`) as a PNG at path."""
    return save(route_figure(run, canvas), path, 110)


def route_figure(run: RunData, canvas=None):
    """Fig. 4: map view, east to the right, north up; the truth above the estimate. canvas: the
    empty (figure, axes) of :func:`route_canvas` to draw on (default: made here)."""
    fig, ax = canvas if canvas is not None else route_canvas()
    points, radii = _route(run)
    for i, ((north, east), radius) in enumerate(zip(points, radii)):
        ax.add_patch(plt.Circle((east, north), radius, fill=False, linestyle="--", color="grey",
                                zorder=1))
        ax.annotate(f"WP{i}", (east, north), textcoords="offset points", xytext=(5, 5),
                    annotation_clip=True)
    if points:
        ax.plot([p[1] for p in points], [p[0] for p in points], ":", color="grey", lw=1.2,
                label="route", zorder=1)
    tracks = _tracks(run)
    for label, signals, style in tracks:
        ax.plot(signals["y_m"], signals["x_m"], label=label, **style)
    sailed = (np.vstack([np.column_stack([s["x_m"], s["y_m"]]) for _, s, _ in tracks])
              if tracks else np.empty((0, 2)))
    sailed = sailed[np.all(np.isfinite(sailed), axis=1)]
    if sailed.size or points:
        east_limits, north_limits, clipped = map_limits(sailed, np.array(points, dtype=float))
        ax.set_xlim(*east_limits)
        ax.set_ylim(*north_limits)
        if clipped:
            off = [f"WP{i}" for i, (north, east) in enumerate(points)
                   if not (east_limits[0] <= east <= east_limits[1]
                           and north_limits[0] <= north <= north_limits[1])]
            ax.text(0.01, 0.01, f"route clipped to the sailed track ({', '.join(off)} off the map)",
                    transform=ax.transAxes, fontsize=8, color="grey")
    else:
        no_data(ax)
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best")
    ax.set_title(figure_title(run, "route and track"), fontsize=9)
    fig.tight_layout()
    return fig


def _truth_at(run: RunData, t_s: np.ndarray) -> np.ndarray | None:
    """Indices into /sim/truth of the ticks t_s (None without truth)."""
    truth = run.signals.get(TRUTH)
    if truth is None or truth["t_s"].size == 0:
        return None
    return np.clip(np.searchsorted(truth["t_s"], t_s - 1e-6), 0, truth["t_s"].size - 1)


def _line(ax, signals: dict | None, name: str, label: str | None = None, **style) -> bool:
    """Plot signals[name] against its t_s when there is some; True if anything was drawn."""
    if signals is None or name not in signals or signals[name].size == 0:
        return False
    ax.plot(signals["t_s"], signals[name], label=label, **style)
    return True


def _heading_and_track(axes, run: RunData) -> None:
    """Panels 0 (heading) and 1 (cross-track): estimate, truth and the leg's course."""
    estimate, guidance, truth = (run.signals.get(t) for t in ("/estimate", "/guidance", TRUTH))
    drawn = _line(axes[0], estimate, "psi_deg", "ψ estimate", **SIGNAL_STYLE)
    drawn |= _line(axes[0], truth, "psi_deg", "ψ true", **TRUTH_STYLE)
    drawn |= _line(axes[0], guidance, "psi_k_deg", "ψ_k leg course", **SET_STYLE)
    if not drawn:
        no_data(axes[0])
    axes[0].set_ylabel("heading ψ (deg)")
    if not _line(axes[1], guidance, "cross_track_m", "e_y estimate", **SIGNAL_STYLE):
        no_data(axes[1])
    else:
        route, at = route_of_run(run), _truth_at(run, guidance["t_s"])
        if route is not None and at is not None and np.all(guidance["leg"] < route.legs_total):
            true_e_y = state_cross_track_m(route, guidance["leg"], truth["x_m"][at], truth["y_m"][at])
            axes[1].plot(guidance["t_s"], true_e_y, label="e_y true", **TRUTH_STYLE)
    axes[1].set_ylabel(CROSS_TRACK_LABEL)


def plot_signals(run: RunData, path: Path, canvas=None) -> Path:
    """Fig. 5 (:func:`signals_figure`) as a PNG at path."""
    return save(signals_figure(run, canvas), path, 100)


def signals_figure(run: RunData, canvas=None):
    """Fig. 5: heading, cross-track error, rudder, speed, sway and yaw rate against time. canvas:
    the empty (figure, axes) of :func:`signals_canvas` to draw on (default: made here)."""
    estimate, guidance, control = (run.signals.get(t) for t in ("/estimate", "/guidance", "/control"))
    actual, truth = run.signals.get("/actuators/state"), run.signals.get(TRUTH)
    fig, axes = canvas if canvas is not None else signals_canvas()
    _heading_and_track(axes, run)
    panels = [
        (axes[2], RUDDER_LABEL, [
            (actual, "rudder_deg", "δ actual", {"color": "tab:red", "lw": 1.6, "alpha": 0.5}),
            (control, "rudder_cmd_deg", "δ_z command", {"color": "navy", "lw": 0.7, "zorder": 3})]),
        (axes[3], "surge u (m/s)", [(estimate, "u_m_s", "u estimate", SIGNAL_STYLE),
                                    (truth, "u_m_s", "u true", TRUTH_STYLE),
                                    (guidance, "speed_set_m_s", "u_z set", SET_STYLE)]),
        (axes[4], "sway v (m/s)\n+ to starboard", [(estimate, "v_m_s", "v estimate", SIGNAL_STYLE),
                                                   (truth, "v_m_s", "v true", TRUTH_STYLE)]),
        (axes[5], "yaw rate r (deg/s)\n+ to starboard", [(estimate, "r_deg_s", "r estimate", SIGNAL_STYLE),
                                                         (truth, "r_deg_s", "r true", TRUTH_STYLE)]),
    ]
    for ax, label, lines in panels:
        if not any([_line(ax, signals, name, text, **style) for signals, name, text, style in lines]):
            no_data(ax)
        ax.set_ylabel(label)
    axes[5].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=7)
    fig.suptitle(figure_title(run, "signals against time"), fontsize=9)
    fig.tight_layout()
    return fig


def write_plots(run: RunData) -> list[Path]:
    """Both figures beside the log (:func:`plot_paths`), in this process."""
    route_png, signals_png = plot_paths(run.path)
    return [plot_route(run, route_png), plot_signals(run, signals_png)]
