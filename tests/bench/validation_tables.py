"""The tables of docs/results.md "Validation (issue 21)": models identified from some silm-trial /
silm-lake zig-zags, validated on others with hil.ident.validation (free run and 30 s ahead).

    hil trial zigzag --amplitude A --speed U --duration 900 --log DIR/calm_zA_uU.mcap       (calm)
    hil trial zigzag hil/config/missions/silm-lake.toml --amplitude A --speed U --duration 900 \
        --log DIR/lake_zA_uU.mcap                                                            (lake)
    .venv/bin/python tests/bench/validation_tables.py DIR

Identification: hil.ident.steering (identmodels' weak forms; norrbin and nomoto1, pooled over the
training trials with their measured speeds, disturbance as named), the JSON written as `hil identify
--json` gives it (model, parameters, nondimensional), validation from those numbers alone.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from hil.ident import read_record, structures
from hil.ident.steering import Trial, physical_from_alpha, solve, speed_scales, weak_regression
from hil.ident.validation import nrmse_fit_percent, validate


def trial(path: Path) -> Trial:
    rec = read_record(path)
    return Trial(rec.t_s, rec.delta_deg, rec.psi_deg, rec.r_deg_s, rec.mean_speed_m_s(), str(path))


def identified_json(model: str, paths: list[Path], disturbance_s) -> dict:
    trials = [trial(p) for p in paths]
    regression = weak_regression(model, trials, disturbance_s=disturbance_s)
    estimate = solve(regression)
    params = physical_from_alpha(model, estimate.alpha)
    # the JSON's one δ0: the mean of the estimated disturbance (rudder-equivalent deg), if any
    extra = estimate.alpha[regression.n_alpha:]
    params["delta0_deg"] = float(np.mean(extra)) if extra.size else 0.0
    _, speed = speed_scales(trials)
    out = {"model": model, "parameters": params}
    if speed:
        nd = structures.to_nondimensional(model, params, speed, structures.BLUE_LADY_LENGTH_M)
        out["nondimensional"] = {**nd, "speed_m_s": speed, "length_m": structures.BLUE_LADY_LENGTH_M}
    return out


def table(directory: Path, model: str, train: list[str], val: list[str], disturbance_s, horizon):
    js = identified_json(model, [directory / f"{n}.mcap" for n in train], disturbance_s)
    p = js["parameters"]
    print(f"\n{model} from {', '.join(train)} (disturbance {disturbance_s}): "
          + ", ".join(f"{k} {v:.5g}" for k, v in p.items()))
    print("| validation trial | free-run fit % | " + (f"{horizon:g} s ahead fit % | persistence % |"
                                                     if horizon else ""))
    for n in val:
        rec = read_record(directory / f"{n}.mcap")
        entry = validate(js, rec, horizon_s=horizon)
        row = f"| {n} | {entry['free_run_fit_percent']:.1f} |"
        if horizon:
            k = int(round(horizon / 0.1))
            persistence = nrmse_fit_percent(rec.psi_deg[k:], rec.psi_deg[:-k])  # ψ̂(t + S) = ψ(t)
            row += f" {entry['fit_percent']:.1f} | {persistence:.1f} |"
        print(row)


def main(directory: Path) -> None:
    calm_val = ["calm_z10_u0.5", "calm_z15_u0.5", "calm_z10_u0.8", "calm_z15_u0.8", "calm_z20_u0.8"]
    for model in ("nomoto1", "norrbin"):
        table(directory, model, ["calm_z5_u0.5", "calm_z20_u0.5"], calm_val, math.inf, None)
    lake_val = ["lake_z15_u1.0", "lake_z10_u1.0", "lake_z20_u0.8", "lake_z15_u0.8"]
    for model in ("nomoto1", "norrbin"):
        table(directory, model, ["lake_z20_u1.0"], lake_val, 600.0, 30.0)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("logs/validation"))
