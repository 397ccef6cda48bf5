"""The plant's right-hand side as a closure over its constants, for the RK4's inner loop.

``BlueLadyPlant.state_derivative`` reads each hull, mass-matrix and propulsion coefficient as an
attribute on every one of its four evaluations a step, and calls ``relative_accelerations``; that
lookup and call were about half of the plant's instructions. ``constant_derivative`` binds the
coefficients once (closure cells) and writes ``relative_accelerations`` out in place: the same
operations on the same floats in the same order, so the results are bit for bit those of
``state_derivative`` (tests/test_plant.py compares them). It covers the plant without wind or
random weather (a constant current is allowed); with either, the plant keeps ``state_derivative``.

``still_water_derivative`` is the same without a current, for a hull with x_G = 0 (the Blue Lady's):
it leaves out the terms that are then zero (the current's body components ±0, x_G r = ±0), 14 of
the 82 operations. Adding a zero to a float x gives x back, except that −0.0 + 0.0 is +0.0; so its
results are those of ``constant_derivative`` but for the sign of a zero result, and the RK4's
states are the same bit for bit as long as none of u, v, r is −0.0: an RK4 state or stage is
x0 + h·k, and a zero k of either sign leaves an x0 that is not −0.0 as it is (a sum is −0.0 only
when both terms are). A state never becomes −0.0 unless it starts so (x + y for x ≠ −0.0 is never
−0.0), so ``bound_derivative`` checks the initial u, v, r once (tests/test_plant.py sails both).
"""
from __future__ import annotations

import math
from collections.abc import Callable

from sim.actuators import PropulsionModel
from sim.blue_lady import HullParameters, HullTerms

Derivative = Callable[[float, float, float, float, float, float],
                      tuple[float, float, float, float, float, float]]
"""(ψ rad, u m/s, v m/s, r rad/s, rudder rad, propeller) -> (ẋ, ẏ, ψ̇, u̇, v̇, ṙ)."""


def constant_derivative(hull: HullParameters, terms: HullTerms, model: PropulsionModel,
                        current_north_m_s: float, current_east_m_s: float) -> Derivative:
    """state_derivative for a hull in a constant current (m/s, NED) with no wind, no waves."""
    cos, sin = math.cos, math.sin
    cn, ce = current_north_m_s, current_east_m_s
    zero_thrust, thrust_nn, thrust_nu = model.zero_thrust_propeller, model.thrust_nn, model.thrust_nu
    # the force coefficients negated once: -y_delta * lift is (-y_delta) * lift, the same product
    design_speed, minus_y_delta, minus_n_delta = (model.design_speed_m_s, -model.rudder_y_delta,
                                                  -model.rudder_n_delta)
    m, x_g, y_vdot, y_rdot, x_uu = hull.m, hull.x_G, hull.Y_vdot, hull.Y_rdot, hull.X_uu
    y_uv, y_vv, y_rv, y_ur, y_vr, y_rr = hull.Y_uv, hull.Y_vv, hull.Y_rv, hull.Y_ur, hull.Y_vr, hull.Y_rr
    n_uv, n_vv, n_rv, n_ur, n_vr, n_rr = hull.N_uv, hull.N_vv, hull.N_rv, hull.N_ur, hull.N_vr, hull.N_rr
    m11, inv22, inv23, inv32, inv33 = terms.m11, terms.inv22, terms.inv23, terms.inv32, terms.inv33

    def derivative(psi: float, u: float, v: float, r: float, rudder: float, propeller: float
                   ) -> tuple[float, float, float, float, float, float]:
        c, s = cos(psi), sin(psi)
        u_c = c * cn + s * ce
        v_c = c * ce - s * cn  # = -s * cn + c * ce: IEEE addition commutes, a - b is a + (-b)
        u_r = u - u_c
        shifted = propeller - zero_thrust
        abs_shifted = abs(shifted)
        thrust = thrust_nn * shifted * abs_shifted - thrust_nu * abs_shifted * u_r
        ratio = u_r / design_speed
        lift = rudder * ratio * abs(ratio)
        tau_y, tau_n = minus_y_delta * lift, minus_n_delta * lift
        # relative_accelerations(terms, hull, u_r, v - v_c, r, thrust, tau_y, tau_n) written out
        v_r = v - v_c
        au, av, ar = abs(u_r), abs(v_r), abs(r)
        c31 = m * (x_g * r + v_r) - y_vdot * v_r - y_rdot * r
        c23 = m11 * u_r
        d22 = y_uv * au + y_vv * av + y_rv * ar
        d23 = y_ur * au + y_vr * av + y_rr * ar
        d32 = n_uv * au + n_vv * av + n_rv * ar
        d33 = n_ur * au + n_vr * av + n_rr * ar
        rhs_y = tau_y - c23 * r - d22 * v_r - d23 * r
        rhs_n = tau_n - c31 * u_r + c23 * v_r - d32 * v_r - d33 * r
        du = (thrust + c31 * r - x_uu * au * u_r) / m11
        dv = inv22 * rhs_y + inv23 * rhs_n
        dr = inv32 * rhs_y + inv33 * rhs_n
        return c * u - s * v, s * u + c * v, r, du + r * v_c, dv - r * u_c, dr

    return derivative


