"""The paper's figures from a run: the route with waypoints and circles of acceptance (Fig. 4)
and the signals against time (Fig. 5). PNG files beside the log."""
from __future__ import annotations

import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from hil.report.run_report import RunData  # noqa: E402


def _route(run: RunData) -> tuple[list[tuple[float, float]], list[float]]:
    text = run.metadata.get("mission", {}).get("toml", "")
    try:
        route = tomllib.loads(text).get("route", {}) if text else {}
    except tomllib.TOMLDecodeError:
        route = {}
    points, radii = [], []
    for wp in route.get("waypoint", []):
        if "north_m" in wp:
            points.append((wp["north_m"], wp["east_m"]))
            radii.append(wp.get("acceptance_radius_m", 0.0))
    return points, radii


def plot_route(run: RunData, path: Path) -> Path:
    """Fig. 4: map view, east to the right, north up."""
    fig, ax = plt.subplots(figsize=(7, 7))
    points, radii = _route(run)
    for i, ((north, east), radius) in enumerate(zip(points, radii)):
        ax.add_patch(plt.Circle((east, north), radius, fill=False, linestyle="--", color="grey"))
        ax.annotate(f"WP{i}", (east, north), textcoords="offset points", xytext=(5, 5))
    if points:
        ax.plot([p[1] for p in points], [p[0] for p in points], "k:", label="route")
    if "/sim/truth" in run.signals:
        truth = run.signals["/sim/truth"]
        ax.plot(truth["y_m"], truth["x_m"], color="tab:green", lw=1.0, label="true track")
    estimate = run.topic("/estimate")
    ax.plot(estimate["y_m"], estimate["x_m"], color="tab:blue", lw=1.0, label="estimated track")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_aspect("equal")
    ax.legend(loc="best")
    ax.set_title(f"{run.metadata.get('mission', {}).get('name', '')}: route and track")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_signals(run: RunData, path: Path) -> Path:
    """Fig. 5: heading, cross-track error, rudder, speed, sway and yaw rate against time."""
    estimate, guidance, control = run.topic("/estimate"), run.topic("/guidance"), run.topic("/control")
    actual = run.signals.get("/actuators/state")
    fig, axes = plt.subplots(6, 1, figsize=(9, 12), sharex=True)
    axes[0].plot(estimate["t_s"], estimate["psi_deg"], label="ψ")
    axes[0].plot(guidance["t_s"], guidance["psi_k_deg"], "--", label="ψ_k")
    axes[0].set_ylabel("heading (deg)")
    axes[1].plot(guidance["t_s"], guidance["cross_track_m"])
    axes[1].set_ylabel("cross-track e_y (m)")
    axes[2].plot(control["t_s"], control["rudder_cmd_deg"], label="δ_z command")
    if actual is not None:
        axes[2].plot(actual["t_s"], actual["rudder_deg"], label="δ actual")
    axes[2].set_ylabel("rudder (deg)")
    axes[3].plot(estimate["t_s"], estimate["u_m_s"], label="u")
    axes[3].plot(guidance["t_s"], guidance["speed_set_m_s"], "--", label="u_z")
    axes[3].set_ylabel("surge u (m/s)")
    axes[4].plot(estimate["t_s"], estimate["v_m_s"])
    axes[4].set_ylabel("sway v (m/s)")
    axes[5].plot(estimate["t_s"], estimate["r_deg_s"])
    axes[5].set_ylabel("yaw rate r (deg/s)")
    axes[5].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_paths(log: Path) -> tuple[Path, Path]:
    """Where write_plots puts the figures of a log: <log>-route.png and <log>-signals.png."""
    stem = log.with_suffix("")
    return Path(f"{stem}-route.png"), Path(f"{stem}-signals.png")


def write_plots(run: RunData) -> list[Path]:
    """Both figures beside the log (:func:`plot_paths`)."""
    route_png, signals_png = plot_paths(run.path)
    return [plot_route(run, route_png), plot_signals(run, signals_png)]
