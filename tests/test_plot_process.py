"""The figures that do not hold the user (issue 24 part 4): `hil sim` and `hil report` return once
both PNGs are on disk and whole, drawn by a child started before the run (hil.report.plot_process);
a figure that cannot be written is one line on stderr, the other figure and the summary still come."""
from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest
from PIL import Image

from hil.cli.main import main
from hil.report.plot_process import PlotProcess, plot_paths
from hil.report.run_report import load_run

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_valid_png(path: Path) -> None:
    assert path.read_bytes()[:8] == PNG_MAGIC, path
    with Image.open(path) as image:
        image.verify()  # the whole file: chunks and their CRCs
    with Image.open(path) as image:
        image.load()   # and its pixels decode
        assert image.size[0] > 500 and image.size[1] > 500


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory) -> tuple[Path, str]:
    """`hil sim --duration 90` with its plots: (the log, what it printed); the PNGs are checked
    before any other test touches them."""
    log = tmp_path_factory.mktemp("sim") / "run.mcap"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["sim", "--duration", "90", "--log", str(log)]) == 0
    for path in plot_paths(log):
        assert_valid_png(path)  # on disk and whole the moment the command returned
    return log, printed.getvalue()


@pytest.fixture
def sim_log(sim_run) -> Path:
    return sim_run[0]


def test_hil_sim_returns_with_both_figures_on_disk(sim_run):
    log, out = sim_run
    route, signals = plot_paths(log)
    assert out.rstrip().splitlines()[-1].endswith(f"plots: {route}, {signals}")
    for path in (route, signals):
        assert_valid_png(path)


def test_hil_report_draws_them_again_from_the_log(capsys, sim_log):
    for path in plot_paths(sim_log):
        path.unlink(missing_ok=True)
    assert main(["report", str(sim_log), "--json"]) == 0
    assert all(path.exists() for path in plot_paths(sim_log))
    for path in plot_paths(sim_log):
        assert_valid_png(path)


def test_the_childs_figures_are_those_drawn_in_process_pixel_for_pixel(tmp_path, sim_log):
    """The child draws on axes made before the data came (and the route from the log's mission):
    the same pictures as write_plots in this process."""
    import numpy as np

    from hil.report.plots import write_plots

    run = load_run(sim_log)
    (tmp_path / "here").mkdir()
    (tmp_path / "child").mkdir()
    run.path = tmp_path / "here" / "run.mcap"  # the same name: the titles carry it
    in_process = [np.asarray(Image.open(path)) for path in write_plots(run)]
    run.path = tmp_path / "child" / "run.mcap"
    with PlotProcess(route_from_log=True) as plotter:
        plotter.draw(run)
        written, failures = plotter.wait()
    assert failures == [] and written == list(plot_paths(run.path))
    for mine, theirs in zip(in_process, (np.asarray(Image.open(path)) for path in written)):
        assert mine.shape == theirs.shape and np.array_equal(mine, theirs)


def test_a_figure_that_cannot_be_written_is_one_line_and_the_rest_still_comes(capsys, tmp_path):
    log = tmp_path / "run.mcap"
    route, signals = plot_paths(log)
    route.symlink_to(tmp_path / "gone" / "route.png")  # passes the check before the run, fails after
    status = main(["sim", "--duration", "60", "--log", str(log)])
    out, err = capsys.readouterr()
    assert status == 1
    assert err.splitlines() == [err.strip()] and err.startswith(f"hil: error: plot {route} not written: ")
    assert "No such file or directory" in err
    assert "estimate" in out and out.rstrip().splitlines()[-1].endswith(f"plots: {signals}")
    assert_valid_png(signals)


def test_a_plot_process_reports_each_figure_it_could_not_write(tmp_path, sim_log):
    run = load_run(sim_log)
    run.path = tmp_path / "missing-directory" / "run.mcap"
    with PlotProcess() as plotter:
        plotter.draw(run)
        written, failures = plotter.wait()
    assert written == []
    assert [f.split(" not written: ")[0] for f in failures] == [f"plot {p}" for p in plot_paths(run.path)]
    assert all("\n" not in f and "No such file or directory" in f for f in failures)


def test_a_plot_process_not_needed_is_ended(tmp_path):
    plotter = PlotProcess()
    plotter.close()  # the run failed before there was anything to draw
    assert plotter._process.returncode is not None
