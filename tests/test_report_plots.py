"""Pictures a person reads (issue 22 part 7): the figures' titles, the truth drawn visibly above the
estimate, the signs on the axes, a map that fits the sailed track, "no data" on empty panels, box
plots whose scale does not exaggerate, and the trial plot. Real runs of the lockstep simulator."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from hil.batch.results import MIN_RELATIVE_SPAN, value_limits, write_box_plots
from hil.cli.main import main
from hil.report.plots import RUDDER_LABEL, map_limits, route_figure, signals_figure
from hil.report.run_report import load_run
from hil.report.trial_plot import trial_figure, trial_plot_path
from hil.report.trial_report import trial_report


@pytest.fixture(scope="module")
def trial_log(tmp_path_factory) -> Path:
    """`hil trial zigzag` as a user runs it: 10/10 at 0.5 m/s on silm-trial (a 10 km leg)."""
    log = tmp_path_factory.mktemp("trial") / "zigzag.mcap"
    assert main(["trial", "zigzag", "--log", str(log)]) == 0
    return log


def texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def test_the_trial_route_map_fits_the_sailed_track_not_the_10_km_leg(trial_log):
    run = load_run(trial_log)
    fig = route_figure(run)
    ax = fig.axes[0]
    north_span = np.ptp(ax.get_ylim())
    track = run.signals["/sim/truth"]
    assert np.ptp(track["x_m"]) < north_span < 2 * np.ptp(track["x_m"]) + 50  # not 10 000 m
    assert np.ptp(ax.get_xlim()) == pytest.approx(north_span, rel=0.02)  # metres are square
    assert any("route clipped" in t and "WP1 off the map" in t for t in texts(fig))
    plt.close(fig)


def test_the_truth_is_drawn_above_the_estimate_and_both_are_in_the_legend(trial_log):
    fig = route_figure(load_run(trial_log))
    lines = {line.get_label(): line for line in fig.axes[0].get_lines()}
    estimate, truth = lines["estimated track"], lines["true track"]
    assert truth.get_zorder() > estimate.get_zorder()
    assert truth.get_linewidth() < estimate.get_linewidth() and truth.get_linestyle() == "--"
    assert {"route", "estimated track", "true track"} <= {
        t.get_text() for t in fig.axes[0].get_legend().get_texts()}
    plt.close(fig)


def test_titles_name_mission_controller_source_and_date(trial_log):
    run = load_run(trial_log)
    for fig, title in ((route_figure(run), None), (signals_figure(run), None)):
        title = fig._suptitle.get_text() if fig._suptitle is not None else fig.axes[0].get_title()
        assert title.startswith("silm-trial: ")
        assert "controller lqg" in title and "source: sim run, zigzag.mcap" in title
        assert "2016-06-01 10:00 UTC" in title  # the simulated start of the mission
        plt.close(fig)


def test_signs_on_the_axes_and_no_data_where_a_topic_is_missing(trial_log):
    run = load_run(trial_log)
    fig = signals_figure(run)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert RUDDER_LABEL == "δ (deg, + to port)" and RUDDER_LABEL in labels
    assert any("+ to starboard" in label and "e_y" in label for label in labels)
    assert "no data" not in texts(fig)
    plt.close(fig)
    bare = dataclasses.replace(run, signals={k: v for k, v in run.signals.items()
                                             if k not in ("/guidance", "/actuators/state", "/sim/truth")})
    fig = signals_figure(bare)
    assert texts(fig).count("no data") == 1  # the cross-track panel; the rudder still has its command
    plt.close(fig)
    empty = dataclasses.replace(run, signals={"/control": run.signals["/control"]})
    fig = route_figure(empty)
    assert texts(fig)[-1] != "no data"  # the route is still drawn
    plt.close(fig)


def test_map_limits_frame_route_and_track_when_they_are_alike():
    track = np.column_stack([np.linspace(0, 400, 50), np.zeros(50)])
    route = np.array([[0.0, 0.0], [400.0, 0.0], [600.0, 120.0]])
    east, north, clipped = map_limits(track, route)
    assert not clipped and north[0] <= 0 and north[1] >= 600 and east[1] >= 120
    east, north, clipped = map_limits(track, np.array([[0.0, 0.0], [10_000.0, 0.0]]))
    assert clipped and north[1] < 1000


def test_box_plot_scale_does_not_exaggerate_a_tiny_spread(tmp_path):
    values = [4.0792 * (1 + 3e-4 * k) for k in (-1, 0, 1)]  # a 0.06 % spread
    low, high = value_limits(values)
    assert high - low == pytest.approx(MIN_RELATIVE_SPAN * np.median(values))
    assert value_limits([1.0, 2.0, 3.0]) is None  # a real spread: the library's own scale
    assert value_limits([0.0, 0.0]) == (-0.5, 0.5)
    cases = [{"error": None, "axes": {"controller": c}, "indices": dict(
        {"e_yE": v}, **({"cross_track_settled_m": 5.0} if c == "lqg" else {}))}
        for c in ("lqg", "pdpi") for v in values]
    assert write_box_plots(cases, ["controller"], tmp_path / "box.png").stat().st_size > 0


def test_hil_trial_writes_its_plot_with_overshoots_and_criteria(trial_log):
    assert trial_plot_path(trial_log).stat().st_size > 0
    run = load_run(trial_log)
    report = trial_report(run, kind="zigzag")
    fig = trial_figure(run, report)
    title = fig._suptitle.get_text()
    assert "zig-zag 10/10 deg, first rudder to starboard at 0.50 m/s" in title
    assert "IMO 10/10 zig-zag: first overshoot: " in title and "(limit 20 deg): pass" in title
    assert "IMO initial turning" in title
    overshoots = [t for t in texts(fig) if t.startswith("overshoot ")]
    assert len(overshoots) == len(report["zigzag"]["overshoots_deg"]) >= 2
    assert overshoots[0] == f"overshoot 1: {report['zigzag']['overshoots_deg'][0]:.2f}°"
    assert any(t.startswith("10° after ") for t in texts(fig))
    assert fig.axes[1].get_ylabel() == RUDDER_LABEL
    plt.close(fig)
