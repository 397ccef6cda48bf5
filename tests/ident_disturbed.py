"""A first-order Nomoto ship sailing a zig-zag in a coloured yaw disturbance (issue 21, part 4):
the seeded records of tests/test_ident_intervals.py and tests/bench/bench_ident_coverage.py.

T r' + r = K (δ + d), d an Ornstein–Uhlenbeck process (rudder-equivalent, deg) of standard deviation
``disturbance_deg`` and correlation time ``correlation_s``; rudder ±A at ``rudder_rate_deg_s``,
reversed when the heading change reaches ±A (heading measured by a gyro with white noise); stepped
exactly (zero-order hold on δ + d) on a grid ``substeps`` times finer than the record's dt_s.
"""
from __future__ import annotations

import math

import numpy as np

SHIP_K_PER_S = -0.0245   # the Blue Lady at 0.8 m/s, roughly (10/10 zig-zag)
SHIP_T_S = 15.0


def ou_zigzag(seed: int, K: float = SHIP_K_PER_S, T: float = SHIP_T_S, amplitude_deg: float = 10.0,
              duration_s: float = 900.0, dt_s: float = 0.1, substeps: int = 5,
              disturbance_deg: float = 1.0, correlation_s: float = 20.0,
              heading_noise_deg: float = 0.05, rate_noise_deg_s: float = 0.02,
              rudder_rate_deg_s: float = 5.0) -> dict[str, np.ndarray]:
    """{t_s, delta_deg, psi_deg, r_deg_s, d_deg} of one seeded zig-zag (d: the true disturbance)."""
    rng = np.random.default_rng(seed)
    h = dt_s / substeps
    decay_r = math.exp(-h / T)
    decay_d = math.exp(-h / correlation_s)
    kick_d = disturbance_deg * math.sqrt(1.0 - decay_d ** 2)
    n = int(round(duration_s / dt_s)) + 1
    out = {name: np.empty(n) for name in ("t_s", "delta_deg", "psi_deg", "r_deg_s", "d_deg")}
    psi = r = rudder = 0.0
    d = disturbance_deg * rng.standard_normal()
    command = -amplitude_deg if K < 0 else amplitude_deg  # first turn to starboard (heading +)
    for j in range(n):
        out["t_s"][j], out["delta_deg"][j], out["d_deg"][j] = j * dt_s, rudder, d
        out["psi_deg"][j], out["r_deg_s"][j] = psi, r
        if psi * math.copysign(1.0, K * command) >= amplitude_deg:
            command = -command
        for _ in range(substeps):
            rudder += max(-rudder_rate_deg_s * h, min(rudder_rate_deg_s * h, command - rudder))
            drive = K * (rudder + d)
            r_next = drive + (r - drive) * decay_r
            # exact ψ increment for r relaxing exponentially towards the drive over the step
            psi += drive * h + (r - drive) * T * (1.0 - decay_r)
            r = r_next
            d = d * decay_d + kick_d * rng.standard_normal()
    out["psi_deg"] = out["psi_deg"] + heading_noise_deg * rng.standard_normal(n)
    out["r_deg_s"] = out["r_deg_s"] + rate_noise_deg_s * rng.standard_normal(n)
    return out
