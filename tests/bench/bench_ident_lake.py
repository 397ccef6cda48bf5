"""Issue 21's lake figures for `hil identify` (docs/results.md, "Identification on the lake (issue 21)").

    .venv/bin/python tests/bench/bench_ident_lake.py [--dir DIR]

Sails the trials with the trial command's own code (hil.cli.ident.run_trial, the bundled missions;
about a minute), then prints Markdown tables:
1. lake against calm: nomoto1 and norrbin at 0.8 m/s, 10/15/20 deg zig-zags, `silm-lake` against
   `silm-trial`: K, T, their 95 % intervals, the verdict, the departure from the calm value and
   whether the interval covers it;
2. across amplitudes and speeds: models fitted on the calm 0.8 m/s 10 and 20 deg zig-zags (pooled,
   non-dimensional) predicting the 15 deg zig-zag and trials at 0.5 and 1.0 m/s: free-run heading
   fit, computed by hil.ident.select.validation_fit and again from the JSON numbers alone;
3. mission logs and a straight line: the verdict and the residual whiteness;
4. the time of the modulating-function path on a 15-minute record.
Each identification runs the command (`hil identify ... --json`) as a user would.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hil.cli.ident import run_trial
from hil.cli.main import main as hil_main
from hil.config.mission import bundled_mission_path, load_mission
from hil.core.trials import TrialSettings
from hil.ident import structures
from hil.ident.diagnostics import fit_percent
from hil.ident.records import trials_from_record
from hil.ident.sources import read_record
from hil.run.lockstep import run_lockstep

EXECUTE_S = 30.0  # the trials' approach (silm-trial [trial] approach_s)
TRIALS = {"calm-0.8-10": ("silm-trial", 0.8, 10.0), "calm-0.8-15": ("silm-trial", 0.8, 15.0),
          "calm-0.8-20": ("silm-trial", 0.8, 20.0), "lake-0.8-10": ("silm-lake", 0.8, 10.0),
          "lake-0.8-15": ("silm-lake", 0.8, 15.0), "lake-0.8-20": ("silm-lake", 0.8, 20.0),
          "calm-0.5-10": ("silm-trial", 0.5, 10.0), "calm-0.5-20": ("silm-trial", 0.5, 20.0),
          "calm-1.0-15": ("silm-trial", 1.0, 15.0)}


def sail(folder: Path) -> dict[str, Path]:
    logs = {}
    for name, (mission, speed, amplitude) in TRIALS.items():
        path = folder / f"{name}.mcap"
        if not path.exists():
            settings = TrialSettings(kind="zigzag", amplitude_deg=amplitude, approach_speed_m_s=speed,
                                     duration_s=600.0)
            run_trial(load_mission(bundled_mission_path(mission)), settings, path)
        logs[name] = path
    return logs


def identify(*args: str) -> tuple[dict, float]:
    out = io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(out):
        hil_main(["identify", *args, "--json"])
    return json.loads(out.getvalue().strip().splitlines()[-1]), time.perf_counter() - start


def window(path: Path) -> list[str]:
    end = float(read_record(path).t_s[-1])
    return ["--window", f"{EXECUTE_S:g}", f"{end:g}"]


def interval(out: dict, name: str) -> str:
    ci = out["ci95"].get(name)
    return f"[{ci[0]:.4g}, {ci[1]:.4g}]" if ci else "—"


def lake_table(logs: dict[str, Path]) -> None:
    print("| model | A (deg) | calm K | calm T | lake K [95 %] | lake T [95 %] | lake verdict | "
          "ΔK | ΔT | CI covers calm |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for model in ("nomoto1", "norrbin"):
        for amplitude in (10, 15, 20):
            calm, _ = identify(str(logs[f"calm-0.8-{amplitude}"]), "--model", model,
                               *window(logs[f"calm-0.8-{amplitude}"]))
            lake, _ = identify(str(logs[f"lake-0.8-{amplitude}"]), "--model", model,
                               *window(logs[f"lake-0.8-{amplitude}"]))
            if lake["parameters"] is None or calm["parameters"] is None:
                print(f"| {model} | {amplitude} | | | | | {lake['verdict']['status']} | | | |")
                continue
            ck, ct, lk, lt = calm["K"], calm["T"], lake["K"], lake["T"]
            covers = all(lake["ci95"][n][0] <= calm[n] <= lake["ci95"][n][1] for n in ("K", "T"))
            print(f"| {model} | {amplitude} | {ck:.4g} | {ct:.4g} | {lk:.4g} {interval(lake, 'K')} | "
                  f"{lt:.4g} {interval(lake, 'T')} | {lake['verdict']['status']} | "
                  f"{100 * (lk / ck - 1):+.1f} % | {100 * (lt / ct - 1):+.1f} % | "
                  f"{'yes' if covers else 'no'} |")


def pooled_row(logs: dict[str, Path]) -> None:
    """Norrbin on the three amplitudes pooled, calm against lake."""
    args = ["--model", "norrbin", "--window", f"{EXECUTE_S:g}", "630"]
    calm, _ = identify(*(str(logs[f"calm-0.8-{a}"]) for a in (10, 15, 20)), *args)
    lake, _ = identify(*(str(logs[f"lake-0.8-{a}"]) for a in (10, 15, 20)), *args)
    ck, ct, lk, lt = calm["K"], calm["T"], lake["K"], lake["T"]
    covers = all(lake["ci95"][n][0] <= calm[n] <= lake["ci95"][n][1] for n in ("K", "T", "n3"))
    print(f"| norrbin, pooled | 10+15+20 | {ck:.4g} | {ct:.4g} (n3 {calm['n3']:.3g}) | "
          f"{lk:.4g} {interval(lake, 'K')} | {lt:.4g} {interval(lake, 'T')} (n3 {lake['n3']:.3g} "
          f"{interval(lake, 'n3')}) | {lake['verdict']['status']} | {100 * (lk / ck - 1):+.1f} % | "
          f"{100 * (lt / ct - 1):+.1f} % | {'yes' if covers else 'no'} |")


def json_fit(out: dict, path: Path) -> float:
    """The free-run fit from the JSON numbers alone: the non-dimensional model at the record's speed,
    δ0, from the record's first heading and its rate averaged over the first 2 s."""
    trial = trials_from_record(read_record(path), [(EXECUTE_S, float(read_record(path).t_s[-1]))])[0]
    nd = out["nondimensional"]
    params = structures.from_nondimensional(out["model"], nd, trial.speed_m_s, nd["length_m"])
    params["delta0_deg"] = out["parameters"]["delta0_deg"]
    first = trial.t_s <= trial.t_s[0] + 2.0
    psi, _ = structures.simulate(out["model"], params, trial.t_s, trial.delta_deg, float(trial.psi_deg[0]),
                                 float(np.mean(trial.r_deg_s[first])))
    return fit_percent(trial.psi_deg, psi)


