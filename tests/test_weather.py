"""The lake's weather (sim/weather.py): statistics of each process, seeding, the plant's use of it,
the bundled lake mission, and that missions without weather sail exactly as before."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil.config.mission import bundled_mission_path, load_mission
from hil.config.strict_toml import ConfigError
from sim.environment import Environment
from sim.plant import BlueLadyPlant, PlantState
from sim.weather import Weather, fetch_limited_sea

LAKE = Environment(wind_speed_m_s=3.5, wind_from_deg=270.0, gust_sigma_m_s=0.7, gust_time_constant_s=15.0,
                   wind_direction_sigma_deg=10.0, current_speed_m_s=0.05, current_to_deg=90.0,
                   current_sigma_m_s=0.02, current_time_constant_s=100.0, wave_sway_sigma_n=40.0,
                   wave_yaw_sigma_nm=200.0, wave_peak_period_s=1.25, drift_sway_sigma_n=5.0,
                   drift_yaw_sigma_nm=300.0, drift_time_constant_s=5.0)


def samples(environment: Environment, seed: int, steps: int, h: float = 0.05) -> np.ndarray:
    weather = Weather(environment, np.random.default_rng(seed))
    rows = []
    for _ in range(steps):
        s = weather.advance(h)
        rows.append((s.wind_speed_m_s, s.wind_from_deg, s.current_north_m_s, s.current_east_m_s,
                     s.wave_sway_n, s.wave_yaw_nm))
    return np.array(rows)


def test_each_process_has_its_set_mean_and_standard_deviation():
    # 40 000 s of weather: many correlation times of every process
    env = dataclasses.replace(LAKE, drift_sway_sigma_n=0.0, drift_yaw_sigma_nm=0.0)
    x = samples(env, 7, 200_000, h=0.2)
    assert x[:, 0].mean() == pytest.approx(3.5, abs=0.05) and x[:, 0].std() == pytest.approx(0.7, rel=0.1)
    assert x[:, 1].mean() == pytest.approx(270.0, abs=1.5) and x[:, 1].std() == pytest.approx(10.0, rel=0.15)
    assert x[:, 2].mean() == pytest.approx(0.0, abs=0.004) and x[:, 2].std() == pytest.approx(0.02, rel=0.15)
    assert x[:, 3].mean() == pytest.approx(0.05, abs=0.004) and x[:, 3].std() == pytest.approx(0.02, rel=0.15)
    assert x[:, 4].std() == pytest.approx(40.0, rel=0.05) and x[:, 5].std() == pytest.approx(200.0, rel=0.05)


def test_wave_force_peaks_at_the_peak_period_and_does_not_depend_on_the_step():
    env = dataclasses.replace(LAKE, drift_sway_sigma_n=0.0, drift_yaw_sigma_nm=0.0)
    for h in (0.02, 0.05):
        y = samples(env, 3, int(2000 / h), h=h)[:, 5]
        assert y.std() == pytest.approx(200.0, rel=0.06)
        spectrum = np.abs(np.fft.rfft(y)) ** 2
        freqs_hz = np.fft.rfftfreq(y.size, h)
        smooth = np.convolve(spectrum, np.ones(401) / 401, mode="same")
        assert freqs_hz[np.argmax(smooth)] == pytest.approx(1.0 / 1.25, rel=0.1)


def test_gauss_markov_correlation_time():
    env = Environment(drift_yaw_sigma_nm=100.0, drift_time_constant_s=20.0)
    y = samples(env, 5, 200_000, h=0.1)[:, 5]
    lag = 200  # 20 s
    rho = np.corrcoef(y[:-lag], y[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.05)


def test_same_seed_same_weather_other_seed_other_weather():
    a, b, c = samples(LAKE, 11, 500), samples(LAKE, 11, 500), samples(LAKE, 12, 500)
    assert np.array_equal(a, b) and not np.allclose(a, c)


def test_constant_environment_has_no_weather_and_plant_is_unchanged():
    assert not Environment(wind_speed_m_s=4.0, current_speed_m_s=0.1).has_weather
    assert LAKE.has_weather
    steady = Environment(wind_speed_m_s=4.0, wind_from_deg=270.0, current_speed_m_s=0.1, current_to_deg=45.0)
    plants = [BlueLadyPlant(environment=steady, step_s=0.05, initial=PlantState(u_m_s=0.8, propeller=318.4),
                            weather_rng=rng) for rng in (None, np.random.default_rng(1))]
    for plant in plants:
        plant.set_command(5.0, 318.4)
        plant.advance(60.0)
        assert plant.weather is None
    assert plants[0].state == plants[1].state


def test_weather_moves_the_boat_and_is_seeded():
    def sail(seed):
        plant = BlueLadyPlant(environment=LAKE, step_s=0.05, initial=PlantState(u_m_s=0.8, propeller=318.4),
                              weather_rng=np.random.default_rng(seed))
        plant.set_command(0.0, 318.4)
        plant.advance(120.0)
        return plant.state
    calm = BlueLadyPlant(step_s=0.05, initial=PlantState(u_m_s=0.8, propeller=318.4))
    calm.set_command(0.0, 318.4)
    calm.advance(120.0)
    first, again, other = sail(1), sail(1), sail(2)
    assert first == again and first != other
    assert abs(first.east_m - calm.state.east_m) > 1.0      # current and wind to the east
    assert abs(math.degrees(first.psi_rad)) > 0.05           # the yaw moments turn her


def test_fetch_limited_sea_of_lake_silm():
    height_m, period_s = fetch_limited_sea(4.0, 2000.0)
    assert height_m == pytest.approx(0.09, abs=0.01) and period_s == pytest.approx(1.25, abs=0.05)


def test_lake_mission_loads_by_name_and_bad_weather_is_one_line(tmp_path):
    mission = load_mission("silm-lake")
    assert mission.name == "silm-lake" and mission.sim.environment.has_weather
    assert mission.route == load_mission().route
    assert not load_mission().sim.environment.has_weather
    text = bundled_mission_path("silm-lake").read_text().replace("gust_sigma_m_s = ", "gust_sigma_m_s = -")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match="gust_sigma_m_s"):
        load_mission(bad)


@pytest.mark.parametrize("peak_period_s", [0.1, 1.25, 30.0])
@pytest.mark.parametrize("damping", [1e-300, 0.1, 10.0])
@pytest.mark.parametrize("step_s", [1e-4, 0.05, 0.1])
def test_the_wave_filter_keeps_its_variance_across_its_ranges(peak_period_s, damping, step_s):
    """Every peak period and damping ratio a mission may give, at every plant step: the discrete
    filter holds the stationary covariance P = diag(1/ω_0², 1) (Φ P Φᵀ + Q_d = P) with finite
    numbers. (Van Loan's method, used before, overflowed at a 0.1 s period, damping 10 and a 0.1 s
    step; a period of 5e-324 s, then inside the range, made the boat's position NaN.)"""
    from sim.weather import _WaveResponse

    wave = _WaveResponse(1.0, peak_period_s, damping, np.zeros(2))
    phi, factor = wave._discrete(step_s)
    assert np.all(np.isfinite(phi)) and np.all(np.isfinite(factor))
    stationary = np.diag([1.0 / wave.omega ** 2, 1.0])
    assert phi @ stationary @ phi.T + factor @ factor.T == pytest.approx(stationary,
                                                                         abs=1e-12 * stationary.max())


@pytest.mark.parametrize("period", ["5e-324", "0.05", "31.0"])
def test_a_wave_period_outside_its_range_is_refused(tmp_path, period):
    text = bundled_mission_path("silm-lake").read_text().replace(
        "wave_peak_period_s = 3.0", f"wave_peak_period_s = {period}")
    assert f"wave_peak_period_s = {period}" in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match="wave_peak_period_s"):
        load_mission(bad)
