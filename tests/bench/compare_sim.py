"""Benchmark helper (not a test): do two source trees' simulators give the same bits?

    .venv/bin/python tests/bench/compare_sim.py OLD_TREE NEW_TREE

For changes to sim/ made for speed that must not change a bit (OLD_TREE e.g. /work/baseline). Each
tree's own code (a fresh interpreter per tree) runs the plant (still water, a current, wind, the
random weather; step sizes and advance durations the lockstep loop does not use) and the DGPS and
gyro simulators (rates, latencies, outages, talkers, epochs with microseconds, across midnight and a
year's end, naive and non-UTC epochs, frames in four hemispheres and at the antimeridian) and
digests every truth (fields as hex floats) and every sentence with its emission time. Faster than
compare_trees.py (seconds, not minutes) and wider, but not the run: run both. Exit status 0 when
every case is identical.
"""
from __future__ import annotations

import json
import subprocess
import sys

CASES = r"""
import dataclasses, hashlib, json, math, sys
from datetime import UTC, datetime, timedelta, timezone
sys.path[:0] = [sys.argv[1]]
import numpy as np
from hil.base.frames import LocalFrame
from sim.environment import Environment
from sim.plant import BlueLadyPlant, PlantState
from sim.sensors import DgpsConfig, DgpsSim, GyroConfig, GyroSim
from sim.truth import Truth

def truth_hex(truth):
    return ",".join(float(value).hex() for value in dataclasses.astuple(truth))

def plant_case(environment, step_s, durations, initial):
    plant = BlueLadyPlant(environment=environment, step_s=step_s, initial=initial,
                          weather_rng=np.random.default_rng([7, 3]))
    digest = hashlib.sha256()
    for k, duration_s in enumerate(durations):
        if k % 7 == 0:
            plant.set_command(30.0 * math.sin(k / 40.0) + (40.0 if k % 300 < 20 else 0.0),
                              250.0 + 400.0 * math.sin(k / 170.0) - (500.0 if k % 500 < 30 else 0.0))
        plant.advance(duration_s)
        digest.update(truth_hex(plant.truth()).encode())
        digest.update(repr(plant.t_s.hex()).encode())
        state = plant.state
        digest.update(",".join(float(x).hex() for x in dataclasses.astuple(state)).encode())
    return digest.hexdigest()

def truth_at(t_s, turn_deg_s, speed_m_s):
    psi_deg = (350.0 + turn_deg_s * t_s + 180.0) % 360.0 - 180.0
    course = psi_deg + 3.0 * math.sin(t_s / 7.0)
    return Truth(t_s, 20.0 + 0.8 * t_s * math.cos(t_s / 50.0), -15.0 + 0.5 * t_s, psi_deg, speed_m_s,
                 0.01, turn_deg_s, speed_m_s, course, -5.0, 318.4)

def sensor_case(make, steps, turn_deg_s=0.5, speed_m_s=0.8):
    sensor = make()
    digest = hashlib.sha256()
    t_s = 0.0
    for k, step_s in enumerate(steps):
        truth = truth_at(t_s, turn_deg_s, speed_m_s)
        for t_emit, sentence in sensor.poll(truth):
            digest.update(f"{k} {t_emit.hex()} ".encode() + sentence)
        t_s = round(t_s + step_s, 12)
    return digest.hexdigest()

out = {}
initial = PlantState(u_m_s=0.8, psi_rad=0.3, propeller=318.4)
weather = Environment(wind_speed_m_s=4.0, wind_from_deg=30.0, current_speed_m_s=0.05,
                      current_to_deg=200.0, gust_sigma_m_s=1.0, wave_yaw_sigma_nm=20.0,
                      wave_sway_sigma_n=10.0, yaw_moment_bias_nm=3.0)
environments = {"still": Environment(), "current": Environment(current_speed_m_s=0.1, current_to_deg=75.0),
                "wind": Environment(wind_speed_m_s=6.0, wind_from_deg=250.0), "weather": weather}
irregular = [0.05, 0.05, 0.0, 0.013, 0.137, 0.05000000001, 0.04999999999, 1.0, 0.1] * 300
for name, environment in environments.items():
    out[f"plant {name} 0.05"] = plant_case(environment, 0.05, [0.05] * 4000, initial)
    out[f"plant {name} 0.02 irregular"] = plant_case(environment, 0.02, irregular, initial)
out["plant still from rest"] = plant_case(Environment(), 0.05, [0.05] * 2000, PlantState())
out["plant still astern"] = plant_case(Environment(), 0.05, [0.05] * 2000,
                                       PlantState(u_m_s=-0.3, v_m_s=0.1, r_rad_s=-0.01, psi_rad=-3.0,
                                                  rudder_deg=-20.0, propeller=-100.0))

lake = LocalFrame(53.6, 19.6)
frames = {"lake": lake, "south-west": LocalFrame(-33.9, -70.6),
          "antimeridian": LocalFrame(10.0, 179.99995), "degree edge": LocalFrame(53.99999999, -0.00000001)}
epochs = {"whole": datetime(2016, 6, 1, 10, 0, 0, tzinfo=UTC),
          "midnight": datetime(2016, 12, 31, 23, 59, 41, 996_500, tzinfo=UTC),
          "naive": datetime(2020, 2, 28, 23, 59, 0, 123_457),
          "plus two": datetime(2016, 6, 1, 1, 30, 0, 5_000, tzinfo=timezone(timedelta(hours=2)))}
steps = {"0.05": [0.05] * 1200, "0.03": [0.03] * 2000, "irregular": [0.05, 0.013, 0.2, 0.0, 0.0371] * 250}
dgps_configs = {
    "default": DgpsConfig(),
    "fast": DgpsConfig(rate_hz=10.0, latency_s=0.33, quality=4, talker="GN", num_satellites=12,
                       hdop=1.25, altitude_m=-12.3, geoid_separation_m=-30.5, diff_age_s=12.5,
                       diff_station_id=1023, range_rms_m=2.345, sigma_altitude_m=0.0),
    "odd": DgpsConfig(rate_hz=0.7, latency_s=0.0, quality=6, sigma_m=30.0, sigma_velocity_m_s=2.0,
                      outages=((5.0, 8.0), (20.0, 20.3))),
    "quality": DgpsConfig(rate_hz=20.0, quality=3, sigma_m=0.0, sigma_velocity_m_s=0.0),
}
for config_name, config in dgps_configs.items():
    for frame_name, frame in frames.items():
        for epoch_name, epoch in epochs.items():
            for steps_name, step_list in steps.items():
                make = lambda: DgpsSim(config, frame, np.random.default_rng(5), epoch)
                name = f"dgps {config_name} {frame_name} {epoch_name} {steps_name}"
                out[name] = sensor_case(make, step_list)
    out[f"dgps {config_name} standing"] = sensor_case(
        lambda: DgpsSim(config, lake, np.random.default_rng(5), epochs["whole"]), steps["0.05"], 0.0, 0.0)
gyro_configs = {
    "default": GyroConfig(),
    "every": GyroConfig(rate_hz=50.0, hdt_every=1, rot_rate_hz=25.0, latency_s=0.0, talker="HC"),
    "none": GyroConfig(rate_hz=7.3, hdt_every=0, rot_rate_hz=3.1, latency_s=0.333, sigma_deg=10.0,
                       rot_sigma_deg_s=5.0, outages=((3.0, 4.5), (30.0, 30.05))),
    "three": GyroConfig(rate_hz=1.0, hdt_every=3, rot_rate_hz=1.0, sigma_deg=0.0, rot_sigma_deg_s=0.0),
}
for config_name, config in gyro_configs.items():
    for steps_name, step_list in steps.items():
        for turn_deg_s in (0.5, -3.7, 40.0):
            make = lambda: GyroSim(config, np.random.default_rng(9), epochs["whole"])
            out[f"gyro {config_name} {steps_name} {turn_deg_s}"] = sensor_case(make, step_list, turn_deg_s)
print(json.dumps(out))
"""
"""Every case with the tree's own code: its digest by name."""


def digests(tree: str) -> dict[str, str]:
    done = subprocess.run([sys.executable, "-c", CASES, tree], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{tree}: failed: {done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.splitlines()[-1])


def main() -> int:
    old, new = digests(sys.argv[1]), digests(sys.argv[2])
    differing = [name for name in old if old[name] != new.get(name)]
    for name in differing:
        print(f"differs: {name}")
    print(f"{len(old)} cases, {len(old) - len(differing)} identical, {len(differing)} differ")
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
