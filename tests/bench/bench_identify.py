"""Benchmark: Nomoto identification on simulated Mariner zig-zags (not part of the test suite).

Monte Carlo over seeds on a 10/10 zig-zag of the Mariner-class vessel (Wysocki eq. 20 and 26),
10 Hz, 1200 s, with white noise on the yaw rate (1, 3, 5, 10 % of its rms), the heading (0.05°)
and the rudder (0.1°). Methods, all on the same noisy samples:
- mf-r, mf-psi: this project's modulating-function method (hil.ident.nomoto defaults) from r and ψ;
- eq-err: equation-error least squares with numerical derivatives (Savitzky–Golay, cubic, 20.1 s
  window: the best of 1.1, 2.1, 5.1, 10.1 and 20.1 s at 5 % noise for both orders; short windows
  amplify noise, long ones smear the rudder's kinks);
- out-err: output-error fit of the simulated model with scipy.optimize.least_squares (started from
  eq-err, its time included);
- sindy-weak: PySINDy 2 weak form (WeakPDELibrary, linear library of [r, δ], 60 s subdomains,
  K = 200, plain least squares); second order with state [r, ṙ] and input [δ, δ̇] (derivatives
  by Savitzky–Golay), the only way to pose it in PySINDy's first-order form.
Prints a markdown table: bias and spread (mean and standard deviation of the relative error, %),
median |error| (%), failures and the median CPU time per estimate (one BLAS thread); then the
one-hour 10 Hz record.

Run:  .venv/bin/python tests/bench/bench_identify.py [--seeds 50]
(needs the bench extra: .venv/bin/pip install pysindy)
"""
from __future__ import annotations

import argparse
import math
import os
import time
import warnings
from collections.abc import Callable

# One BLAS thread: comparable timings between methods, and on a machine shared with other work.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402
import scipy.signal  # noqa: E402

from hil.ident.modulating import IdentificationError  # noqa: E402
from hil.ident.nomoto import Segment, identify  # noqa: E402
from sim.nomoto import (  # noqa: E402
    MARINER_FIRST_ORDER,
    MARINER_SECOND_ORDER,
    NomotoFirstOrder,
    NomotoSecondOrder,
    response_with_free_basis,
    zigzag,
)

DT_S = 0.1
DURATION_S = 1200.0
NOISE_LEVELS = (0.01, 0.03, 0.05, 0.10)
PSI_NOISE_DEG = 0.05
RUDDER_NOISE_DEG = 0.1
SAVGOL_WINDOW = {1: 201, 2: 201}  # samples, per model order (see the docstring)


def truth(order: int) -> dict[str, float]:
    if order == 1:
        return {"K": MARINER_FIRST_ORDER.K_per_s, "T": MARINER_FIRST_ORDER.T_s}
    p = MARINER_SECOND_ORDER
    return {"K": p.K_per_s, "T1": p.T1_s, "T2": p.T2_s, "T3": p.T3_s}


def from_coefficients(order: int, a0: float, a1: float, a2: float = 0.0, b1: float = 0.0
                      ) -> dict[str, float]:
    """(K, T) or (K, T1, T2, T3) from T r' + r = K δ / a2 r'' + a1 r' + a0 r = b1 δ' + δ."""
    if order == 1:
        return {"K": 1.0 / a0, "T": a1 / a0}
    total, product = a1 / a0, a2 / a0
    disc = total * total - 4 * product
    if disc < 0:
        raise ArithmeticError("complex time constants")
    root = math.sqrt(disc)
    return {"K": 1.0 / a0, "T1": (total - root) / 2, "T2": (total + root) / 2, "T3": b1}


# --- methods ---------------------------------------------------------------------------------

def mf(order: int, output: str) -> Callable[..., dict[str, float]]:
    def run(t, delta, r, psi):
        res = identify([Segment(t, delta, r if output == "r" else psi)], order=order, output=output)
        return {k: getattr(res, k) for k in truth(order)}
    return run


def _derivative(x: np.ndarray, order: int, model_order: int) -> np.ndarray:
    return scipy.signal.savgol_filter(x, SAVGOL_WINDOW[model_order], 3, deriv=order, delta=DT_S)


