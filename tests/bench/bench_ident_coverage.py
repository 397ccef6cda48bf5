"""Issue 21, "Done when": over 30 seeds of a first-order ship in a coloured yaw disturbance (an
Ornstein–Uhlenbeck process of 1 deg rudder-equivalent, 20 s correlation time; tests/ident_disturbed.py),
do the 95 % intervals of K and T of `hil identify`'s estimator cover the truth in >= 90 % of seeds,
with median half-widths <= 4 x the median error?

    .venv/bin/python tests/bench/bench_ident_coverage.py [--seeds 30] [--disturbance slow|constant|none]

Prints a Markdown table (docs/results.md, "Identification on the lake (issue 21)") and exits 1 if a
criterion fails.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from hil.ident.pipeline import Options, identify_steering  # noqa: E402
from hil.ident.steering import Trial  # noqa: E402
from ident_disturbed import SHIP_K_PER_S, SHIP_T_S, ou_zigzag  # noqa: E402


def coverage(seeds: range, options: Options) -> dict[str, dict[str, float]]:
    """{K, T: {coverage, median_error, median_half_width, ratio}} over the seeds (relative values)."""
    rows = {"K": [], "T": []}
    for seed in seeds:
        rec = ou_zigzag(seed)
        trial = Trial(rec["t_s"], rec["delta_deg"], rec["psi_deg"], rec["r_deg_s"], None, f"seed {seed}")
        result = identify_steering([trial], options)
        for name, truth in (("K", SHIP_K_PER_S), ("T", SHIP_T_S)):
            low, high = result.ci95[name]
            value = result.parameters[name]
            rows[name].append((abs(value - truth) / abs(truth), (high - low) / 2 / abs(truth),
                               low <= truth <= high))
    out = {}
    for name, values in rows.items():
        err, half, inside = (np.array(x) for x in zip(*values))
        out[name] = {"coverage": float(np.mean(inside)), "median_error": float(np.median(err)),
                     "median_half_width": float(np.median(half)),
                     "ratio": float(np.median(half) / np.median(err))}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--disturbance", default="slow", choices=("slow", "constant", "none"))
    args = parser.parse_args()
    start = time.perf_counter()
    table = coverage(range(args.seeds), Options(disturbance=args.disturbance))
    wall = time.perf_counter() - start
    print("| parameter | coverage of truth (95 % CI) | median error | median half-width | ratio |")
    print("|---|---|---|---|---|")
    ok = True
    for name, row in table.items():
        ok &= row["coverage"] >= 0.90 and row["ratio"] <= 4.0
        print(f"| {name} | {100 * row['coverage']:.0f} % | {100 * row['median_error']:.2f} % | "
              f"{100 * row['median_half_width']:.2f} % | {row['ratio']:.2f} |")
    print(f"\n{args.seeds} seeds, disturbance {args.disturbance}, {wall:.1f} s wall; "
          f"criteria (coverage >= 90 %, ratio <= 4): {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
