"""The simulated Blue Lady: hull, actuators and environment integrated at the plant's own rate.

Usage::

    plant = BlueLadyPlant(initial=PlantState(u_m_s=0.5, propeller=230.8))
    plant.set_command(rudder_cmd_deg=10.0, propeller_cmd=230.8)
    plant.advance(0.1)              # any duration; the plant steps at step_s internally
    truth = plant.truth()

Integration: fixed-step classical Runge–Kutta (RK4) at ``step_s`` (default 0.02 s, 50 Hz) on the
hull state [x_north, y_east, ψ, u, v, r] of ``sim.blue_lady``, independent of the rate at which the
caller commands and advances. A duration that is not a multiple of step_s ends with one shorter step,
and the clock is set to t_start + duration, so time is exact whatever the caller's rate.

Actuators are not RK4 states: over a step the commands are constant (zero-order hold since the
last ``set_command``) and both actuators then have closed-form trajectories, which the RK4 stages
sample exactly at τ = 0, h/2, h:

    rudder     δ(τ) = δ0 + clip(δ_c − δ0, −ρ τ, ρ τ),   δ_c = clip(command, ±δ_max), ρ the rate limit
    propeller  n(τ) = n_c + (n0 − n_c) e^{−τ/T_n},       n_c = clip(command, n_min, n_max)

The rudder's kink when it reaches δ_c inside a step costs RK4 its fourth order on that one step only
(the force stays continuous); the comparison with an adaptive solver in the tests bounds the effect.

Forces: τ = τ_propulsion(δ, n, u_r) + τ_wind(ψ, u, v) + τ_waves with u_r the surge speed through the
water (``sim.actuators``, ``sim.environment``). Per-step cost is kept to plain-float arithmetic (no numpy).

Weather: when the environment has random processes on (``Environment.has_weather``), a
``sim.weather.Weather`` drawn from ``weather_rng`` gives the wind (speed, direction), the current and the
wave sway force and yaw moment, each held constant over one RK4 step (the processes change over
seconds; the step is 0.02–0.05 s) and advanced after it. Without weather nothing of this runs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hil.base.frames import wrap_deg
from sim.actuators import ActuatorConfig, steady_state_propeller
from sim.blue_lady import BLUE_LADY, HullParameters, hull_terms, relative_accelerations
from sim.environment import Environment, wind_velocity_ned
from sim.plant_rhs import constant_derivative
from sim.truth import Truth
from sim.weather import Weather


@dataclass(frozen=True, slots=True)
class PlantState:
    """Plant state: position north/east (m), heading ψ (rad, clockwise from north), body velocities
    over ground u, v (m/s), yaw rate r (rad/s), rudder angle (deg, + turns the bow to port) and
    propeller speed (the paper's propeller units)."""
    north_m: float = 0.0
    east_m: float = 0.0
    psi_rad: float = 0.0
    u_m_s: float = 0.0
    v_m_s: float = 0.0
    r_rad_s: float = 0.0
    rudder_deg: float = 0.0
    propeller: float = 0.0


class BlueLadyPlant:
    """Blue Lady in the water: ``set_command`` then ``advance``; read ``state``, ``truth()`` or
    ``t_s``, the simulated time (s), which only ``advance`` moves (a plain attribute, not a
    property: the lockstep loop reads it three times a plant step)."""

    def __init__(self, hull: HullParameters = BLUE_LADY, actuators: ActuatorConfig = ActuatorConfig(),
                 environment: Environment = Environment(), step_s: float = 0.02,
                 initial: PlantState = PlantState(), t_s: float = 0.0,
                 weather_rng: np.random.Generator | None = None) -> None:
        if not step_s > 0.0:
            raise ValueError(f"step_s must be positive, got {step_s}")
        self.hull = hull
        self.actuators = actuators
        self.environment = environment
        self.step_s = step_s
        self._terms = hull_terms(hull)
        self._current_north, self._current_east = environment.current_ned_m_s()
        self._has_wind = environment.wind_speed_m_s != 0.0
        self._weather: Weather | None = None
        self._wind_north = self._wind_east = 0.0
        self._wave_sway_n = self._wave_yaw_nm = 0.0
        if environment.has_weather:
            self._weather = Weather(environment, weather_rng if weather_rng is not None
                                    else np.random.default_rng(0))
            self._hold_weather()
        self.t_s = float(t_s)
        self._north, self._east, self._psi = initial.north_m, initial.east_m, initial.psi_rad
        self._u, self._v, self._r = initial.u_m_s, initial.v_m_s, initial.r_rad_s
        self._rudder = math.radians(initial.rudder_deg)
        self._propeller = initial.propeller
        self._rudder_target = self._rudder
        self._propeller_target = initial.propeller
        self.set_command(initial.rudder_deg, initial.propeller)
        self._full_step_decays = self._propeller_decays(step_s)
        self._rudder_rate_rad_s = math.radians(actuators.rudder_rate_deg_s)
        # without wind or random weather the right-hand side runs on bound constants (same floats)
        # (a variant for still water without the terms that are then zero was 3 % of a lockstep
        # tick: not worth the equations of motion written a third time)
        self._derivative = None if self._weather is not None or self._has_wind else constant_derivative(
            hull, self._terms, actuators.propulsion, self._current_north, self._current_east)

    @property
    def weather(self) -> Weather | None:
        """The random weather (None when the environment is constant)."""
        return self._weather

    def _hold_weather(self) -> None:
        """Take the weather's current sample as the values held over the next step."""
        sample = self._weather.sample
        self._current_north, self._current_east = sample.current_north_m_s, sample.current_east_m_s
        self._has_wind = sample.wind_speed_m_s > 0.0
        self._wind_north, self._wind_east = wind_velocity_ned(sample.wind_speed_m_s, sample.wind_from_deg)
        self._wave_sway_n, self._wave_yaw_nm = sample.wave_sway_n, sample.wave_yaw_nm

    @property
    def state(self) -> PlantState:
        """Current state (ψ wrapped to [−π, π])."""
        return PlantState(self._north, self._east, self._psi, self._u, self._v, self._r,
                          math.degrees(self._rudder), self._propeller)

    def set_command(self, rudder_cmd_deg: float, propeller_cmd: float) -> None:
        """Hold a rudder command (deg, + turns the bow to port) and propeller command until the next call;
        both are clipped to the actuator limits."""
        limit = self.actuators.rudder_limit_deg
        self._rudder_target = math.radians(min(max(rudder_cmd_deg, -limit), limit))
        self._propeller_target = min(max(propeller_cmd, self.actuators.propeller_min),
                                     self.actuators.propeller_max)

    def steady_state_propeller(self, u_m_s: float) -> float:
        """Propeller that holds u (m/s) in still water: the speed map f(u) = 292.0 u + 84.8 (eq. 47)."""
        return steady_state_propeller(u_m_s, self.hull, self.actuators.propulsion)

    def advance(self, duration_s: float) -> None:
        """Integrate for duration_s (s ≥ 0): whole steps of step_s, then one step of the remainder."""
        if duration_s == self.step_s:  # the lockstep loop's usual call: one whole step, no remainder
            self._step(duration_s, self._full_step_decays)
            self._psi = math.remainder(self._psi, math.tau)
            self.t_s += duration_s
            return
        if duration_s < 0.0:
            raise ValueError(f"cannot advance by a negative duration {duration_s}")
        t_end = self.t_s + duration_s
        whole_steps = math.floor(duration_s / self.step_s + 1e-9)
        remainder_s = duration_s - whole_steps * self.step_s
        for _ in range(whole_steps):
            self._step(self.step_s, self._full_step_decays)
        if remainder_s > 1e-12:
            self._step(remainder_s, self._propeller_decays(remainder_s))
        self._psi = math.remainder(self._psi, math.tau)
        self.t_s = t_end

    def truth(self) -> Truth:
        """True state for sensors and log: ψ in degrees wrapped, r in deg/s, SOG/COG including current."""
        psi, u, v = self._psi, self._u, self._v
        c, s = math.cos(psi), math.sin(psi)
        north_rate = c * u - s * v
        east_rate = s * u + c * v
        speed = math.hypot(north_rate, east_rate)
        psi_deg = wrap_deg(math.degrees(psi))
        course = wrap_deg(math.degrees(math.atan2(east_rate, north_rate))) if speed > 1e-9 else psi_deg
        # Truth's fields by position (t_s, north, east, psi, u, v, r, SOG, COG, rudder, propeller)
        return Truth(self.t_s, self._north, self._east, psi_deg, u, v, math.degrees(self._r), speed,
                     course, math.degrees(self._rudder), self._propeller)

    def _propeller_decays(self, h: float) -> tuple[float, float]:
        """(e^{−h/2T}, e^{−h/T}) of the propeller lag over a step h."""
        time_constant = self.actuators.propeller_time_constant_s
        if time_constant <= 0.0:
            return 0.0, 0.0
        half = math.exp(-0.5 * h / time_constant)
        return half, half * half

    def state_derivative(self, psi: float, u: float, v: float, r: float, rudder: float,
                     propeller: float) -> tuple[float, float, float, float, float, float]:
        """(ẋ_north, ẏ_east, ψ̇, u̇, v̇, ṙ) at heading ψ (rad), ν = [u, v, r] over ground (m/s, rad/s),
        rudder (rad) and propeller: the right-hand side the RK4 stages evaluate."""
        c, s = math.cos(psi), math.sin(psi)
        u_c = c * self._current_north + s * self._current_east
        v_c = -s * self._current_north + c * self._current_east
        u_r = u - u_c
        model = self.actuators.propulsion
        # propulsion_forces written out (same equations) to keep the inner loop call-free
        shifted = propeller - model.zero_thrust_propeller
        thrust = model.thrust_nn * shifted * abs(shifted) - model.thrust_nu * abs(shifted) * u_r
        ratio = u_r / model.design_speed_m_s
        lift = rudder * ratio * abs(ratio)
        tau_x, tau_y, tau_n = thrust, -model.rudder_y_delta * lift, -model.rudder_n_delta * lift
        if self._weather is not None:
            if self._has_wind:
                wind_x, wind_y, wind_n = self.environment.wind_forces_from(self._wind_north, self._wind_east,
                                                                           psi, u, v)
                tau_x += wind_x
                tau_y += wind_y + self._wave_sway_n
                tau_n += wind_n + self._wave_yaw_nm
            else:
                tau_y += self._wave_sway_n
                tau_n += self._wave_yaw_nm
        elif self._has_wind:
            wind_x, wind_y, wind_n = self.environment.wind_forces(psi, u, v)
            tau_x += wind_x
            tau_y += wind_y
            tau_n += wind_n
        du, dv, dr = relative_accelerations(self._terms, self.hull, u_r, v - v_c, r, tau_x, tau_y, tau_n)
        return c * u - s * v, s * u + c * v, r, du + r * v_c, dv - r * u_c, dr

    def _step(self, h: float, decays: tuple[float, float]) -> None:
        """One RK4 step of length h with the actuators on their closed-form trajectories."""
        rudder0 = self._rudder
        rudder_error = self._rudder_target - rudder0
        rate = self._rudder_rate_rad_s
        # min(max(error, -limit), limit) as the comparisons min and max make (the same float, without
        # four builtin calls); -0.5 * rate * h is exactly -(0.5 * rate * h), rounding being symmetric
        half_limit, full_limit = 0.5 * rate * h, rate * h
        half_move = -half_limit if -half_limit > rudder_error else rudder_error
        if half_limit < half_move:
            half_move = half_limit
        full_move = -full_limit if -full_limit > rudder_error else rudder_error
        if full_limit < full_move:
            full_move = full_limit
        rudder_mid, rudder_end = rudder0 + half_move, rudder0 + full_move
        target = self._propeller_target
        propeller0 = self._propeller
        decay_mid, decay_end = decays
        propeller_mid = target + (propeller0 - target) * decay_mid
        propeller_end = target + (propeller0 - target) * decay_end

        derivative = self._derivative or self.state_derivative
        x0, y0, p0, u0, v0, r0 = self._north, self._east, self._psi, self._u, self._v, self._r
        a0, a1, a2, a3, a4, a5 = derivative(p0, u0, v0, r0, rudder0, propeller0)
        half = 0.5 * h
        b0, b1, b2, b3, b4, b5 = derivative(p0 + half * a2, u0 + half * a3, v0 + half * a4,
                                            r0 + half * a5, rudder_mid, propeller_mid)
        c0, c1, c2, c3, c4, c5 = derivative(p0 + half * b2, u0 + half * b3, v0 + half * b4,
                                            r0 + half * b5, rudder_mid, propeller_mid)
        d0, d1, d2, d3, d4, d5 = derivative(p0 + h * c2, u0 + h * c3, v0 + h * c4, r0 + h * c5,
                                            rudder_end, propeller_end)
        sixth = h / 6.0
        self._north = x0 + sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        self._east = y0 + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        self._psi = p0 + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        self._u = u0 + sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        self._v = v0 + sixth * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
        self._r = r0 + sixth * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
        self._rudder, self._propeller = rudder_end, propeller_end
        if self._weather is not None:
            self._weather.advance(h)
            self._hold_weather()
