"""Wind and current on Lake Silm, the lake's weather settings, and the wind force on the Blue Lady's topsides.

Usage::

    env = Environment(wind_speed_m_s=4.0, wind_from_deg=270.0)
    x_n, y_n, n_nm = env.wind_forces(psi_rad, u_m_s, v_m_s)

Directions follow their trades: wind is given by where it blows FROM (meteorological, degrees
clockwise from north), current by where it flows TO (oceanographic). The mean wind and current are
uniform in space (the current is irrotational, so ``sim.blue_lady`` can apply it through ν_r = ν − ν_c).

The lake's weather (gusts, wind direction, a slowly varying current, first-order wave forces and a slow
wave drift) is on top of the means: its settings are the fields after ``air_density_kg_m3``, all zero
(off) by default, and ``sim.weather.Weather`` turns them into seeded random processes (see there for
the models and their sources). With every sigma zero the environment is constant, as before.

Wind load (Fossen 2021, §10.1; Isherwood 1972 for the shape of the coefficients)::

    u_rw = u − u_w,  v_rw = v − v_w             wind velocity [u_w, v_w] in body axes
    V_rw² = u_rw² + v_rw²,  γ_rw = −atan2(v_rw, u_rw)   angle of attack, 0 = wind on the bow
    X = ½ ρ_a V_rw² C_X(γ) A_F,   C_X = −0.6 cos γ
    Y = ½ ρ_a V_rw² C_Y(γ) A_L,   C_Y =  0.8 sin γ
    N = ½ ρ_a V_rw² C_N(γ) A_L L, C_N =  0.1 sin 2γ

so a head wind pushes the boat astern and a wind from port (γ = +90°) pushes it to starboard.
The coefficients are the middle of Fossen's ranges for merchant ships (c_x 0.50–0.90, c_y 0.70–0.95,
c_n 0.05–0.20).

Windage areas (the paper gives none): the model represents a ≈ 330 m tanker at full load. Freeboard
≈ 0.30 m over the 13.78 m hull gives 4.1 m² of side, the aft deckhouse where the trainees sit ≈ 1.5 m
long × 1.0 m high adds 1.5 m²: A_L = 5.5 m². Ahead, 2.38 m beam × 0.30 m plus the 1.6 m wide × 1.0 m
deckhouse: A_F = 2.0 m² (A_F/A_L = 0.36, in the range of tankers with an aft house; the Mariner's is
0.27). A 4 m/s beam wind then gives 43 N, which the sway damping balances at ≈ 0.08 m/s of drift.

Still air gives no load: Table 2's damping, identified on the lake, already holds the boat's own air
drag, and keeping it out keeps the speed map exact. In wind the own-motion part is counted twice, which
is 0.2 N at 0.5 m/s against 48.5 N of surge damping (< 0.5 %).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

from hil.base.ranges import Range

AIR_DENSITY_KG_M3 = 1.225  # ISA sea level, 15 °C


def wind_velocity_ned(speed_m_s: float, from_deg: float) -> tuple[float, float]:
    """Velocity (north, east m/s) of a wind of speed_m_s blowing FROM from_deg."""
    direction = math.radians(from_deg)
    return -speed_m_s * math.cos(direction), -speed_m_s * math.sin(direction)


@dataclass(frozen=True, slots=True)
class Environment:
    """Mean wind (FROM, deg, m/s) and current (TO, deg, m/s); windage of the hull; the lake's weather.

    frontal_area_m2 A_F, lateral_area_m2 A_L, windage_length_m L (m), wind coefficients c_x, c_y, c_n.
    Weather (``sim.weather``; every sigma 0 = off): gusts gust_sigma_m_s (m/s) with correlation time
    gust_time_constant_s; wind direction wandering wind_direction_sigma_deg, ..._time_constant_s;
    current per north/east component current_sigma_m_s, current_time_constant_s; first-order wave
    sway force wave_sway_sigma_n (N) and yaw moment wave_yaw_sigma_nm (N·m) at the peak period
    wave_peak_period_s (s) with the filter's damping ratio wave_damping_ratio; slow wave drift
    drift_sway_sigma_n (N), drift_yaw_sigma_nm (N·m), drift_time_constant_s (s); a steady yaw moment
    on the hull yaw_moment_bias_nm (N·m, + turns the bow to starboard).
    """
    wind_speed_m_s: Annotated[float, Range(0.0, 30.0, "storm force; the model is not sailed in more")] = 0.0
    wind_from_deg: Annotated[float, Range(-360.0, 360.0, "a direction")] = 0.0
    current_speed_m_s: Annotated[float, Range(0.0, 2.0,
                                              "above the model's own top speed it cannot make way")] = 0.0
    current_to_deg: Annotated[float, Range(-360.0, 360.0, "a direction")] = 0.0
    frontal_area_m2: Annotated[float, Range(0.0, 50.0,
                                            "the model's 2 m² frontal windage, within 25 times")] = 2.0
    lateral_area_m2: Annotated[float, Range(0.0, 100.0,
                                            "the model's 5.5 m² lateral windage, within 20 times")] = 5.5
    windage_length_m: Annotated[float, Range(0.0, 50.0, "the model is 13.78 m long",
                                             exclusive_minimum=True)] = 13.78
    c_x: Annotated[float, Range(-5.0, 5.0, "wind force coefficients are of order 1")] = 0.6
    c_y: Annotated[float, Range(-5.0, 5.0, "wind force coefficients are of order 1")] = 0.8
    c_n: Annotated[float, Range(-5.0, 5.0, "wind moment coefficients are of order 0.1")] = 0.1
    air_density_kg_m3: Annotated[float, Range(0.5, 2.0, "air from hot summer to cold winter",
                                              exclusive_minimum=False)] = AIR_DENSITY_KG_M3
    gust_sigma_m_s: Annotated[float, Range(0.0, 50.0, "a standard deviation of a speed")] = 0.0
    gust_time_constant_s: Annotated[float, Range(0.0, 86400.0, "a time constant",
                                                 exclusive_minimum=True)] = 15.0
    wind_direction_sigma_deg: Annotated[float, Range(0.0, 180.0, "a standard deviation of a direction")] = 0.0
    wind_direction_time_constant_s: Annotated[float, Range(0.0, 86400.0, "a time constant",
                                                           exclusive_minimum=True)] = 60.0
    current_sigma_m_s: Annotated[float, Range(0.0, 50.0, "a standard deviation of a speed")] = 0.0
    current_time_constant_s: Annotated[float, Range(0.0, 86400.0, "a time constant",
                                                    exclusive_minimum=True)] = 300.0
    wave_sway_sigma_n: Annotated[float, Range(0.0, 1e6, "a standard deviation of a force or moment")] = 0.0
    wave_yaw_sigma_nm: Annotated[float, Range(0.0, 1e6, "a standard deviation of a force or moment")] = 0.0
    wave_peak_period_s: Annotated[float, Range(0.1, 30.0, "a wave's peak period: from capillary-gravity "
                                                          "ripples, 0.1 s, to ocean swell")] = 1.25
    wave_damping_ratio: Annotated[float, Range(0.0, 10.0, "a damping ratio", exclusive_minimum=True)] = 0.1
    drift_sway_sigma_n: Annotated[float, Range(0.0, 1e6, "a standard deviation of a force or moment")] = 0.0
    drift_yaw_sigma_nm: Annotated[float, Range(0.0, 1e6, "a standard deviation of a force or moment")] = 0.0
    drift_time_constant_s: Annotated[float, Range(0.0, 86400.0, "a time constant",
                                                  exclusive_minimum=True)] = 60.0
    yaw_moment_bias_nm: float = 0.0

    def __post_init__(self) -> None:
        for name in ("wind_speed_m_s", "current_speed_m_s", "gust_sigma_m_s", "wind_direction_sigma_deg",
                     "current_sigma_m_s", "wave_sway_sigma_n", "wave_yaw_sigma_nm", "drift_sway_sigma_n",
                     "drift_yaw_sigma_nm"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("gust_time_constant_s", "wind_direction_time_constant_s", "current_time_constant_s",
                     "wave_peak_period_s", "wave_damping_ratio", "drift_time_constant_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")

    @property
    def has_weather(self) -> bool:
        """True when any random process is on (a sigma > 0): the plant then needs a
        ``sim.weather.Weather``."""
        return any(value > 0.0 for value in (
            self.gust_sigma_m_s, self.wind_direction_sigma_deg, self.current_sigma_m_s,
            self.wave_sway_sigma_n, self.wave_yaw_sigma_nm, self.drift_sway_sigma_n,
            self.drift_yaw_sigma_nm)) \
            or self.yaw_moment_bias_nm != 0.0

    def current_ned_m_s(self) -> tuple[float, float]:
        """Current velocity (north m/s, east m/s)."""
        direction = math.radians(self.current_to_deg)
        return self.current_speed_m_s * math.cos(direction), self.current_speed_m_s * math.sin(direction)

    def wind_ned_m_s(self) -> tuple[float, float]:
        """Wind velocity (north m/s, east m/s): the air moves towards wind_from_deg + 180°."""
        return wind_velocity_ned(self.wind_speed_m_s, self.wind_from_deg)

    def wind_forces(self, psi_rad: float, u_m_s: float, v_m_s: float) -> tuple[float, float, float]:
        """Wind load τ_wind = [X N, Y N, N N·m] on a hull at heading ψ (rad) with ground velocities u, v."""
        if self.wind_speed_m_s == 0.0:
            return 0.0, 0.0, 0.0  # still air: the boat's own air drag is inside Table 2's damping
        wind_north, wind_east = self.wind_ned_m_s()
        return self.wind_forces_from(wind_north, wind_east, psi_rad, u_m_s, v_m_s)

    def wind_forces_from(self, wind_north: float, wind_east: float, psi_rad: float, u_m_s: float,
                         v_m_s: float) -> tuple[float, float, float]:
        """Wind load of a wind velocity (north, east m/s; where the air moves TO) on this hull."""
        c, s = math.cos(psi_rad), math.sin(psi_rad)
        u_rw = u_m_s - (c * wind_north + s * wind_east)
        v_rw = v_m_s - (-s * wind_north + c * wind_east)
        dynamic_pressure = 0.5 * self.air_density_kg_m3 * (u_rw * u_rw + v_rw * v_rw)
        gamma = -math.atan2(v_rw, u_rw)
        return (-self.c_x * math.cos(gamma) * dynamic_pressure * self.frontal_area_m2,
                self.c_y * math.sin(gamma) * dynamic_pressure * self.lateral_area_m2,
                self.c_n * math.sin(2.0 * gamma) * dynamic_pressure * self.lateral_area_m2
                * self.windage_length_m)
