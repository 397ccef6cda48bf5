"""The figures that do not hold the user (issue 24 part 4): `hil sim` and `hil report` return once
both PNGs are on disk and whole, drawn by a child started before the run (hil.report.plot_process);
a figure that cannot be written is one line on stderr, the other figure and the summary still come."""
from __future__ import annotations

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
def sim_log(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("sim") / "run.mcap"


def test_hil_sim_returns_with_both_figures_on_disk(capsys, sim_log):
    assert main(["sim", "--duration", "90", "--log", str(sim_log)]) == 0
    out = capsys.readouterr().out
    route, signals = plot_paths(sim_log)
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