def equation_error(order: int, t, delta, r, psi) -> dict[str, float]:
    if order == 1:
        # T r' + r = K δ  ⇔  r = K δ − T r'
        a = np.column_stack([delta, -_derivative(r, 1, 1)])
        k, tc = np.linalg.lstsq(a, r, rcond=None)[0]
        return {"K": k, "T": tc}
    # a0 r + a1 r' + a2 r'' − b1 δ' = δ
    a = np.column_stack([r, _derivative(r, 1, 2), _derivative(r, 2, 2), -_derivative(delta, 1, 2)])
    a0, a1, a2, b1 = np.linalg.lstsq(a, delta, rcond=None)[0]
    return from_coefficients(2, a0, a1, a2, b1)


def output_error(order: int, t, delta, r, psi) -> dict[str, float]:
    try:
        start = equation_error(order, t, delta, r, psi)
        if not all(np.isfinite(list(start.values()))) or min(start.values()) <= 0:
            raise ArithmeticError
    except ArithmeticError:
        start = {k: 1.2 * v for k, v in truth(order).items()}
    names = list(start)

    def residual(theta):
        p = dict(zip(names, theta))
        plant = (NomotoFirstOrder(p["K"], p["T"]) if order == 1
                 else NomotoSecondOrder(p["K"], p["T1"], p["T2"], p["T3"]))
        forced, free = response_with_free_basis(plant, t, delta)
        basis = free[:, 0, :]
        x0 = np.linalg.lstsq(basis, r - forced[:, 0], rcond=None)[0]  # initial state, linear
        return forced[:, 0] + basis @ x0 - r

    sol = scipy.optimize.least_squares(residual, np.array([start[n] for n in names]),
                                       x_scale=np.abs([start[n] for n in names]), method="trf")
    return dict(zip(names, sol.x))