def still_water_derivative(hull: HullParameters, terms: HullTerms, model: PropulsionModel) -> Derivative:
    """constant_derivative without a current for a hull with x_G = 0 (see the module docstring:
    the same RK4 states for u, v, r that are not −0.0)."""
    if hull.x_G != 0.0:
        raise ValueError(f"still water's right-hand side leaves out x_G r: x_G must be 0, got {hull.x_G}")
    cos, sin = math.cos, math.sin
    zero_thrust, thrust_nn, thrust_nu = model.zero_thrust_propeller, model.thrust_nn, model.thrust_nu
    design_speed, minus_y_delta, minus_n_delta = (model.design_speed_m_s, -model.rudder_y_delta,
                                                  -model.rudder_n_delta)
    m, y_vdot, y_rdot, x_uu = hull.m, hull.Y_vdot, hull.Y_rdot, hull.X_uu
    y_uv, y_vv, y_rv, y_ur, y_vr, y_rr = hull.Y_uv, hull.Y_vv, hull.Y_rv, hull.Y_ur, hull.Y_vr, hull.Y_rr
    n_uv, n_vv, n_rv, n_ur, n_vr, n_rr = hull.N_uv, hull.N_vv, hull.N_rv, hull.N_ur, hull.N_vr, hull.N_rr
    m11, inv22, inv23, inv32, inv33 = terms.m11, terms.inv22, terms.inv23, terms.inv32, terms.inv33

    def derivative(psi: float, u: float, v: float, r: float, rudder: float, propeller: float
                   ) -> tuple[float, float, float, float, float, float]:
        c, s = cos(psi), sin(psi)
        shifted = propeller - zero_thrust
        abs_shifted = abs(shifted)
        thrust = thrust_nn * shifted * abs_shifted - thrust_nu * abs_shifted * u
        ratio = u / design_speed
        lift = rudder * ratio * abs(ratio)
        tau_y, tau_n = minus_y_delta * lift, minus_n_delta * lift
        au, av, ar = abs(u), abs(v), abs(r)
        c31 = m * v - y_vdot * v - y_rdot * r
        c23 = m11 * u
        d22 = y_uv * au + y_vv * av + y_rv * ar
        d23 = y_ur * au + y_vr * av + y_rr * ar
        d32 = n_uv * au + n_vv * av + n_rv * ar
        d33 = n_ur * au + n_vr * av + n_rr * ar
        rhs_y = tau_y - c23 * r - d22 * v - d23 * r
        rhs_n = tau_n - c31 * u + c23 * v - d32 * v - d33 * r
        du = (thrust + c31 * r - x_uu * au * u) / m11
        dv = inv22 * rhs_y + inv23 * rhs_n
        dr = inv32 * rhs_y + inv33 * rhs_n
        return c * u - s * v, s * u + c * v, r, du, dv, dr

    return derivative


def bound_derivative(hull: HullParameters, terms: HullTerms, model: PropulsionModel,
                     current_north_m_s: float, current_east_m_s: float,
                     initial_velocities: tuple[float, float, float]) -> Derivative:
    """The right-hand side to bind for a plant without wind or weather: still water's when there is
    no current, x_G is 0 and none of the initial (u m/s, v m/s, r rad/s) is −0.0, else the constant
    current's."""
    if (current_north_m_s == 0.0 and current_east_m_s == 0.0 and hull.x_G == 0.0
            and not any(x == 0.0 and math.copysign(1.0, x) < 0.0 for x in initial_velocities)):
        return still_water_derivative(hull, terms, model)
    return constant_derivative(hull, terms, model, current_north_m_s, current_east_m_s)
