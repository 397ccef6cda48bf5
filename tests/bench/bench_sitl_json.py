"""SITL time over wall time with the Blue Lady plant as ArduPilot's JSON physics (issue 23), at a few
SIM_RATE_HZ and ``--speedup`` settings; not in the suite.

    ARDUPILOT_SITL=/path/to/ardurover python tests/bench/bench_sitl_json.py [--sitl-seconds 60]
        [--rates 100,200,400,1200] [--speedups 10,1000] [--repeat 1] [--json OUT.json]

Each setting is one fresh session (tests/sitl_json_session.py ``pace``: its own network namespace,
the physics server, ardurover with blue-lady.parm and a MAVLink client on serial0): from the first
frame, ``--sitl-seconds`` of SITL time with the firmware disarmed and its EKF starting. Printed per
setting (median over ``--repeat``): SITL s / wall s, frames per wall second, and the physics' own
share (wall time inside ``LockstepPhysics.answer`` per frame, µs). ``--speedup 1000`` stands for "as
fast as the two processes go": SITL then never waits for the wall clock. Figures depend on the
machine's load: docs/ardupilot.md gives the ones measured here and under what load.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SESSION = ROOT / "tests" / "sitl_json_session.py"


def run_setting(rate_hz: int, speedup: float, sitl_seconds: float, workdir: Path) -> dict:
    """One pace session: its JSON result."""
    out = workdir / f"pace-{rate_hz}-{speedup:g}.json"
    done = subprocess.run([sys.executable, str(SESSION), "pace", str(out), "--rate", str(rate_hz),
                           "--speedup", f"{speedup:g}", "--sitl-seconds", str(sitl_seconds)],
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True,
                          timeout=max(1200.0, 60.0 * sitl_seconds))
    if done.returncode != 0:
        raise RuntimeError(f"session failed at {rate_hz} Hz, speedup {speedup}:\n{done.stderr[-2000:]}")
    return json.loads(out.read_text())


def summary(runs: list[dict]) -> dict:
    """Medians over the repeats of one setting."""
    return {"ratio": statistics.median(r["sitl_s"] / r["wall_s"] for r in runs),
            "frames_per_s": statistics.median(r["frames"] / r["wall_s"] for r in runs),
            "physics_us": statistics.median(1e6 * r["physics_s"] / r["frames"] for r in runs),
            "physics_share": statistics.median(r["physics_s"] / r["wall_s"] for r in runs),
            "resends": sum(r["resends"] for r in runs)}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sitl-seconds", type=float, default=60.0)
    parser.add_argument("--rates", default="100,200,400,1200")
    parser.add_argument("--speedups", default="10,1000")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    if not os.environ.get("ARDUPILOT_SITL"):
        print("ARDUPILOT_SITL is not set: give the path of an ardurover binary", file=sys.stderr)
        return 2
    rates = [int(value) for value in args.rates.split(",")]
    speedups = [float(value) for value in args.speedups.split(",")]
    results = []
    print(f"| SIM_RATE_HZ | --speedup | SITL s / wall s | frames / wall s | physics µs / frame "
          f"| physics share of wall | resends |  ({args.sitl_seconds:g} s SITL, median of {args.repeat})")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory(prefix="bench-sitl-json-") as workdir:
        for rate_hz in rates:
            for speedup in speedups:
                runs = [run_setting(rate_hz, speedup, args.sitl_seconds, Path(workdir))
                        for _ in range(args.repeat)]
                row = {"rate_hz": rate_hz, "speedup": speedup, **summary(runs), "runs": runs}
                results.append(row)
                print(f"| {rate_hz} | {speedup:g} | {row['ratio']:.1f} | {row['frames_per_s']:.0f} | "
                      f"{row['physics_us']:.0f} | {row['physics_share']:.0%} | {row['resends']} |",
                      flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
