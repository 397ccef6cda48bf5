"""Identification of a 15-minute record with validation on two others: the modulating-function
path (hil.ident.steering + hil.ident.validation, free run and 30 s ahead) against an output-error
fit (scipy least_squares on structures.simulate, seeded at the linearized plant) on the same
records. CPU time (time.process_time), median of --repeat runs.

    .venv/bin/python tests/bench/bench_ident_validate.py DIR [--repeat 5]

DIR holds calm_z20_u0.5.mcap (train), calm_z10_u0.5.mcap and calm_z15_u0.8.mcap (validation), as
tests/bench/validation_tables.py makes them.
"""
from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from hil.ident import read_record, structures
from hil.ident.steering import Trial, physical_from_alpha, solve, weak_regression
from hil.ident.validation import validate


def mf_path(train, vals, model: str) -> list[float]:
    trial = Trial(train.t_s, train.delta_deg, train.psi_deg, train.r_deg_s, train.mean_speed_m_s())
    params = physical_from_alpha(model, solve(weak_regression(model, [trial], disturbance_s=math.inf)).alpha)
    params["delta0_deg"] = 0.0
    js = {"model": model, "parameters": params}
    return [validate(js, v, horizon_s=30.0)["free_run_fit_percent"] for v in vals]


def oe_path(train, vals, model: str) -> list[float]:
    names = [n for n in structures.parameter_names(model) if n != "delta0_deg"]
    seed = {"K": -0.0235, "T": 44.0, "n3": 0.0}

    def residual(x):
        params = dict(zip(names, x), delta0_deg=0.0)
        psi, _ = structures.simulate(model, params, train.t_s, train.delta_deg,
                                     train.psi_deg[0], train.r_deg_s[0])
        return psi - train.psi_deg

    fit = least_squares(residual, [seed[n] for n in names], x_scale="jac")
    js = {"model": model, "parameters": dict(zip(names, fit.x), delta0_deg=0.0)}
    return [validate(js, v, horizon_s=30.0)["free_run_fit_percent"] for v in vals]


def timed(fn, *args, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        start = time.process_time()
        out = fn(*args)
        times.append(time.process_time() - start)
    return statistics.median(times), out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("directory", type=Path)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    train = read_record(args.directory / "calm_z20_u0.5.mcap")
    vals = [read_record(args.directory / n) for n in ("calm_z10_u0.5.mcap", "calm_z15_u0.8.mcap")]
    print(f"train {train.t_s[-1] - train.t_s[0]:.0f} s at {np.median(np.diff(train.t_s)):.2f} s; "
          "validation on 2 records (free run + 30 s ahead)")
    print("| path | model | CPU s (median) | free-run fits % |\n|---|---|---|---|")
    for model in ("nomoto1", "norrbin"):
        for name, fn in (("modulating functions + validation", mf_path),
                         ("output error + validation", oe_path)):
            seconds, fits = timed(fn, train, vals, model, repeat=args.repeat if fn is mf_path else 1)
            print(f"| {name} | {model} | {seconds:.3f} | {', '.join(f'{f:.1f}' for f in fits)} |")


if __name__ == "__main__":
    main()