def transfer_table(logs: dict[str, Path]) -> None:
    train = [str(logs["calm-0.8-10"]), str(logs["calm-0.8-20"])]
    targets = ["calm-0.8-15", "calm-0.5-10", "calm-0.5-20", "calm-1.0-15"]
    print("| model (fitted on calm 0.8 m/s 10 + 20 deg) | " + " | ".join(targets) + " |")
    print("|---|" + "---|" * len(targets))
    for model in ("nomoto1", "norrbin"):
        out, _ = identify(*train, "--model", model, "--window", f"{EXECUTE_S:g}", "630")
        fits = [json_fit(out, logs[name]) for name in targets]
        nd = out["nondimensional"]
        print(f"| {model} ({out['verdict']['status']}; K' {nd['K_prime']:.3f}, T' {nd['T_prime']:.3f}) | "
              + " | ".join(f"{f:.1f} %" for f in fits) + " |")


def mission_table(folder: Path) -> None:
    calm = load_mission(bundled_mission_path("silm-3leg"))
    lake = load_mission(bundled_mission_path("silm-lake"))
    runs = {"silm-3leg (calm LQG), 900 s": (calm, 900.0), "silm-lake (LQG), 900 s": (lake, 900.0),
            "straight line (silm-3leg), 120 s": (calm, 120.0)}
    print("| log | model | K [95 %] | T [95 %] | lag-1 | Ljung-Box p | verdict | time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for name, (mission, duration) in runs.items():
        path = folder / f"{name.split()[0]}-{duration:g}.mcap"
        if not path.exists():
            run_lockstep(mission, path, duration_s=duration)
        for model in ("nomoto1", "auto"):
            out, wall = identify(str(path), "--model", model)
            res = out["residuals"]
            k = f"{out['K']:.4g} {interval(out, 'K')}" if out.get("K") is not None else "—"
            t = f"{out['T']:.4g} {interval(out, 'T')}" if out.get("T") is not None else "—"
            lag1 = res.get("lag1_autocorrelation")
            p = res.get("whiteness_p")
            label = out["model"] if model == "nomoto1" else "auto: " + out["model"]
            print(f"| {name} | {label} | {k} | {t} | {'—' if lag1 is None else f'{lag1:.2f}'} | "
                  f"{'—' if p is None else f'{p:.2g}'} | {out['verdict']['status']}: "
                  f"{out['verdict']['reason'][:90]} | {wall:.2f} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dir", help="where the trial logs are (sailed if missing; default a temp dir)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.dir or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        logs = sail(folder)
        print("### Lake against calm (0.8 m/s)\n")
        lake_table(logs)
        pooled_row(logs)
        print("\n### Across amplitudes and speeds (free-run heading fit)\n")
        transfer_table(logs)
        print("\n### Mission logs and a straight line\n")
        mission_table(folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