def sindy_weak(order: int, t, delta, r, psi) -> dict[str, float]:
    import pysindy as ps
    if order == 1:
        x, u = r[:, None], delta[:, None]
    else:
        x = np.column_stack([r, _derivative(r, 1, 2)])
        u = np.column_stack([delta, _derivative(delta, 1, 2)])
    library = ps.WeakPDELibrary(ps.PolynomialLibrary(degree=1, include_bias=False),
                                spatiotemporal_grid=t, K=200, H_xt=30.0, p=4)
    model = ps.SINDy(feature_library=library, optimizer=ps.STLSQ(threshold=0.0, alpha=0.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(x, t=t, u=u)
    coef = model.coefficients()
    if order == 1:
        c_r, c_d = coef[0]  # r' = −r/T + (K/T) δ
        return {"K": -c_d / c_r, "T": -1.0 / c_r}
    c_r, c_rd, c_d, c_dd = coef[1]  # r'' = −r/P − (S/P) r' + (K/P) δ + (K T3/P) δ'
    product = -1.0 / c_r
    k = c_d * product
    return from_coefficients(2, 1 / k, -c_rd * product / k, product / k, c_dd / c_d)


METHODS = {
    "mf-r": lambda order: mf(order, "r"),
    "mf-psi": lambda order: mf(order, "psi"),
    "eq-err": lambda order: (lambda *a: equation_error(order, *a)),
    "out-err": lambda order: (lambda *a: output_error(order, *a)),
    "sindy-weak": lambda order: (lambda *a: sindy_weak(order, *a)),
}


# --- experiment ------------------------------------------------------------------------------

def noisy(record, level: float, seed: int):
    rng = np.random.default_rng(seed)
    n = record.t_s.size
    rms = float(np.sqrt(np.mean(record.r_deg_s ** 2)))
    return (record.t_s, record.delta_deg + RUDDER_NOISE_DEG * rng.standard_normal(n),
            record.r_deg_s + level * rms * rng.standard_normal(n),
            record.psi_deg + PSI_NOISE_DEG * rng.standard_normal(n))


def monte_carlo(order: int, seeds: int, methods: list[str]) -> list[dict]:
    plant = MARINER_FIRST_ORDER if order == 1 else MARINER_SECOND_ORDER
    record = zigzag(plant, amplitude_deg=10.0, duration_s=DURATION_S, dt_s=DT_S)
    true = truth(order)
    rows = []
    for level in NOISE_LEVELS:
        data = [noisy(record, level, seed) for seed in range(seeds)]
        for name in methods:
            run = METHODS[name](order)
            errors, times, failures = [], [], 0
            for sample in data:
                start = time.process_time()  # CPU time: robust to other load on the machine
                try:
                    est = run(*sample)
                except (IdentificationError, ArithmeticError, ValueError, np.linalg.LinAlgError):
                    failures += 1
                    continue
                times.append(time.process_time() - start)
                errors.append([est[k] / v - 1.0 for k, v in true.items()])
            e = np.array(errors) * 100 if errors else np.full((1, len(true)), np.nan)
            rows.append({"order": order, "noise": level, "method": name, "params": list(true),
                         "bias": np.mean(e, 0), "spread": np.std(e, 0),
                         "median": np.median(np.abs(e), 0), "failures": failures,
                         "time_ms": 1e3 * float(np.median(times)) if times else math.nan})
    return rows


def one_hour() -> list[tuple[str, float, dict]]:
    """Identification time (best of 5) on a one-hour 10 Hz record, first and second order."""
    out = []
    for order, plant in ((1, MARINER_FIRST_ORDER), (2, MARINER_SECOND_ORDER)):
        record = zigzag(plant, amplitude_deg=10.0, duration_s=3600.0, dt_s=DT_S)
        t, delta, r, psi = noisy(record, 0.05, 0)
        for output, y in (("r", r), ("psi", psi)):
            identify([Segment(t, delta, y)], order=order, output=output)  # warm caches (lambdify)
            best, best_cpu, res = math.inf, math.inf, None
            for _ in range(5):
                start, start_cpu = time.perf_counter(), time.process_time()
                res = identify([Segment(t, delta, y)], order=order, output=output)
                best = min(best, time.perf_counter() - start)
                best_cpu = min(best_cpu, time.process_time() - start_cpu)
            out.append((f"order {order} from {output} ({t.size} samples)", best, best_cpu,
                        {k: getattr(res, k) for k in truth(order)}))
    return out


def markdown(rows: list[dict]) -> str:
    lines = []
    for order in sorted({r["order"] for r in rows}):
        params = next(r["params"] for r in rows if r["order"] == order)
        lines.append(f"\n**Order {order}** "
                     f"(true {', '.join(f'{k} = {v}' for k, v in truth(order).items())}); "
                     "cells: bias ± spread (median |error|), % of the true value; ms: median CPU time\n")
        lines.append("| noise r | method | " + " | ".join(params) + " | failed | ms/estimate |")
        lines.append("|---|---|" + "---|" * len(params) + "---|---|")
        for r in (r for r in rows if r["order"] == order):
            cells = [f"{b:+.3f} ± {s:.3f} ({m:.3f})" for b, s, m in zip(r["bias"], r["spread"], r["median"])]
            lines.append(f"| {100 * r['noise']:.0f} % | {r['method']} | " + " | ".join(cells)
                         + f" | {r['failures']} | {r['time_ms']:.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    args = parser.parse_args()
    rows = monte_carlo(1, args.seeds, args.methods) + monte_carlo(2, args.seeds, args.methods)
    report = [f"Mariner 10/10 zig-zag, {DURATION_S:.0f} s at {1 / DT_S:.0f} Hz, {args.seeds} seeds; "
              f"noise: r as listed (% of rms), ψ {PSI_NOISE_DEG}°, δ {RUDDER_NOISE_DEG}°", markdown(rows),
              "\n**One-hour 10 Hz record** (5 % r noise; best of 5, includes the fit measure)\n",
              "| record | wall time (s) | CPU time (s) | estimate |", "|---|---|---|---|"]
    for label, seconds, cpu, est in one_hour():
        report.append(f"| {label} | {seconds:.3f} | {cpu:.3f} | "
                      + ", ".join(f"{k} = {v:.4g}" for k, v in est.items()) + " |")
    print("\n".join(report))


if __name__ == "__main__":
    main()
