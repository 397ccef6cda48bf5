"""Blue Lady actuators: rudder servo, propeller drive, and the forces they put on the hull.

Usage::

    x_n, y_n, n_nm = propulsion_forces(math.radians(10.0), 230.8, 0.5)

Rudder servo: the command is saturated at ±35° and the rudder moves towards it at a constant rate
of 11.4 °/s. Full-scale steering gear must move 35° port to 30° starboard in 28 s (SOLAS II-1/29,
≈ 2.32 °/s); Froude scaling of a 1:24 model divides times by √24 ≈ 4.90, so 2.32 × 4.90 ≈ 11.4 °/s.

Propeller: first-order lag n' = (n_cmd − n)/T_n with T_n = 1.0 s, command limited to
[−150, 600] (the paper's propeller units). The paper gives neither; 1 s is a full-scale shaft/governor
time constant of ~5 s Froude-scaled (÷ √24), and 600 ≈ f(1.76 m/s) covers the model's top speed
(full-scale 16 kn ≈ 1.7 m/s at model scale) with some reserve; astern −150 gives about a fifth of
the ahead bollard thrust (615 N vs 2960 N). All are settings of ``ActuatorConfig``.

Propeller thrust (Blanke-type bilinear thrust on the shifted speed n' = n − b)::

    T(n, u) = T_nn n'|n'| − T_nu |n'| u,     b = 84.8 (the speed map's zero-thrust point)

The trade-off (brief §1): τ_X = X_n n cannot match both X_n = 1.96 (Table 3) and the speed map
n = f(u) = 292.0 u + 84.8 (eq. 47) in steady state: at u = 0.5 the surge damping X_|u|u u² is
48.5 N while X_n f(0.5) = 452 N. T_nn, T_nu are solved so that

(a) in steady state T(f(u), u) = X_|u|u u|u| for every u ≥ 0 (the speed map holds exactly):
    T_nn a² − T_nu a = X_|u|u, a = 292.0;
(b) ∂T/∂n = 2 T_nn n' − T_nu u = X_n = 1.96 at u0 = 0.5 m/s, n' = a u0,

which gives T_nn ≈ 0.011150, T_nu ≈ 2.5918. Not honoured: Table 3's X_u as the *effective* surge
damping of the plant. The hull's own damping stays Table 2's (quasi-linear X_u = −96.95 ≈ −97.2), but
the thrust falls with speed (∂T/∂u = −T_nu n' = −378 N·s/m at u0), so a speed perturbation decays
with a total derivative −T_nu n' − 2 X_|u|u u0 ≈ −572 N·s/m instead of the −97.2 of eq. 11.

Rudder forces (the paper gives only Y_δ, N_δ at u0 = 0.5 m/s, δ in rad)::

    Y = −Y_δ δ (u/u0)|u/u0|,   N = −N_δ δ (u/u0)|u/u0|,   Y_δ = −115.5, N_δ = 471.7

The sign follows the paper's B = [−Y_δ, −N_δ]: positive δ gives +115.5 N (sway to starboard, the
stern pushed as by an aft rudder) and −471.7 N·m (bow to port), B1 = M1⁻¹ B = [0.0074868, −0.0010798].
The quadratic speed scaling is the usual lift ∝ u²; propeller wash on the rudder at low speed and the
rudder's drag are not modelled (the paper gives nothing to fit them to). u is the speed through the
water (relative to the current).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated

from hil.base.ranges import Range
from sim.blue_lady import BLUE_LADY, HullParameters

SPEED_MAP_SLOPE = 292.0   # a of eq. 47: n = a u + b, per (m/s)
SPEED_MAP_OFFSET = 84.8   # b of eq. 47, propeller units
DESIGN_SPEED_M_S = 0.5    # u0 of Table 3
TABLE3_X_N = 1.96         # Table 3, N per propeller unit
TABLE3_Y_DELTA = -115.50  # Table 3, N/rad
TABLE3_N_DELTA = 471.70   # Table 3, N·m/rad


def bilinear_thrust_coefficients(hull: HullParameters = BLUE_LADY, slope: float = SPEED_MAP_SLOPE,
                                 x_n: float = TABLE3_X_N,
                                 design_speed_m_s: float = DESIGN_SPEED_M_S) -> tuple[float, float]:
    """(T_nn, T_nu) from conditions (a) and (b) of the module docstring.

    (a) T_nn a² − T_nu a = X_|u|u;  (b) 2 T_nn a u0 − T_nu u0 = X_n.
    """
    # (b) gives T_nu = 2 a T_nn − X_n/u0; substitute into (a): a² T_nn = a X_n/u0 − X_|u|u
    t_nn = (slope * x_n / design_speed_m_s - hull.X_uu) / slope**2
    t_nu = 2.0 * slope * t_nn - x_n / design_speed_m_s
    return t_nn, t_nu


@dataclass(frozen=True, slots=True)
class PropulsionModel:
    """Force model of propeller and rudder (see the module docstring for the equations).

    thrust_nn N per unit², thrust_nu N·s/m per unit, zero_thrust_propeller b (units),
    rudder_y_delta Y_δ N/rad, rudder_n_delta N_δ N·m/rad, design_speed_m_s u0 of Y_δ, N_δ.
    """
    thrust_nn: float
    thrust_nu: float
    zero_thrust_propeller: float = SPEED_MAP_OFFSET
    rudder_y_delta: float = TABLE3_Y_DELTA
    rudder_n_delta: float = TABLE3_N_DELTA
    design_speed_m_s: float = DESIGN_SPEED_M_S


BLUE_LADY_PROPULSION = PropulsionModel(*bilinear_thrust_coefficients())


@dataclass(frozen=True, slots=True)
class ActuatorConfig:
    """Actuator limits and dynamics (choices and reasons in the module docstring)."""
    rudder_limit_deg: Annotated[float, Range(0.0, 45.0, "the Blue Lady's rudder stops at 35 deg",
                                             exclusive_minimum=True)] = 35.0
    rudder_rate_deg_s: Annotated[float, Range(0.0, 60.0, "steering gear: 11.4 deg/s on the Blue Lady",
                                              exclusive_minimum=True)] = 11.4
    propeller_time_constant_s: Annotated[float, Range(0.0, 60.0, "the propeller spins up in about 1 s",
                                                      exclusive_minimum=True)] = 1.0
    propeller_min: Annotated[float, Range(-1000.0, 0.0, "astern propeller units (0: none)")] = -150.0
    propeller_max: Annotated[float, Range(0.0, 2000.0, "ahead propeller units: 600 is full",
                                          exclusive_minimum=True)] = 600.0
    propulsion: PropulsionModel = field(default=BLUE_LADY_PROPULSION)


def propeller_thrust(propeller: float, u_m_s: float, model: PropulsionModel = BLUE_LADY_PROPULSION) -> float:
    """T(n, u) = T_nn n'|n'| − T_nu |n'| u, n' = n − b (N); u is the speed through the water (m/s)."""
    shifted = propeller - model.zero_thrust_propeller
    return model.thrust_nn * shifted * abs(shifted) - model.thrust_nu * abs(shifted) * u_m_s


def propulsion_forces(rudder_rad: float, propeller: float, u_m_s: float,
                      model: PropulsionModel = BLUE_LADY_PROPULSION) -> tuple[float, float, float]:
    """τ = [X N, Y N, N N·m] of propeller and rudder at surge speed through the water u (m/s)."""
    ratio = u_m_s / model.design_speed_m_s
    lift_scale = ratio * abs(ratio)
    return (propeller_thrust(propeller, u_m_s, model),
            -model.rudder_y_delta * rudder_rad * lift_scale,
            -model.rudder_n_delta * rudder_rad * lift_scale)


def steady_state_propeller(u_m_s: float, hull: HullParameters = BLUE_LADY,
                           model: PropulsionModel = BLUE_LADY_PROPULSION) -> float:
    """Propeller n that holds surge speed u ≥ 0 in still water: T(n, u) = X_|u|u u² solved for n.

    With the default model this is the speed map f(u) = 292.0 u + 84.8 (eq. 47).
    """
    if u_m_s < 0.0:
        raise ValueError(f"steady ahead speed required, got u = {u_m_s} m/s")
    # T_nn n'² − T_nu n' u − X_|u|u u² = 0, positive root
    t_nn, t_nu = model.thrust_nn, model.thrust_nu
    per_speed = (t_nu + math.sqrt(t_nu * t_nu + 4.0 * t_nn * hull.X_uu)) / (2.0 * t_nn)
    return model.zero_thrust_propeller + per_speed * u_m_s


def control_derivatives(model: PropulsionModel = BLUE_LADY_PROPULSION, u0_m_s: float = DESIGN_SPEED_M_S,
                        hull: HullParameters = BLUE_LADY) -> tuple[float, float, float]:
    """(Y_δ, N_δ, X_n) of the force model at ν0 = [u0, 0, 0], n0 = steady_state_propeller(u0).

    Y_δ = −∂Y/∂δ, N_δ = −∂N/∂δ (the paper's sign, B = [−Y_δ, −N_δ]); X_n = ∂T/∂n.
    """
    ratio = u0_m_s / model.design_speed_m_s
    lift_scale = ratio * abs(ratio)
    shifted = steady_state_propeller(u0_m_s, hull, model) - model.zero_thrust_propeller
    x_n = 2.0 * model.thrust_nn * abs(shifted) - model.thrust_nu * u0_m_s * math.copysign(1.0, shifted)
    return model.rudder_y_delta * lift_scale, model.rudder_n_delta * lift_scale, x_n
