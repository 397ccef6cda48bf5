"""Benchmark (not a test): the whole `hil sim` command as the user waits for it, end to end.

    .venv/bin/python tests/bench/bench_sim_command.py [--repeats N] [TREE ...]

Each repeat runs, in every tree given (default: this one), `hil sim` of the bundled route with its
plots (the demo) and `hil sim --no-plots --json`, interleaved (tree A demo, tree B demo, tree A
json, tree B json, then the next repeat), so that a machine that slows down or speeds up meanwhile
weighs on every tree alike. A tree's command is its own `.venv/bin/hil` (else this interpreter with
the tree on PYTHONPATH); logs and figures go to a temporary directory. Printed: per tree and
variant the medians of the command's wall time, of simulated seconds over that wall time (the
issue's "end to end × real time") and of the loop's own figure the command prints.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VARIANTS = {"demo": [], "json": ["--no-plots", "--json"]}
"""The two commands timed: the demo (with its two PNGs) and the summary alone."""


def command(tree: Path) -> tuple[list[str], dict[str, str]]:
    """How to run `hil` of a tree: its own venv's entry point, else this Python on its sources."""
    entry = tree / ".venv" / "bin" / "hil"
    if entry.exists():
        return [str(entry)], dict(os.environ)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(tree), os.environ.get("PYTHONPATH"))
                                                      if p))
    return [sys.executable, "-m", "hil.cli"], env


def run_once(tree: Path, variant: str, directory: Path) -> dict[str, float]:
    """One command: its wall time (s), the simulated time (s) and the loop's own × real time."""
    argv, env = command(tree)
    log = directory / f"{tree.name}-{variant}.mcap"
    start = time.perf_counter()
    done = subprocess.run([*argv, "sim", "--log", str(log), *VARIANTS[variant]], capture_output=True,
                          text=True, env=env, cwd=directory)
    wall_s = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{tree}: hil sim failed ({(done.stderr.strip().splitlines() or ['?'])[-1]})")
    if variant == "json":
        summary = json.loads(done.stdout)
        sim_s, loop_speedup = summary["sim_seconds"], summary["speedup"]
    else:
        sim_s = float(re.search(r"legs, ([0-9.]+) s", done.stdout).group(1))
        loop_speedup = float(re.search(r"\(([0-9.]+)x real time\)", done.stdout).group(1))
        pngs = [p for p in directory.glob(f"{log.stem}-*.png") if p.stat().st_size > 0]
        if len(pngs) != 2:
            raise SystemExit(f"{tree}: hil sim returned without its two PNGs")
    for stale in directory.glob(f"{log.stem}*"):
        stale.unlink()
    return {"wall_s": wall_s, "x_real_time": sim_s / wall_s, "loop_x": loop_speedup}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="*", type=Path, default=[Path(__file__).resolve().parents[2]])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    results: dict[tuple[str, str], list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-sim-") as directory:
        for repeat in range(args.repeats):
            for variant in VARIANTS:
                for tree in args.trees:
                    figures = run_once(tree.resolve(), variant, Path(directory))
                    results.setdefault((str(tree), variant), []).append(figures)
                    print(f"repeat {repeat + 1}: {tree} {variant}: {figures['wall_s']:.2f} s wall, "
                          f"{figures['x_real_time']:.0f}x end to end", file=sys.stderr)
    print(f"\nmedians of {args.repeats} interleaved runs each (bundled route, `hil sim --log L` "
          "= demo with plots; `hil sim --log L --no-plots --json` = json)\n")
    print("| tree | command | wall s | sim s / wall s (end to end) | loop x real time |")
    print("|---|---|---|---|---|")
    for (tree, variant), runs in results.items():
        print(f"| {tree} | {variant} | {statistics.median(r['wall_s'] for r in runs):.2f} | "
              f"{statistics.median(r['x_real_time'] for r in runs):.0f} | "
              f"{statistics.median(r['loop_x'] for r in runs):.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
