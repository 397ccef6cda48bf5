"""The paper's Table 7 indices from the simulator, both controllers, calm and with a 4 m/s wind.

    .venv/bin/python tests/bench/table7.py

Bundled mission (silm-3leg, 0.8 m/s); wind 4 m/s from the west (270°, abeam on the first leg),
no current. Indices from the gateway's estimates (as on the lake), over the whole route.
"""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

from hil.config.mission import load_mission
from hil.report.run_report import load_run, summarize
from hil.run.lockstep import run_lockstep

PAPER_TABLE7 = {  # Tomera 2016, Table 7: lake, 0.8 m/s, wind <= 4 m/s
    "lqg": (0.0929, 0.3853, 13.3536, 3.7842, 11.4962),
    "pdpi": (0.0887, 0.3859, 14.0526, 3.9659, 10.4993),
}
KEYS = ("v_E", "r_E", "psi_E", "e_yE", "delta_E", "rudder_travel_deg_min", "heading_overshoot_deg",
        "cross_track_settled_m")


def main() -> None:
    print("| run | legs | v_E m/s | r_E deg/s | psi_E deg | e_yE m | delta_E deg | rudder travel deg/min "
          "| heading overshoot deg | settled e_y m |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for controller in ("lqg", "pdpi"):
            print(f"| paper, lake, {controller.upper()} | 3/3 | "
                  + " | ".join(f"{v:.4f}" for v in PAPER_TABLE7[controller]) + " |")
            for wind_m_s in (0.0, 4.0):
                mission = load_mission().with_controller(controller)
                environment = dataclasses.replace(mission.sim.environment, wind_speed_m_s=wind_m_s,
                                                  wind_from_deg=270.0)
                mission = dataclasses.replace(mission, sim=dataclasses.replace(
                    mission.sim, environment=environment))
                log = run_lockstep(mission, Path(tmp, f"{controller}-{wind_m_s}.mcap")).log_path
                summary = summarize(load_run(log))
                label = f"sim, {'calm' if wind_m_s == 0 else f'wind {wind_m_s:.0f} m/s from W'}, " \
                        f"{controller.upper()}"
                print(f"| {label} | {summary['legs_completed']}/{summary['legs_total']} | "
                      + " | ".join("-" if summary['indices'][k] is None else f"{summary['indices'][k]:.4f}"
                                   for k in KEYS) + " |")


if __name__ == "__main__":
    main()
