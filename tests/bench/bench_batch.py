"""Benchmark (not a test): throughput of `hil batch` on 1 and 2 local Dask workers, and where one
case's time goes.

    .venv/bin/python tests/bench/bench_batch.py [--cases 32] [--duration 1800] [--workers 1 2]
                                                [--rounds 4]

1. The same sweep — the bundled mission (silm-3leg, LQG) over seeds 1..N, logs written — on a
   LocalCluster of 1 and of 2 worker processes: cases per minute, and the speed-up of 2 workers over
   one (issue 13 target >= 1.8x on a 2-core machine). Both clusters are started and warmed up first
   (one short case per worker: imports) and their start-up is shown apart. The sweep is then sailed
   in rounds (N / rounds seeds each), every round on each cluster in turn, the order swapped from
   round to round: this VM's own speed drifts by up to 1.6x over minutes, and a drift that falls
   on one cluster's whole run and not on the other's would be measured as scaling. Each round's
   ratio is shown, and the rate is over all rounds.
   The batch's log writer is in each worker's process (hil/batch/engine.py says why); the
   "1 worker, writer child" row is the same sweep with the writer in a child process as `hil sim`
   has it, for comparison.
2. Where one case's time goes: the case's own timing (lockstep, summary from its log, set-up) from
   the batch, the Dask overhead (wall per case on 1 worker minus the case's own), and a cProfile of
   one case in this process, its time by room (the step, the plant and sensors, the intake and
   NMEA parsing, the log writer, the summary).
Prints markdown tables.
"""
from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import statistics
import tempfile
import time
from collections.abc import Iterable
from contextlib import ExitStack
from pathlib import Path

from hil.batch.engine import CaseTask, dask_client, run_case, worker_count
from hil.batch.sweep import load_sweep
from hil.batch.sweep_run import run_sweep

# cProfile time (own time, tottime) by where the function lives
ROOMS = (("the step (hil/core: estimator, guidance, controller)", ("hil/core/",)),
         ("plant and sensors (sim/)", ("/sim/",)),
         ("intake and NMEA parsing (hil/run/intake, drivers, pynmeagps)",
          ("hil/run/intake", "drivers/", "pynmeagps")),
         ("log writer (hil/log, mcap, json, zstd)", ("hil/log/", "mcap/", "json/", "zstandard")),
         ("summary (hil/report, hil/batch)", ("hil/report/", "hil/batch/")),
         ("lockstep loop (hil/run/lockstep)", ("hil/run/lockstep",)),
         ("numpy", ("numpy/",)))


def write_sweep(directory: Path, seeds: Iterable[int], duration_s: float) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "bench.toml"
    listed = ", ".join(str(s) for s in seeds)
    path.write_text(f'mission = "silm-3leg"\nduration_s = {duration_s}\n[axes]\n"sim.seed" = [{listed}]\n')
    return path


def warm_up(client, directory: Path) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    sweep = load_sweep(write_sweep(directory, [1], 5.0))
    case = sweep.cases[0]
    tasks = [CaseTask(i, case.axes, case.seed, case.mission_text, "warm-up", 5.0, None)
             for i in range(worker_count(client))]
    client.gather(client.map(run_case, tasks, pure=False))


def sweep_round(client, sweep_path: Path, directory: Path, log_writer: str) -> dict:
    """One round's cases on the client; their timings."""
    sweep = load_sweep(sweep_path)
    result = run_sweep(sweep, client, directory / "out", directory / "logs", log_writer=log_writer)
    if result["failed"]:
        raise SystemExit(f"{result['failed']} cases failed: {result['cases'][0]['error']}")
    return {"wall_s": result["wall_seconds"], "cases": result["cases"]}


