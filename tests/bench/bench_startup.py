"""How long `hil` makes a user wait before it does anything (issue 24, parts 1 and 5).

Each row is one command, run as a fresh process, in interleaved repeats (every command once per
round, so a noisy neighbour hits all rows alike); the table gives the median wall time, the median
CPU time of the process (user + system, its children included: less sensitive to a loaded machine
than the wall) and the ratio of the wall to ``python -c "import numpy"`` in the same run:

- ``import numpy``: the reference of issue 24's done-when (`hil --help` within 3x of it);
- ``hil --help``, ``hil sim --help``, ``hil --version``, ``hil sim --bogus`` (a one-line error):
  the parser alone;
- ``hil sim … first tick``: from the start of the process to the first call of the step (the
  process prints a mark there and stops the run as Ctrl-C would), without and with the plots;
- ``hil identify LOG --window auto --json``: the whole command on the bundled trial's log (made
  once with ``hil trial zigzag`` when --log is not given).

With several ``--python`` (e.g. the baseline tree's venv and this one's) every row is measured for
each interpreter, interleaved, and printed side by side: a before/after in one run.

    python tests/bench/bench_startup.py [--repeats 11] [--python PY ...] [--log TRIAL.mcap]
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FIRST_TICK_MARK = "FIRST_TICK"
# Runs `hil` with the step patched to print a mark at its first call and stop the run there.
FIRST_TICK_WRAPPER = f"""
import sys
import hil.core.step as step
def first_step(self, *args, **kwargs):
    print({FIRST_TICK_MARK!r}, flush=True)
    raise KeyboardInterrupt
step.Gateway.step = first_step
from hil.cli.main import main
sys.exit(main(sys.argv[1:]))
"""
HIL = "from hil.cli.main import main; import sys; sys.exit(main(sys.argv[1:]))"


def rows(log: Path, scratch: Path) -> list[tuple[str, list[str], str | None]]:
    """(label, arguments after the interpreter, the stdout mark that ends the measurement or None:
    the process's exit)."""
    tick_log = str(scratch / "first-tick.mcap")
    return [
        ('python -c "import numpy"', ["-c", "import numpy"], None),
        ("hil --help", ["-c", HIL, "--help"], None),
        ("hil sim --help", ["-c", HIL, "sim", "--help"], None),
        ("hil --version", ["-c", HIL, "--version"], None),
        ("hil sim --bogus (exit 2)", ["-c", HIL, "sim", "--bogus"], None),
        ("hil sim --no-plots: first tick", ["-c", FIRST_TICK_WRAPPER, "sim", "--no-plots",
                                            "--log", tick_log], FIRST_TICK_MARK),
        ("hil sim: first tick", ["-c", FIRST_TICK_WRAPPER, "sim", "--log", tick_log], FIRST_TICK_MARK),
        ("hil identify LOG --window auto --json", ["-c", HIL, "identify", str(log), "--window", "auto",
                                                   "--json"], None),
    ]


def measure(python: str, args: list[str], mark: str | None, cwd: Path) -> tuple[float, float]:
    """(wall s to the mark or the exit, CPU s of the process and its children)."""
    start = time.perf_counter()
    process = subprocess.Popen([python, *args], cwd=cwd, stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL, text=True)
    wall = None
    for line in process.stdout:
        if mark is not None and wall is None and line.strip() == mark:
            wall = time.perf_counter() - start
    _pid, _status, usage = os.wait4(process.pid, 0)
    end = time.perf_counter() - start
    process.returncode = 0  # reaped by wait4
    return (end if wall is None else wall), usage.ru_utime + usage.ru_stime


def trial_log(python: str, scratch: Path) -> Path:
    """The bundled trial's log, sailed once (`hil trial zigzag`, its bundled mission)."""
    log = scratch / "trial.mcap"
    subprocess.run([python, "-c", HIL, "trial", "zigzag", "--log", str(log), "--json"], check=True,
                   stdout=subprocess.DEVNULL, cwd=scratch)
    return log


def table(labels: list[str], pythons: list[str], walls: dict, cpus: dict) -> str:
    reference = {py: statistics.median(walls[(labels[0], py)]) for py in pythons}
    head = f"{'command':42s}" + "".join(f" | {'wall s':>7s} {'cpu s':>7s} {'x numpy':>7s}" for _ in pythons)
    lines = ["python: " + "; ".join(f"[{i + 1}] {py}" for i, py in enumerate(pythons)), head,
             "-" * len(head)]
    for label in labels:
        cells = ""
        for py in pythons:
            wall = statistics.median(walls[(label, py)])
            cells += f" | {wall:7.3f} {statistics.median(cpus[(label, py)]):7.3f} {wall / reference[py]:7.2f}"
        lines.append(f"{label:42s}{cells}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=11, help="rounds (default 11)")
    parser.add_argument("--python", action="append", help="interpreter(s) with hil installed "
                        "(default: this one); several are measured side by side")
    parser.add_argument("--log", type=Path, help="the trial log for identify (default: sail one)")
    args = parser.parse_args()
    pythons = args.python or [sys.executable]
    scratch = Path(tempfile.mkdtemp(prefix="bench-startup-"))
    try:
        log = args.log.resolve() if args.log else trial_log(pythons[0], scratch)
        plan = rows(log, scratch)
        walls: dict = {}
        cpus: dict = {}
        for _round in range(args.repeats):
            for label, argv, mark in plan:
                for py in pythons:
                    wall, cpu = measure(py, argv, mark, scratch)
                    walls.setdefault((label, py), []).append(wall)
                    cpus.setdefault((label, py), []).append(cpu)
        print(f"{args.repeats} interleaved rounds, medians; load average before the last round: "
              f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")
        print(table([label for label, _, _ in plan], pythons, walls, cpus))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
