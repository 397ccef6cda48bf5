"""A run's figures (hil.report.plots) drawn by a process of its own, started before the run.

Importing matplotlib and drawing the first figure (fonts, the PNG encoder) take about as long as
drawing both figures; a command that starts a PlotProcess before its run has that done on the
other core while the run goes, then hands over the run's data (:meth:`PlotProcess.draw`: the
RunData, pickled) and waits for the files (:meth:`PlotProcess.wait`). The child draws the two
figures at once (the route map in a forked copy of itself, the signals in itself), on both cores.

The child is ``python -m hil.report.plot_process`` in a session of its own (Ctrl-C on the terminal
is the caller's to handle; the caller kills the child on every way out). Protocol: one pickle
(RunData, [(figure, path), ...]) on its stdin, or nothing (the caller gave up: the child exits);
per figure one line back on its stdout, ``wrote PATH`` or ``error PATH<TAB>TEXT``. A failure is
one line of text naming the figure's file, never a traceback; the caller says it and goes on.
"""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

from hil.base.own_process import module_command
from hil.report.run_report import plot_paths

FIGURES = ("route", "signals")
"""The figures of a run, in the order of plot_paths."""


def one_line(exc: BaseException) -> str:
    """An exception as one line: its text (its type's name when it has none)."""
    text = " ".join(str(exc).split())
    if isinstance(exc, OSError) and exc.strerror:
        text = f"{exc.strerror}: {exc.filename}" if exc.filename else exc.strerror
    return text or type(exc).__name__


class PlotProcess:
    """The figures of one run, drawn by a child process (see the module). Use as a context
    manager (or call close): a child that is not needed any more is ended."""

    def __init__(self, route_from_log: bool = False) -> None:
        """route_from_log: the run handed over will not carry its Route (a RunData of load_run),
        so the child reads it from the mission logged with it and imports the mission reader (a
        second or so on a busy machine) while it waits, not after."""
        command, env = module_command("hil.report.plot_process",
                                      *(["--route-from-log"] if route_from_log else []))
        self._process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.DEVNULL, env=env, start_new_session=True)
        self._paths: list[Path] = []

    def __enter__(self) -> PlotProcess:
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def draw(self, run: Any) -> None:
        """Hand the run (a RunData) to the child: its figures go beside run.path (plot_paths)."""
        self._paths = list(plot_paths(run.path))
        try:
            pickle.dump((run, list(zip(FIGURES, map(str, self._paths)))), self._process.stdin,
                        protocol=pickle.HIGHEST_PROTOCOL)
        except BrokenPipeError:
            pass  # the child is gone: wait() says so
        self._close_stdin()

    def wait(self) -> tuple[list[Path], list[str]]:
        """Once every figure is on disk (or has failed): (the files written, in plot_paths order;
        one line per figure that failed, naming its file)."""
        self._close_stdin()
        answers = self._process.stdout.read().decode(errors="replace").splitlines()
        status = self._process.wait()
        written, errors = set(), {}
        for line in answers:
            word, _, rest = line.partition(" ")
            if word == "wrote":
                written.add(rest)
            elif word == "error":
                path, _, text = rest.partition("\t")
                errors[path] = text
        failures = []
        for path in map(str, self._paths):
            if path not in written:
                reason = errors.get(path, f"the plot process ended without drawing it (exit status "
                                          f"{status})")
                failures.append(f"plot {path} not written: {reason}")
        return [p for p in self._paths if str(p) in written], failures

    def close(self) -> None:
        """End the child if it still runs (the run failed, or no figures are wanted)."""
        self._close_stdin()
        if self._process.poll() is None:
            self._process.kill()
        self._process.wait()
        if self._process.stdout is not None:
            self._process.stdout.close()

    def _close_stdin(self) -> None:
        try:
            self._process.stdin.close()
        except BrokenPipeError:
            pass


# -- the child --------------------------------------------------------------------------------
_CANVASES: dict[str, Any] = {}
"""The child's empty (figure, axes) of each figure, made by _warm_up."""


def _warm_up(route_from_log: bool) -> Any:
    """Import the figures' module, draw a small figure (fonts, glyphs, the PNG encoder) and make
    the figures' empty axes, so that the run's figures cost only their own drawing; with
    route_from_log, import the mission reader too (hil.report.run_report.route_of_run)."""
    import io

    from hil.report import plots

    if route_from_log:
        import hil.config.mission  # noqa: F401

    fig, ax = plots.plt.subplots(figsize=(2, 2))
    ax.plot([0.0, 1.0], [0.0, 1.0], label="ψ δ")
    ax.legend()
    ax.set_title("warm-up ψ_k e_y (m)")
    fig.tight_layout()
    plots.save(fig, io.BytesIO(), 50)
    # the figures' empty axes, a fifth of drawing them, made before the data comes
    _CANVASES.update(route=plots.route_canvas(), signals=plots.signals_canvas())
    return plots


def _draw(plots: Any, run: Any, figure: str, path: str) -> str:
    """One figure, on its canvas made ahead of the data, as a status line."""
    try:
        if figure == "route":
            plots.plot_route(run, Path(path), _CANVASES["route"])
        else:
            plots.plot_signals(run, Path(path), _CANVASES["signals"])
        return f"wrote {path}"
    except Exception as exc:  # drawing or writing failed: say so in one line, the other goes on
        return f"error {path}\t{one_line(exc)}"


def _say(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def _child(argv: list[str]) -> int:
    try:
        plots = _warm_up("--route-from-log" in argv)
        warm_failure = None
    except Exception as exc:  # matplotlib missing or broken: every figure fails with this line
        plots, warm_failure = None, f"cannot draw ({one_line(exc)})"
    try:
        run, jobs = pickle.load(sys.stdin.buffer)
    except EOFError:
        return 0  # the caller wants no figures
    if warm_failure is not None:
        for _, path in jobs:
            _say(f"error {path}\t{warm_failure}")
        return 1
    sys.stdout.flush()
    forked = []
    for figure, path in jobs[:-1]:  # all but the last in forked copies, on the other core
        pid = os.fork()
        if pid == 0:
            _say(_draw(plots, run, figure, path))
            os._exit(0)
        forked.append(pid)
    _say(_draw(plots, run, *jobs[-1]))
    for pid in forked:
        os.waitpid(pid, 0)
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