def measure(worker_counts: list[int], cases: int, rounds: int, duration_s: float, directory: Path,
            log_writer: str) -> list[dict]:
    """Every cluster sails every round (interleaved, see the module docstring); a row per cluster."""
    rows = {}
    with ExitStack() as clusters:
        clients = {}
        for workers in worker_counts:
            start = time.perf_counter()
            client = clusters.enter_context(dask_client(None, workers))
            started = time.perf_counter()
            warm_up(client, directory / f"w{workers}{log_writer}")
            clients[workers] = client
            rows[workers] = {"workers": workers, "writer": log_writer, "cluster_s": started - start,
                             "warm_s": time.perf_counter() - started, "wall_s": 0.0, "cases": [],
                             "round_rates": []}
        per_round = max(1, cases // rounds)
        for index in range(rounds):
            seeds = range(1 + index * per_round, 1 + (index + 1) * per_round)
            round_dir = directory / f"round{index}"
            sweep_path = write_sweep(round_dir, seeds, duration_s)
            order = worker_counts if index % 2 == 0 else worker_counts[::-1]
            for workers in order:
                done = sweep_round(clients[workers], sweep_path, round_dir / f"{workers}{log_writer}",
                                   log_writer)
                row = rows[workers]
                row["wall_s"] += done["wall_s"]
                row["cases"] += done["cases"]
                row["round_rates"].append(len(done["cases"]) / done["wall_s"] * 60.0)
    for row in rows.values():
        cases_done = row.pop("cases")
        row.update({"cases_per_min": len(cases_done) / row["wall_s"] * 60.0,
                    "n_cases": len(cases_done),
                    "sim_s": sum(c["sim_seconds"] for c in cases_done),
                    "case_s": statistics.mean(c["wall_seconds"] for c in cases_done),
                    "lockstep_s": statistics.mean(c["timing"]["lockstep_s"] for c in cases_done),
                    "summary_s": statistics.mean(c["timing"]["summary_s"] for c in cases_done),
                    "setup_s": statistics.mean(c["timing"]["setup_s"] for c in cases_done),
                    "cpu_s": statistics.mean(c["timing"]["cpu_s"] for c in cases_done),
                    "load": os.getloadavg()[0]})
    return [rows[w] for w in worker_counts]


def profile_case(sweep_path: Path, directory: Path) -> tuple[float, list[tuple[str, float]]]:
    sweep = load_sweep(sweep_path)
    case = sweep.cases[0]
    task = CaseTask(0, case.axes, case.seed, case.mission_text, "profiled", sweep.duration_s,
                    str(directory / "profiled.mcap"))
    profiler = cProfile.Profile()
    start = time.perf_counter()
    profiler.runcall(run_case, task)
    total = time.perf_counter() - start
    stats = pstats.Stats(profiler).stats
    by_room = {name: 0.0 for name, _ in ROOMS}
    other = 0.0
    for (filename, _, _), (_, _, tottime, _, _) in stats.items():
        for name, needles in ROOMS:
            if any(n in filename for n in needles):
                by_room[name] += tottime
                break
        else:
            other += tottime
    profiled = sum(by_room.values()) + other
    shares = ([(name, t / profiled) for name, t in by_room.items()]
              + [("other (builtins, gc, ...)", other / profiled)])
    return total, shares


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=32)
    parser.add_argument("--duration", type=float, default=1800.0,
                        help="simulated seconds per case at most (the route ends sooner: ~1160 s)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--rounds", type=int, default=4,
                        help="interleaved rounds the cases are split into (see the docstring)")
    parser.add_argument("--no-child-writer", action="store_true",
                        help="skip the 1-worker run with the writer in a child process")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        rows = measure(args.workers, args.cases, args.rounds, args.duration, directory, "inline")
        if not args.no_child_writer:
            rows += measure([1], args.cases, args.rounds, args.duration, directory, "process")
        one = rows[0]["cases_per_min"]
        n_cases = rows[0]["n_cases"]
        print(f"\n{n_cases} cases of silm-3leg (LQG, seeds 1..{n_cases}, at most "
              f"{args.duration:g} s simulated each), logs written, in {args.rounds} interleaved "
              "rounds\n")
        print("| workers | log writer | cluster start s | warm-up s | sweep wall s | cases/min | "
              "x one worker | sim s / wall s | worker CPU s per case | load average (1 min) after |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['workers']} | {'in the worker' if r['writer'] == 'inline' else 'child process'} "
                  f"| {r['cluster_s']:.1f} | {r['warm_s']:.1f} | {r['wall_s']:.1f} | "
                  f"{r['cases_per_min']:.2f} | {r['cases_per_min'] / one:.2f} | "
                  f"{r['sim_s'] / r['wall_s']:.0f} | {r['cpu_s']:.2f} | {r['load']:.1f} |")
        print("\nCases per minute round by round (each round on every cluster in turn):\n")
        print("| round | " + " | ".join(f"{r['workers']} worker(s), {r['writer']}" for r in rows)
              + f" | x one worker ({rows[1]['workers'] if len(rows) > 1 else '-'} against 1) |")
        print("|---|" + "---|" * len(rows) + "---|")
        for index in range(args.rounds):
            rates = [r["round_rates"][index] for r in rows]
            ratio = f"{rates[1] / rates[0]:.2f}" if len(rates) > 1 else ""
            print(f"| {index + 1} | " + " | ".join(f"{rate:.2f}" for rate in rates) + f" | {ratio} |")
        first = rows[0]
        dask_s = first["wall_s"] / n_cases - first["case_s"]
        print("\nOne case on 1 worker (mean over the sweep, s):\n")
        print("| lockstep run | summary from the log | set-up (mission, imports) | Dask per case | total |")
        print("|---|---|---|---|---|")
        print(f"| {first['lockstep_s']:.2f} | {first['summary_s']:.2f} | {first['setup_s']:.3f} | "
              f"{dask_s:.3f} | {first['wall_s'] / n_cases:.2f} |")
        total, shares = profile_case(write_sweep(directory / "profiled", [1], args.duration), directory)
        print(f"\nOne case under cProfile in this process ({total:.1f} s with the profiler's "
              "overhead), own time by room:\n")
        print("| where | share |")
        print("|---|---|")
        for name, share in shares:
            print(f"| {name} | {100 * share:.1f} % |")


if __name__ == "__main__":
    main()
